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
``thumbnails``  thumbnails, stills and the sprite sheet's geometry
``formats``     the table of output formats
``base``        :class:`FrameWriter`, the interface every writer implements
``ffmpeg``      the ffmpeg command, its encoder arguments and :class:`FfmpegWriter`
``avi``         :class:`AviWriter`, the uncompressed AVI / OpenDML muxer
``writers``     the PNG / zip and threaded writers, and :func:`open_writer`
"""

from engine.media.avi import AviWriter
from engine.media.base import FrameWriter, Repeats
from engine.media.decode import (
    ImageInfo,
    decode_image,
    fit_image,
    flatten,
    load_image,
    peek_image,
    probe_image,
    read_source,
)
from engine.media.ffmpeg import (
    FfmpegWriter,
    bundled_ffmpeg,
    ffmpeg_command,
    ffmpeg_exe,
    ffmpeg_output_args,
    sends_yuv420,
)
from engine.media.formats import (
    FILE_FORMATS,
    FORMATS,
    OUTPUT_FORMATS,
    OutputFormat,
    encoded_size,
    format_info,
    output_format,
)
from engine.media.thumbnails import (
    SPRITE_MAX_PIXELS,
    THUMBNAIL_FORMATS,
    THUMBNAIL_MAX_ASPECT,
    SpriteSheet,
    encode_image,
    encode_still,
    shrink,
    sprite_size,
    thumbnail_size,
)
from engine.media.writers import PngWriter, ThreadedWriter, open_writer

__all__ = [
    "FILE_FORMATS",
    "FORMATS",
    "OUTPUT_FORMATS",
    "SPRITE_MAX_PIXELS",
    "THUMBNAIL_FORMATS",
    "THUMBNAIL_MAX_ASPECT",
    "AviWriter",
    "FfmpegWriter",
    "FrameWriter",
    "ImageInfo",
    "OutputFormat",
    "PngWriter",
    "Repeats",
    "SpriteSheet",
    "ThreadedWriter",
    "bundled_ffmpeg",
    "decode_image",
    "encode_image",
    "encode_still",
    "encoded_size",
    "ffmpeg_command",
    "ffmpeg_exe",
    "ffmpeg_output_args",
    "fit_image",
    "flatten",
    "format_info",
    "load_image",
    "open_writer",
    "output_format",
    "peek_image",
    "probe_image",
    "read_source",
    "sends_yuv420",
    "shrink",
    "sprite_size",
    "thumbnail_size",
]
