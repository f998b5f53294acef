"""The one table of output formats: what each is called, its file suffix and media type, who
writes it and what it can do. Everything else that knows formats reads this table: the
writers (:func:`engine.media.open_writer`), :func:`output_format`, :func:`encoded_size`,
:func:`engine.output_spec.check_format`, and the service's format list, media types and file
names.

Adding a format is one :class:`OutputFormat` row here (and its writer, when no existing one
fits).
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, NamedTuple

from engine.errors import OutputFormatError
from engine.fit import Size

Writer = Literal["ffmpeg", "avi", "png"]

#: x264's and x265's presets, fastest first.
X26X_PRESETS: tuple[str, ...] = (
    "ultrafast", "superfast", "veryfast", "faster", "fast", "medium", "slow", "slower",
    "veryslow", "placebo",
)  # fmt: skip


@dataclass(frozen=True)
class Codec:
    """One video codec as ffmpeg writes it.

    ``encoder`` is ffmpeg's ``-c:v``. ``crf``: ``(lowest, highest, default)`` of its constant
    rate factor (lower is better and larger), or None when it takes none. ``presets``: its
    speed presets (fastest first for x264 / x265; SVT-AV1's 0..13 run slowest to fastest),
    ``preset`` the default. ``tag``: the stream's ``-tag:v`` (``hvc1``: what Apple players
    open HEVC by). ``counts_frames``: ffmpeg's ``-progress`` ``frame=`` count follows the
    encoding (False for animated WebP: libwebp_anim hands its packets over only at the end,
    so the count stays 0 until then while the frames are being encoded).
    """

    name: str
    encoder: str
    crf: tuple[int, int, int] | None = None
    presets: tuple[str, ...] = ()
    preset: str | None = None
    tag: str | None = None
    counts_frames: bool = True


#: Every codec a format of :data:`OUTPUT_FORMATS` is written with, by name.
CODECS: dict[str, Codec] = {
    c.name: c
    for c in (
        Codec("h264", "libx264", (0, 51, 20), X26X_PRESETS, "veryfast"),
        Codec("hevc", "libx265", (0, 51, 24), X26X_PRESETS, "veryfast", tag="hvc1"),
        Codec("av1", "libsvtav1", (0, 63, 32), tuple(str(p) for p in range(14)), "8"),
        Codec("vp9", "libvpx-vp9", (0, 63, 32)),
        Codec("prores", "prores_ks"),
        Codec("rawvideo", "rawvideo"),
        Codec("gif", "gif"),
        Codec("apng", "apng"),
        Codec("webp", "libwebp_anim", counts_frames=False),
        Codec("png", "png"),
    )
}


class Encoding(NamedTuple):
    """How a writer encodes, beyond the format: the codec (None: the format's first), its
    crf and preset (None: the codec's defaults), and ``alpha``: the frames are RGBA and the
    output keeps their transparency (a format whose ``alpha`` is true)."""

    codec: str | None = None
    crf: int | None = None
    preset: str | None = None
    alpha: bool = False


@dataclass(frozen=True)
class OutputFormat:
    """One output format.

    ``suffix`` is the file's (empty for a folder of files); ``media_type`` what it is served
    as (None: not one file). ``writer``: ffmpeg, the AVI muxer (:class:`engine.media.AviWriter`)
    or the PNG writer. ``codecs``: the names of :data:`CODECS` it can be written with, the
    default first (:attr:`encoder` is that one's ``-c:v``). ``alpha``: it keeps transparency
    (a transparent overture can be written in it). ``pads_even``: an odd width or height is
    padded by one black column / row (4:2:0 video in mp4). ``max_fps``: the highest rate it
    plays as asked, when lower than the engine's, and ``max_fps_reason`` why.
    """

    name: str
    suffix: str
    media_type: str | None
    writer: Writer
    codecs: tuple[str, ...]
    alpha: bool = False
    pads_even: bool = False
    max_fps: float | None = None
    max_fps_reason: str = ""

    @property
    def is_file(self) -> bool:
        """One file (a video, an archive), not a folder."""
        return bool(self.suffix)

    @property
    def encoder(self) -> str:
        """The default codec's ffmpeg encoder (``-c:v``)."""
        return CODECS[self.codecs[0]].encoder

    def codec(self, name: str | None = None) -> Codec:
        """The codec ``name`` (None: the default) of this format."""
        return CODECS[self.codecs[0] if name is None else name]


#: Every output format, by name, in the order the API lists them.
OUTPUT_FORMATS: dict[str, OutputFormat] = {
    f.name: f
    for f in (
        OutputFormat("mp4", ".mp4", "video/mp4", "ffmpeg", ("h264", "hevc", "av1"), pads_even=True),
        OutputFormat("webm", ".webm", "video/webm", "ffmpeg", ("vp9",), alpha=True),
        OutputFormat("avi", ".avi", "video/x-msvideo", "avi", ("rawvideo",)),
        # Over 50 fps a GIF would play slower than its fps says.
        OutputFormat(
            "gif",
            ".gif",
            "image/gif",
            "ffmpeg",
            ("gif",),
            alpha=True,
            max_fps=50.0,
            max_fps_reason="its frame delays are whole centiseconds, and players stretch "
            "delays under 2 cs",
        ),
        OutputFormat("zip", ".zip", "application/zip", "png", ("png",), alpha=True),
        OutputFormat("frames", "", None, "png", ("png",), alpha=True),
        # ProRes 4444: 4:4:4 10-bit with a 16-bit alpha plane, what editors take overlays in.
        OutputFormat("mov", ".mov", "video/quicktime", "ffmpeg", ("prores",), alpha=True),
        OutputFormat("apng", ".apng", "image/apng", "ffmpeg", ("apng",), alpha=True),
        OutputFormat("webp", ".webp", "image/webp", "ffmpeg", ("webp",), alpha=True),
    )
}
#: The formats that keep alpha (where a transparent overture can be written): the videos
#: editors and browsers take as overlays first, then the animations, then PNG frames.
ALPHA_FORMATS: tuple[str, ...] = tuple(
    sorted(
        (f.name for f in OUTPUT_FORMATS.values() if f.alpha),
        key=("mov", "webm", "apng", "webp", "gif", "zip", "frames").index,
    )
)
#: How thumbnails (and the sprite sheet, always JPEG) can be encoded: format -> file suffix.
THUMBNAIL_FORMATS: dict[str, str] = {"jpeg": "jpg", "webp": "webp"}
#: How a poster can be encoded: format -> file suffix (JPEG, or PNG with its alpha).
POSTER_FORMATS: dict[str, str] = {"jpeg": "jpg", "png": "png"}


def poster_format(transparent: bool) -> str:
    """``'png'`` for a transparent overture's poster (it keeps the alpha), else ``'jpeg'``."""
    return "png" if transparent else "jpeg"


#: The formats written as one file (the ones a job of the service can ask for).
FILE_FORMATS: tuple[str, ...] = tuple(f.name for f in OUTPUT_FORMATS.values() if f.is_file)
#: Output formats by path suffix; a path without one is a folder of PNG files (``frames``).
FORMATS: dict[str, str] = {f.suffix: f.name for f in OUTPUT_FORMATS.values() if f.is_file}


def format_info(name: str) -> OutputFormat:
    """The table's row for ``name``; :class:`OutputFormatError` for an unknown one."""
    try:
        return OUTPUT_FORMATS[name]
    except KeyError:
        known = ", ".join(OUTPUT_FORMATS)
        raise OutputFormatError(
            f"format must be one of {known}; got {name!r}", field="format", value=name
        ) from None


def output_format(path: str | os.PathLike[str]) -> str:
    """The format written to ``path``: ``mp4``, ``webm``, ``avi``, ``gif``, ``zip``, or
    ``frames`` (PNG files in a folder) for an existing folder or a path with no suffix.

    Raises :class:`OutputFormatError` for any other suffix.
    """
    path = Path(path)
    if path.is_dir() or not path.suffix:
        return "frames"
    try:
        return FORMATS[path.suffix.lower()]
    except KeyError:
        known = ", ".join(FORMATS)
        raise OutputFormatError(
            f"unknown output format {path.suffix!r}: use {known} or a folder",
            field="output",
            value=str(path),
        ) from None


def encoded_size(fmt: str, width: int, height: int) -> Size:
    """The size a decoder reads back: H.264 in yuv420p needs even sizes, so ``mp4``
    (``pads_even``) pads an odd width or height by one black column / row at the right /
    bottom."""
    if format_info(fmt).pads_even:
        return (width + width % 2, height + height % 2)
    return (width, height)
