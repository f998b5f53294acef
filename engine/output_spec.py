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
from engine.media.formats import (
    ALPHA_FORMATS,
    OUTPUT_FORMATS,
    THUMBNAIL_FORMATS,
    Codec,
    Encoding,
    OutputFormat,
)
from engine.spec import OvertureSpec, build_from_mapping, check_choice

ThumbnailFormat = Literal["jpeg", "webp"]

#: The fields of :class:`OutputSpec` a job of the service may set (its JSON spec).
REQUEST_FIELDS: tuple[str, ...] = ("format", "codec", "crf", "preset", "thumbnail_width")


@dataclass(frozen=True)
class OutputSpec:
    """How to write an overture. Validated on construction; invalid fields raise
    :class:`SpecError` naming the field.

    Parameters
    ----------
    format : str
        A name of :data:`engine.media.formats.OUTPUT_FORMATS`: ``mp4`` (H.264, HEVC or AV1),
        ``webm`` (VP9), ``avi`` (uncompressed), ``gif``, ``zip`` (PNG frames), ``frames`` (a
        folder of PNG frames), ``mov`` (ProRes 4444), ``apng`` or ``webp`` (animated).
    codec : str or None
        One of the format's codecs (:attr:`OutputFormat.codecs`): for ``mp4`` ``h264`` (the
        default), ``hevc`` (libx265, tagged ``hvc1``) or ``av1`` (SVT-AV1); the other formats
        have one each. None: the format's default.
    crf : int or None
        The constant rate factor, within the codec's range (h264 and hevc 0..51, defaults 20
        and 24; av1 and vp9 0..63, default 32); only mp4 and webm take one. None: the default.
    preset : str or None
        The encoder's speed preset: x264 / x265 ``ultrafast`` .. ``placebo`` (default
        ``veryfast``), SVT-AV1 ``0`` .. ``13`` (default ``8``; higher is faster); only mp4
        takes one. None: the default.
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
    codec: str | None = None
    crf: int | None = None
    preset: str | None = None
    thumbnail_width: int = 160
    thumbnail_format: ThumbnailFormat = "jpeg"
    sprite: bool = True
    sprite_columns: int = 10

    def __post_init__(self) -> None:
        check_choice("format", self.format, tuple(OUTPUT_FORMATS))
        check_choice("thumbnail_format", self.thumbnail_format, tuple(THUMBNAIL_FORMATS))
        self._check_encoding()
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

    def _check_encoding(self) -> None:
        kind = OUTPUT_FORMATS[self.format]
        if self.codec is not None and self.codec not in kind.codecs:
            raise SpecError(
                f"codec for {self.format} must be one of {', '.join(kind.codecs)}; "
                f"got {self.codec!r}",
                field="codec",
                value=self.codec,
            )
        codec = kind.codec(self.codec)
        if self.crf is not None:
            if codec.crf is None:
                takes = ", ".join(
                    sorted({f.name for f in OUTPUT_FORMATS.values() if f.codec().crf})
                )
                raise SpecError(
                    f"crf is for {takes}; {self.format} ({codec.name}) takes none",
                    field="crf",
                    value=self.crf,
                )
            low, high, default = codec.crf
            if (
                isinstance(self.crf, bool)
                or not isinstance(self.crf, int)
                or not low <= self.crf <= high
            ):
                raise SpecError(
                    f"crf for {codec.name} must be an integer {low}..{high} (default {default}), "
                    f"got {self.crf!r}",
                    field="crf",
                    value=self.crf,
                )
        if self.preset is not None:
            preset = self.preset
            if isinstance(preset, int) and not isinstance(preset, bool):
                preset = str(preset)  # SVT-AV1's presets are numbers
                object.__setattr__(self, "preset", preset)
            if not codec.presets:
                raise SpecError(
                    f"preset is for mp4 (h264, hevc, av1); {self.format} ({codec.name}) takes none",
                    field="preset",
                    value=self.preset,
                )
            if preset not in codec.presets:
                raise SpecError(
                    f"preset for {codec.name} must be one of {', '.join(codec.presets)} "
                    f"(default {codec.preset}), got {self.preset!r}",
                    field="preset",
                    value=self.preset,
                )

    @property
    def codec_info(self) -> Codec:
        """The codec the output is written with (the format's default when ``codec`` is None)."""
        return self.kind.codec(self.codec)

    def encoding(self, *, alpha: bool = False) -> Encoding:
        """What the writer needs beyond the format: codec, crf, preset and whether the frames
        are RGBA (``alpha``: a transparent overture)."""
        return Encoding(self.codec, self.crf, self.preset, alpha)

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
    over the format's ``max_fps`` (a GIF over 50 fps; :class:`SpecError` on ``fps``), or a
    transparent overture in a format without alpha (mp4, avi; on ``background_color``, naming
    the formats that have it)."""
    kind = OUTPUT_FORMATS.get(fmt)
    if kind is not None and spec.transparent and not kind.alpha:
        raise SpecError(
            f"a transparent overture needs a format with alpha: {', '.join(ALPHA_FORMATS)}; "
            f"{fmt} has none",
            field="background_color",
            value="transparent",
        )
    if kind is not None and kind.max_fps is not None and spec.fps > kind.max_fps:
        raise SpecError(
            f"fps must be at most {kind.max_fps:g} for {fmt} ({kind.max_fps_reason}), "
            f"got {spec.fps:g}",
            field="fps",
            value=spec.fps,
        )
