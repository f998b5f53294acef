"""Thumbnails and the sprite sheet: each frame shrunk and encoded as a still, and a grid of
them all in frame order (what a player's timeline shows on hover)."""

from __future__ import annotations

import io
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from engine.errors import OutputFormatError
from engine.fit import Size
from engine.media.formats import THUMBNAIL_FORMATS


def shrink(frame: np.ndarray, width: int) -> np.ndarray:
    """A copy of ``frame`` of its :func:`thumbnail_size` for ``width`` (aspect ratio kept)."""
    size = thumbnail_size((frame.shape[1], frame.shape[0]), width)
    small = Image.fromarray(frame).resize(size, Image.Resampling.BILINEAR, reducing_gap=2.0)
    return np.asarray(small)


#: The two greys of the checkerboard a transparent frame's thumbnail is shown over, and the
#: side of its squares in thumbnail pixels (as image editors and the browser page show alpha).
CHECKERBOARD = ((208, 208, 208), (255, 255, 255))
CHECKER_SQUARE = 8


def over_checkerboard(rgba: np.ndarray, square: int = CHECKER_SQUARE) -> np.ndarray:
    """An RGBA image (straight alpha) flattened over a checkerboard of :data:`CHECKERBOARD`:
    what a JPEG thumbnail of a transparent frame shows."""
    rows, cols = rgba.shape[:2]
    ys = (np.arange(rows) // square)[:, None]
    xs = (np.arange(cols) // square)[None, :]
    board = np.where(((ys + xs) % 2 == 0)[..., None], CHECKERBOARD[0], CHECKERBOARD[1])
    alpha = rgba[..., 3:4].astype(np.uint32)
    mixed = rgba[..., :3] * alpha + board.astype(np.uint32) * (255 - alpha) + 127
    out: np.ndarray = (mixed // 255).astype(np.uint8)
    return out


def encode_still(image: np.ndarray, format: str = "jpeg", quality: int = 80) -> bytes:
    """Encode an RGB array as one ``jpeg`` or ``webp`` image."""
    if format not in THUMBNAIL_FORMATS:
        raise OutputFormatError(
            f"thumbnail format must be jpeg or webp, got {format!r}", field="format", value=format
        )
    return encode_image(Image.fromarray(image), format, quality)


def encode_image(image: Image.Image, format: str = "jpeg", quality: int = 80) -> bytes:
    """Encode a Pillow RGB image as one ``jpeg`` or ``webp`` image (as :func:`encode_still`)."""
    if format not in THUMBNAIL_FORMATS:
        raise OutputFormatError(
            f"thumbnail format must be jpeg or webp, got {format!r}", field="format", value=format
        )
    out = io.BytesIO()
    image.save(out, format=format.upper(), quality=quality)
    return out.getvalue()


def write_poster(path: Path, frame: np.ndarray, *, bgr: bool = False) -> Path:
    """Write ``frame`` as the video's poster at ``path``: PNG when it has an alpha channel
    (or ``path`` ends in ``.png``), else JPEG (quality 90); ``bgr`` frames are swapped back
    to RGB. Written under a temporary name and renamed, so a poster is never half there."""
    image = frame[..., ::-1] if bgr and frame.shape[2] == 3 else frame
    picture = Image.fromarray(np.ascontiguousarray(image))
    out = io.BytesIO()
    if frame.shape[2] == 4 or Path(path).suffix.lower() == ".png":
        picture.save(out, format="PNG", compress_level=6)
    else:
        picture.save(out, format="JPEG", quality=90)
    partial = Path(path).with_name(f".{Path(path).name}.part")
    partial.write_bytes(out.getvalue())
    partial.replace(path)
    return Path(path)


#: A thumbnail fits in a box ``width x THUMBNAIL_MAX_ASPECT * width``: a frame taller than
#: that gets a thumbnail of the box's height and a narrower width, so that no thumbnail (and
#: no sprite tile) is larger than ``4 * width**2`` pixels, whatever the frame's aspect ratio.
THUMBNAIL_MAX_ASPECT = 4


def thumbnail_size(frame_size: Size, width: int) -> Size:
    """``(width, round(width * H / W))``, at least one pixel high, for a frame ``(W, H)`` up to
    :data:`THUMBNAIL_MAX_ASPECT` times taller than wide; a taller frame's thumbnail is
    ``(round(box * W / H), box)`` with ``box = THUMBNAIL_MAX_ASPECT * width`` (at least one
    pixel wide)."""
    if isinstance(width, bool) or not isinstance(width, int) or width < 1:
        raise ValueError(f"thumbnail width must be a positive integer, got {width!r}")
    frame_w, frame_h = frame_size
    height = max(1, round(width * frame_h / frame_w))
    box = THUMBNAIL_MAX_ASPECT * width
    if height <= box:
        return (width, height)
    return (max(1, round(box * frame_w / frame_h)), box)


# JPEG cannot be taller or wider than this; a longer sprite sheet is not written.
_JPEG_MAX_SIDE = 65_500
#: The largest sprite sheet written, in pixels (4 bytes each while it is built, as Pillow
#: stores RGB): 2**25, 128 MiB. Over it (or over JPEG's 65500 side) no sprite is written.
SPRITE_MAX_PIXELS = 1 << 25


@dataclass(frozen=True)
class SpriteSheet:
    """A grid of all thumbnails in frame order, row by row: frame ``k`` is the tile at
    ``x = (k % columns) * tile_width``, ``y = (k // columns) * tile_height``."""

    path: Path
    columns: int
    rows: int
    tile_width: int
    tile_height: int

    def tile(self, k: int) -> tuple[int, int, int, int]:
        """``(x, y, w, h)`` of frame ``k``'s tile (a WebVTT ``#xywh=`` fragment)."""
        return (
            (k % self.columns) * self.tile_width,
            (k // self.columns) * self.tile_height,
            self.tile_width,
            self.tile_height,
        )


def sprite_size(frame_size: Size, total: int, width: int, columns: int = 10) -> Size | None:
    """The sprite sheet's ``(width, height)`` for ``total`` frames of ``frame_size`` with
    thumbnails ``width`` wide, or None when it is not written (over
    :data:`SPRITE_MAX_PIXELS` pixels or JPEG's 65500 side)."""
    tile_w, tile_h = thumbnail_size(frame_size, width)
    cols = max(1, min(columns, total))
    rows = max(1, -(-total // cols))
    size = (cols * tile_w, rows * tile_h)
    if max(size) > _JPEG_MAX_SIDE or size[0] * size[1] > SPRITE_MAX_PIXELS:
        return None
    return size


class ThumbnailWriter:
    """Writes each frame's thumbnail as it comes, ``{folder}/{k:05d}.{suffix}``, and pastes it
    into the sprite sheet, ``{folder}/sprite.jpg``, ``columns`` tiles per row (when it fits:
    :func:`sprite_size`). Frames in BGR order (``bgr``) give thumbnails swapped back to RGB."""

    def __init__(
        self,
        folder: Path,
        frame_size: Size,
        total: int,
        *,
        width: int,
        format: str = "jpeg",
        sprite: bool = True,
        columns: int = 10,
        bgr: bool = False,
    ) -> None:
        self.folder, self.width, self.format = Path(folder), width, format
        self._bgr = bgr
        self.suffix = THUMBNAIL_FORMATS[format]
        self.tile_w, self.tile_h = thumbnail_size(frame_size, width)
        self.columns = max(1, min(columns, total))
        self.rows = max(1, -(-total // self.columns))
        self.paths: list[Path] = []
        self._made_folder = not self.folder.exists()
        self.folder.mkdir(parents=True, exist_ok=True)
        self._last: tuple[np.ndarray, np.ndarray, bytes] | None = None
        size = sprite_size(frame_size, total, width, columns)
        # Built as a Pillow image (black, like the numpy zeros it replaces): the JPEG encoder
        # reads it as it is, where an array would be copied into one first.
        self._sprite = Image.new("RGB", size) if sprite and size is not None else None
        self._sprite_path = self.folder / "sprite.jpg"

    def add(self, k: int, frame: np.ndarray) -> None:
        if self._last is not None and self._last[0] is frame:
            # A hold or lead frame: iter_frames yields the same array again.
            small, data = self._last[1], self._last[2]
        else:
            small = shrink(frame, self.width)
            if small.shape[2] == 4:
                small = over_checkerboard(small)
            if self._bgr:
                small = np.ascontiguousarray(small[..., ::-1])
            data = encode_still(small, self.format)
            self._last = (frame, small, data)
        path = self.folder / f"{k:05d}.{self.suffix}"
        path.write_bytes(data)
        self.paths.append(path)
        if self._sprite is not None:
            y, x = (k // self.columns) * self.tile_h, (k % self.columns) * self.tile_w
            self._sprite.paste(Image.fromarray(small), (x, y))

    def finish(self) -> SpriteSheet | None:
        self._last = None
        if self._sprite is None:
            return None
        self._sprite_path.write_bytes(encode_image(self._sprite, "jpeg", quality=75))
        self._sprite = None
        return SpriteSheet(self._sprite_path, self.columns, self.rows, self.tile_w, self.tile_h)

    def abort(self) -> None:
        for path in self.paths:
            path.unlink(missing_ok=True)
        self._sprite_path.unlink(missing_ok=True)
        if self._made_folder:
            shutil.rmtree(self.folder, ignore_errors=True)
