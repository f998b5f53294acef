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
from typing import Literal

from engine.errors import OutputFormatError
from engine.fit import Size

Writer = Literal["ffmpeg", "avi", "png"]


@dataclass(frozen=True)
class OutputFormat:
    """One output format.

    ``suffix`` is the file's (empty for a folder of files); ``media_type`` what it is served
    as (None: not one file). ``writer``: ffmpeg (``encoder`` is its ``-c:v``), the AVI muxer
    (:class:`engine.media.AviWriter`) or the PNG writer. ``alpha``: the format could store
    transparency (frames are rendered opaque today: none is written). ``pads_even``: an odd
    width or height is padded by one black column / row (H.264 in yuv420p). ``max_fps``: the
    highest rate it plays as asked, when lower than the engine's, and ``max_fps_reason`` why.
    """

    name: str
    suffix: str
    media_type: str | None
    writer: Writer
    encoder: str
    alpha: bool = False
    pads_even: bool = False
    max_fps: float | None = None
    max_fps_reason: str = ""

    @property
    def is_file(self) -> bool:
        """One file (a video, an archive), not a folder."""
        return bool(self.suffix)


#: Every output format, by name, in the order the API lists them.
OUTPUT_FORMATS: dict[str, OutputFormat] = {
    f.name: f
    for f in (
        OutputFormat("mp4", ".mp4", "video/mp4", "ffmpeg", "libx264", pads_even=True),
        OutputFormat("webm", ".webm", "video/webm", "ffmpeg", "libvpx-vp9", alpha=True),
        OutputFormat("avi", ".avi", "video/x-msvideo", "avi", "rawvideo"),
        # Over 50 fps a GIF would play slower than its fps says.
        OutputFormat(
            "gif",
            ".gif",
            "image/gif",
            "ffmpeg",
            "gif",
            alpha=True,
            max_fps=50.0,
            max_fps_reason="its frame delays are whole centiseconds, and players stretch "
            "delays under 2 cs",
        ),
        OutputFormat("zip", ".zip", "application/zip", "png", "png", alpha=True),
        OutputFormat("frames", "", None, "png", "png", alpha=True),
    )
}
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
