"""The output spec: how an overture is written, beside :class:`engine.spec.OvertureSpec` (what
its frames are).

Field names are the ones the HTTP API and the command line use: ``format``,
``thumbnail_width``, ``thumbnail_format``, ``sprite``, ``sprite_columns``. The formats and what
each can do are the media package's one table (:data:`engine.media.formats.OUTPUT_FORMATS`);
this module holds the defaults and the rules, once.

:data:`REQUEST_FIELDS` are the fields a render request (a job of the HTTP API) may set; the
others are the library's and the command line's choices, which a job takes at their defaults.
"""

from __future__ import annotations

from dataclasses import dataclass, fields, replace
from typing import Any, Literal

from engine.errors import SpecError
from engine.media.formats import OUTPUT_FORMATS, THUMBNAIL_FORMATS, OutputFormat
from engine.spec import OvertureSpec, build_from_mapping, check_choice

ThumbnailFormat = Literal["jpeg", "webp"]

#: The fields of :class:`OutputSpec` a job of the service may set (its JSON spec).
REQUEST_FIELDS: tuple[str, ...] = ("format", "thumbnail_width")


@dataclass(frozen=True)
class OutputSpec:
    """How to write an overture. Validated on construction; invalid fields raise
    :class:`SpecError` naming the field.

    Parameters
    ----------
    format : str
        A name of :data:`engine.media.formats.OUTPUT_FORMATS`: ``mp4`` (H.264), ``webm`` (VP9),
        ``avi`` (uncompressed), ``gif``, ``zip`` (PNG frames), or ``frames`` (a folder of PNG
        frames).
    thumbnail_width : int
        Width of the thumbnail of each frame, at least 1, with the frame's aspect ratio and
        fitted in a box ``width x 4 width`` (:func:`engine.media.thumbnail_size`).
    thumbnail_format : {'jpeg', 'webp'}
        How each thumbnail is encoded.
    sprite : bool
        Also write the sprite sheet, all thumbnails in one grid (when it fits:
        :func:`engine.media.sprite_size`).
    sprite_columns : int
        Tiles per row of the sprite sheet, at least 1.
    """

    format: str = "mp4"
    thumbnail_width: int = 160
    thumbnail_format: ThumbnailFormat = "jpeg"
    sprite: bool = True
    sprite_columns: int = 10

    def __post_init__(self) -> None:
        check_choice("format", self.format, tuple(OUTPUT_FORMATS))
        check_choice("thumbnail_format", self.thumbnail_format, tuple(THUMBNAIL_FORMATS))
        for name in ("thumbnail_width", "sprite_columns"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise SpecError(
                    f"{name.replace('_', ' ')} must be a positive integer, got {value!r}",
                    field=name,
                    value=value,
                )
        if not isinstance(self.sprite, bool):
            raise SpecError(
                f"sprite must be true or false, got {self.sprite!r}",
                field="sprite",
                value=self.sprite,
            )

    @property
    def kind(self) -> OutputFormat:
        """The format's row of the table: suffix, media type, writer, what it supports."""
        return OUTPUT_FORMATS[self.format]

    @property
    def thumbnail_suffix(self) -> str:
        """The thumbnails' file suffix, without the dot (``jpg``, ``webp``)."""
        return THUMBNAIL_FORMATS[self.thumbnail_format]

    @classmethod
    def from_mapping(cls, data: dict[str, Any]) -> OutputSpec:
        """Build from a plain mapping (JSON, CLI); unknown keys raise :class:`SpecError`, a
        None value takes the default."""
        return build_from_mapping(cls, data)

    def to_mapping(self) -> dict[str, Any]:
        """The spec as JSON-ready plain values, every field filled in."""
        return {f.name: getattr(self, f.name) for f in fields(self)}

    def replace(self, **changes: Any) -> OutputSpec:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


def check_format(spec: OvertureSpec, fmt: str) -> None:
    """Refuse what ``spec`` asks that the output format ``fmt`` cannot play as asked: an fps
    over the format's ``max_fps`` (a GIF over 50 fps); :class:`SpecError` on ``fps``."""
    kind = OUTPUT_FORMATS.get(fmt)
    if kind is not None and kind.max_fps is not None and spec.fps > kind.max_fps:
        raise SpecError(
            f"fps must be at most {kind.max_fps:g} for {fmt} ({kind.max_fps_reason}), "
            f"got {spec.fps:g}",
            field="fps",
            value=spec.fps,
        )
