"""Render an overture from image files to a video file: the engine's edge that wires media to
the pure core. (Contract stub: implemented by the media/pipeline work.)"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from engine.spec import OvertureSpec


@dataclass(frozen=True)
class ThumbnailSpec:
    """Where and how to write one thumbnail per frame (and a sprite sheet of them all)."""

    folder: Path
    width: int = 160
    format: str = "jpeg"  # "jpeg" or "webp"
    sprite: bool = True
    sprite_columns: int = 10


@dataclass(frozen=True)
class SpriteSheet:
    """A grid of all thumbnails in frame order, row by row."""

    path: Path
    columns: int
    rows: int
    tile_width: int
    tile_height: int


@dataclass(frozen=True)
class RenderResult:
    output: Path
    format: str
    frames: int
    width: int
    height: int
    fps: float
    thumbnails: list[Path] = field(default_factory=list)
    sprite: SpriteSheet | None = None

    @property
    def duration(self) -> float:
        return self.frames / self.fps


ProgressCallback = Callable[[int, int], None]  # (frames_done, frames_total)
StopCallback = Callable[[], bool]


def render_overture(
    foreground: str | Path,
    output: str | Path,
    spec: OvertureSpec,
    *,
    background: str | Path | None = None,
    thumbnails: ThumbnailSpec | None = None,
    on_progress: ProgressCallback | None = None,
    should_stop: StopCallback | None = None,
    max_image_pixels: int | None = None,
) -> RenderResult:
    raise NotImplementedError
