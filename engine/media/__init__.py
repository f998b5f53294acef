"""The engine's media edge: decoding input images, resampling them, encoding frames.

Everything that touches Pillow, imageio-ffmpeg or the file system lives here so that the core
(:mod:`engine.frames` and below) stays arrays in, arrays out.

Decoding
    :func:`probe_image` and :func:`load_image` accept JPEG (MPO too), PNG, WebP, BMP, TIFF and
    GIF (first frame). Every input becomes an ``(M, N, 3)`` uint8 array, or ``(M, N, 4)`` when
    it carries transparency (RGBA, LA, palette or PNG colour-key transparency). Greyscale,
    1-bit, palette, CMYK and YCbCr are converted to RGB; 16-bit greyscale is scaled
    (``round(v * 255 / 65535)``), not clipped. The EXIF orientation is applied.

Encoding
    :func:`open_writer` picks the format from the output path (:data:`FORMATS`; the one table
    of formats is :data:`OUTPUT_FORMATS`) and returns a :class:`FrameWriter` fed one frame at a
    time from a bounded queue by a thread, so that rendering the next frame overlaps encoding
    this one and memory stays flat. ffmpeg encodes, fed mp4 frames already converted to
    yuv420p (:mod:`engine.yuv`) and each run of one frame at the movie's ends (its lead and
    hold, :class:`Repeats`) once; the uncompressed ``.avi`` is written here directly
    (:class:`AviWriter`), from frames rendered in BGR order.

The package, one module per concern (as imageio keeps one plugin per file):

``decode``      probing, decoding and fitting input images
``thumbnails``  thumbnails and stills, the sprite sheet (ThumbnailWriter writes both)
``formats``     the tables of output formats (OUTPUT_FORMATS) and thumbnail formats
``base``        :class:`FrameWriter`, the interface every writer implements
``ffmpeg``      the ffmpeg command, its encoder arguments and :class:`FfmpegWriter`
``avi``         :class:`AviWriter`, the uncompressed AVI / OpenDML muxer
``writers``     the PNG / zip and threaded writers, and :func:`open_writer`

The names are loaded on first use (PEP 562), so that the format table
(:mod:`engine.media.formats`) is read without importing NumPy, Pillow's codecs or ffmpeg's
helpers: the command line builds its parser and the engine's specs import it cheaply.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from engine.media.avi import AviWriter as AviWriter
    from engine.media.base import FrameWriter as FrameWriter
    from engine.media.base import Repeats as Repeats
    from engine.media.decode import ImageInfo as ImageInfo
    from engine.media.decode import decode_image as decode_image
    from engine.media.decode import fit_image as fit_image
    from engine.media.decode import flatten as flatten
    from engine.media.decode import load_image as load_image
    from engine.media.decode import peek_image as peek_image
    from engine.media.decode import probe_image as probe_image
    from engine.media.decode import read_source as read_source
    from engine.media.ffmpeg import FfmpegWriter as FfmpegWriter
    from engine.media.ffmpeg import bundled_ffmpeg as bundled_ffmpeg
    from engine.media.ffmpeg import ffmpeg_command as ffmpeg_command
    from engine.media.ffmpeg import ffmpeg_exe as ffmpeg_exe
    from engine.media.ffmpeg import ffmpeg_output_args as ffmpeg_output_args
    from engine.media.ffmpeg import sends_yuv420 as sends_yuv420
    from engine.media.formats import FILE_FORMATS as FILE_FORMATS
    from engine.media.formats import FORMATS as FORMATS
    from engine.media.formats import OUTPUT_FORMATS as OUTPUT_FORMATS
    from engine.media.formats import POSTER_FORMATS as POSTER_FORMATS
    from engine.media.formats import THUMBNAIL_FORMATS as THUMBNAIL_FORMATS
    from engine.media.formats import OutputFormat as OutputFormat
    from engine.media.formats import encoded_size as encoded_size
    from engine.media.formats import format_info as format_info
    from engine.media.formats import output_format as output_format
    from engine.media.formats import poster_format as poster_format
    from engine.media.thumbnails import SPRITE_MAX_PIXELS as SPRITE_MAX_PIXELS
    from engine.media.thumbnails import THUMBNAIL_MAX_ASPECT as THUMBNAIL_MAX_ASPECT
    from engine.media.thumbnails import SpriteSheet as SpriteSheet
    from engine.media.thumbnails import ThumbnailWriter as ThumbnailWriter
    from engine.media.thumbnails import encode_image as encode_image
    from engine.media.thumbnails import encode_still as encode_still
    from engine.media.thumbnails import shrink as shrink
    from engine.media.thumbnails import sprite_size as sprite_size
    from engine.media.thumbnails import thumbnail_size as thumbnail_size
    from engine.media.thumbnails import write_poster as write_poster
    from engine.media.writers import PngWriter as PngWriter
    from engine.media.writers import ThreadedWriter as ThreadedWriter
    from engine.media.writers import open_writer as open_writer

# Each public name -> the module of this package that defines it.
_EXPORTS: dict[str, str] = {
    "AviWriter": "avi",
    "FrameWriter": "base",
    "Repeats": "base",
    "ImageInfo": "decode",
    "decode_image": "decode",
    "fit_image": "decode",
    "flatten": "decode",
    "load_image": "decode",
    "peek_image": "decode",
    "probe_image": "decode",
    "read_source": "decode",
    "FfmpegWriter": "ffmpeg",
    "bundled_ffmpeg": "ffmpeg",
    "ffmpeg_command": "ffmpeg",
    "ffmpeg_exe": "ffmpeg",
    "ffmpeg_output_args": "ffmpeg",
    "sends_yuv420": "ffmpeg",
    "FILE_FORMATS": "formats",
    "FORMATS": "formats",
    "OUTPUT_FORMATS": "formats",
    "OutputFormat": "formats",
    "encoded_size": "formats",
    "format_info": "formats",
    "output_format": "formats",
    "POSTER_FORMATS": "formats",
    "SPRITE_MAX_PIXELS": "thumbnails",
    "poster_format": "formats",
    "write_poster": "thumbnails",
    "THUMBNAIL_FORMATS": "formats",
    "THUMBNAIL_MAX_ASPECT": "thumbnails",
    "SpriteSheet": "thumbnails",
    "ThumbnailWriter": "thumbnails",
    "encode_image": "thumbnails",
    "encode_still": "thumbnails",
    "shrink": "thumbnails",
    "sprite_size": "thumbnails",
    "thumbnail_size": "thumbnails",
    "PngWriter": "writers",
    "ThreadedWriter": "writers",
    "open_writer": "writers",
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{module}"), name)
    globals()[name] = value  # once: later look-ups are plain attributes
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *_EXPORTS})
