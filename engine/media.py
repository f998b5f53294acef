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
    :func:`open_writer` picks the format from the output path (see :data:`FORMATS`) and returns
    a :class:`FrameWriter` fed one frame at a time from a bounded queue by a thread, so that
    rendering the next frame overlaps encoding this one and memory stays flat. ffmpeg encodes,
    fed mp4 frames already converted to yuv420p (:mod:`engine.yuv`) and each run of one frame
    at the movie's ends (its lead and hold, :class:`Repeats`) once; the uncompressed ``.avi``
    is written here directly (:class:`AviWriter`), from frames rendered in BGR order.
"""

from __future__ import annotations

import contextlib
import ctypes
import errno
import fcntl
import functools
import io
import os
import queue
import re
import shutil
import signal
import struct
import subprocess
import tempfile
import threading
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import NamedTuple

import numpy as np
from PIL import ExifTags, Image, ImageOps

from engine.errors import (
    ImageDecodeError,
    ImageError,
    ImageTooLargeError,
    OutputFormatError,
    RenderCanceled,
)
from engine.fit import Size, placement
from engine.imagefiles import INPUT_FORMATS, PrefetchedImage
from engine.kernels import rgb_to_yuv420
from engine.yuv import yuv420_bytes, yuv420_size

#: Output formats by path suffix; ``frames`` is a folder of PNG files.
FORMATS: dict[str, str] = {
    ".mp4": "mp4",
    ".webm": "webm",
    ".avi": "avi",
    ".gif": "gif",
    ".zip": "zip",
}

_RESAMPLE = Image.Resampling.LANCZOS
_BOMB_PIXELS = re.compile(r"\((\d+) pixels\)")
_PNG_END = b"IEND\xaeB`\x82"  # the IEND chunk type and its fixed CRC


@dataclass(frozen=True)
class ImageInfo:
    """What :func:`probe_image` learns: the size after EXIF orientation, Pillow's format name
    (``PNG``, ``JPEG``, ...) and the image's original mode (``RGB``, ``P``, ``I;16``, ...)."""

    width: int
    height: int
    format: str
    mode: str


# -- decoding ----------------------------------------------------------------------------------


def probe_image(data: bytes, max_pixels: int | None = None) -> ImageInfo:
    """Decode ``data`` completely and describe it.

    Parameters
    ----------
    data : bytes
        The file's bytes.
    max_pixels : int or None
        Refuse images with more than ``width * height`` pixels (the decompression-bomb guard).
        The header's size is checked before any pixel is decoded. Pillow's own hard ceiling,
        ``2 * PIL.Image.MAX_IMAGE_PIXELS``, still applies when this is None or larger.

    Raises
    ------
    ImageDecodeError
        Empty, corrupt, truncated or mislabelled data (an HTML page named ``.png``).
    ImageTooLargeError
        More pixels than ``max_pixels`` (``.pixels``, ``.limit``).
    """
    with _open(data, max_pixels) as im:
        return _info(im)


def load_image(source: str | os.PathLike[str] | bytes, max_pixels: int | None = None) -> np.ndarray:
    """Decode an image file (a path or its bytes) into an ``(M, N, 3|4)`` uint8 array.

    The EXIF orientation is applied; images with transparency keep it as a fourth channel.
    Raises like :func:`probe_image`, and :class:`ImageError` for a file that cannot be read.
    """
    return decode_image(read_source(source), max_pixels)[0]


def peek_image(data: bytes, max_pixels: int | None = None) -> ImageInfo:
    """Identify ``data`` and check its size from the header alone, decoding no pixel.

    Cheap, but a truncated or corrupt file passes: :func:`probe_image` is the full check.
    Raises :class:`ImageDecodeError` (not an image) or :class:`ImageTooLargeError`.
    """
    with _open(data, max_pixels, load=False) as im:
        try:
            return _info(im, loaded=False)
        except Exception as exc:  # a header Pillow could identify but not read through
            raise ImageDecodeError(f"corrupt {im.format} image: {exc}", value=im.format) from None


def decode_image(
    data: bytes, max_pixels: int | None = None, *, decoded: Image.Image | None = None
) -> tuple[np.ndarray, ImageInfo]:
    """Decode once and return both the pixels (as :func:`load_image`) and the
    :class:`ImageInfo` (as :func:`probe_image`). ``decoded``: ``data`` already decoded by
    Pillow (:meth:`PrefetchedImage.image`); the checks are the same."""
    with _open(data, max_pixels, decoded=decoded) as im:
        info = _info(im)
        try:
            # In place when the image is this call's own: a copy of every pixel fewer.
            if decoded is None:
                ImageOps.exif_transpose(im, in_place=True)
                oriented = im
            else:
                oriented = ImageOps.exif_transpose(im)
            pixels = _to_array(oriented)
        except (ImageError, MemoryError):
            # Running out of memory says nothing about the file: never report it as bad input.
            raise
        except Exception as exc:  # Pillow reports bad EXIF or exotic modes many ways
            raise ImageDecodeError(
                f"cannot convert the {im.mode} image: {exc}", value=im.mode
            ) from None
    return pixels, info


def read_source(source: str | os.PathLike[str] | bytes | PrefetchedImage) -> bytes:
    """The bytes of an image given as a path, as bytes or prefetched (:class:`ImageError` if
    unreadable)."""
    if isinstance(source, (bytes, bytearray, memoryview)):
        return bytes(source)
    if isinstance(source, PrefetchedImage):
        data = source.data()
        if data is not None:
            return data
        source = source.path  # read again, for the error
    try:
        return Path(source).read_bytes()
    except OSError as exc:
        raise ImageError(
            f"cannot read {os.fspath(source)!r}: {exc.strerror}", value=os.fspath(source)
        ) from None


def _open(
    data: bytes, max_pixels: int | None, *, load: bool = True, decoded: Image.Image | None = None
) -> Image.Image:
    if not data:
        raise ImageDecodeError("the image file is empty", value=0)
    if decoded is not None and decoded.format in INPUT_FORMATS and load:
        return _checked(decoded, data, max_pixels)
    try:
        im = Image.open(io.BytesIO(data), formats=list(INPUT_FORMATS))
    except (Image.DecompressionBombError, Image.DecompressionBombWarning) as exc:
        # Pillow's own ceiling, hit before we could read the size ourselves.
        match = _BOMB_PIXELS.search(str(exc))
        pixels = int(match.group(1)) if match else -1
        factor = 2 if isinstance(exc, Image.DecompressionBombError) else 1
        ceiling = factor * (Image.MAX_IMAGE_PIXELS or 0)
        limit = ceiling if max_pixels is None else min(max_pixels, ceiling)
        raise _too_large(pixels, limit) from None
    except Exception as exc:
        # Pillow names the in-memory file object in its message; the reason is all we keep.
        reason = re.sub(r"\s*<_io\.BytesIO object at 0x[0-9a-f]+>", "", str(exc)).strip()
        raise ImageDecodeError(
            f"not a supported image ({', '.join(INPUT_FORMATS)}): {reason}", value=_head(data)
        ) from None
    _checked(im, data, max_pixels, loaded=False)  # the size, before any pixel is decoded
    if not load:
        return im
    try:
        # Loading decodes every pixel: a truncated or corrupt file fails here, not later.
        # (Pillow's LOAD_TRUNCATED_IMAGES stays at its default, False: it is never set here.)
        im.load()
    except MemoryError:
        im.close()
        raise
    except Exception as exc:
        im.close()
        raise ImageDecodeError(
            f"corrupt or truncated {im.format} image: {exc}", value=im.format
        ) from None
    return _checked(im, data, max_pixels)


def _checked(
    im: Image.Image, data: bytes, max_pixels: int | None, *, loaded: bool = True
) -> Image.Image:
    """``im`` (opened from ``data``) within ``max_pixels`` and, once loaded, not truncated."""
    pixels = im.width * im.height
    if max_pixels is not None and pixels > max_pixels:
        im.close()
        raise _too_large(pixels, max_pixels, (im.width, im.height))
    if loaded and im.format == "PNG" and _PNG_END not in data:
        # Pillow accepts a PNG cut off after its last image data; the file is still truncated.
        im.close()
        raise ImageDecodeError("truncated PNG image: no IEND chunk", value=im.format)
    return im


def _too_large(pixels: int, limit: int, size: Size | None = None) -> ImageTooLargeError:
    what = f"{size[0]}x{size[1]} = {pixels}" if size else str(pixels)
    return ImageTooLargeError(
        f"image has {what} pixels, more than the limit of {limit}", pixels=pixels, limit=limit
    )


def _head(data: bytes) -> str:
    return repr(bytes(data[:16]))


def _info(im: Image.Image, *, loaded: bool = True) -> ImageInfo:
    width, height = im.size
    if im.format == "PNG" and not loaded:
        # Pillow's PNG getexif() decodes the whole image to find an eXIf chunk placed after the
        # pixels; before loading, only one placed before them (the usual place) is known.
        orientation = _exif_orientation(im.info.get("exif"))
    else:
        orientation = im.getexif().get(ExifTags.Base.Orientation)
    if orientation in (5, 6, 7, 8):  # the transposing orientations swap the axes
        width, height = height, width
    return ImageInfo(width=width, height=height, format=im.format or "", mode=im.mode)


def _exif_orientation(raw: bytes | None) -> int | None:
    if not raw:
        return None
    exif = Image.Exif()
    exif.load(raw)
    return exif.get(ExifTags.Base.Orientation)


def _to_array(im: Image.Image) -> np.ndarray:
    mode = im.mode
    if mode.startswith("I;16") or mode in ("I", "F"):
        values = np.asarray(im)
        if mode == "F":
            grey = np.clip(np.rint(values), 0, 255).astype(np.uint8)
        else:
            # 16-bit samples (mode I is read as 16-bit data too): scale to 8 bits with
            # rounding so that 65535 -> 255 and mid-grey stays mid-grey.
            wide = np.clip(values.astype(np.int64), 0, 65535)
            grey = ((wide * 255 + 32767) // 65535).astype(np.uint8)
        return np.repeat(grey[:, :, None], 3, axis=2)
    target = "RGBA" if im.has_transparency_data else "RGB"
    # convert() to the image's own mode would only copy it: peak memory, not pixels.
    return np.asarray(im if im.mode == target else im.convert(target))


# -- resampling --------------------------------------------------------------------------------


def fit_image(image: np.ndarray, size: Size, fit: str) -> np.ndarray:
    """Resample ``image`` to a frame of ``size`` = ``(width, height)`` under ``fit``.

    ``contain`` returns an ``(H, W, 4)`` array whose uncovered margin is transparent (alpha 0),
    so the background shows through; ``cover`` (centre crop) and ``stretch`` keep the input's
    channels. An image already of that size is returned as is. Alpha is resampled
    premultiplied (Pillow's rule), so transparent pixels do not bleed their colour.
    """
    height, width = image.shape[:2]
    if (width, height) == tuple(size):
        return image
    place = placement((width, height), size, fit)
    resized = np.asarray(Image.fromarray(image).resize(place.size, _RESAMPLE, box=place.box))
    if place.size == tuple(size):
        return resized
    canvas = np.zeros((size[1], size[0], 4), np.uint8)
    window = canvas[place.y : place.y + place.height, place.x : place.x + place.width]
    window[..., : resized.shape[2]] = resized
    if resized.shape[2] == 3:
        window[..., 3] = 255
    return canvas


def flatten(image: np.ndarray, color: tuple[int, int, int]) -> np.ndarray:
    """Composite an ``(M, N, 4)`` image over a solid colour; RGB input is returned as is."""
    if image.shape[2] == 3:
        return image
    alpha = image[..., 3:4].astype(np.float32) / 255.0
    rgb = image[..., :3] * alpha + np.asarray(color, np.float32) * (1.0 - alpha)
    flat: np.ndarray = np.rint(rgb).astype(np.uint8)
    return flat


THUMBNAIL_FORMATS: dict[str, str] = {"jpeg": "jpg", "webp": "webp"}  # format -> suffix


def shrink(frame: np.ndarray, width: int) -> np.ndarray:
    """A copy of ``frame`` of its :func:`thumbnail_size` for ``width`` (aspect ratio kept)."""
    size = thumbnail_size((frame.shape[1], frame.shape[0]), width)
    small = Image.fromarray(frame).resize(size, Image.Resampling.BILINEAR, reducing_gap=2.0)
    return np.asarray(small)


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


# -- encoding ----------------------------------------------------------------------------------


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
    """The size a decoder reads back: H.264 in yuv420p needs even sizes, so ``mp4`` pads an odd
    width or height by one black column / row at the right / bottom."""
    if fmt == "mp4":
        return (width + width % 2, height + height % 2)
    return (width, height)


class Repeats(NamedTuple):
    """Runs of one frame at the ends of a movie of ``total`` frames: frames ``1..first`` are
    frame 0 again, and the last ``last`` frames are the one before them again (an overture's
    lead and hold). ffmpeg is sent each run's frame once and repeats it itself."""

    first: int = 0
    last: int = 0
    total: int = 0

    def repeated(self, k: int) -> bool:
        """Frame ``k`` is a repeat, not sent."""
        return 1 <= k <= self.first or k >= self.total - self.last


def ffmpeg_output_args(
    fmt: str,
    width: int,
    height: int,
    repeats: Repeats | None = None,
    pixels: str = "rgb24",
) -> list[str]:
    """The ffmpeg encoder and muxer arguments used for ``fmt`` (after ``-i``).

    ``mp4``: H.264 (libx264, preset veryfast, CRF 20), yuv420p with the BT.709 matrix and tags,
    ``+faststart`` so browsers start playing before the download ends. ``webm``: VP9 (libvpx,
    CRF 32, constant quality, ``-deadline good -cpu-used 4 -row-mt 1``), yuv420p. ``avi``:
    uncompressed ``rawvideo`` bgr24, like the paper's movies. ``gif``: a palette per frame
    (``palettegen=stats_mode=single`` / ``paletteuse=new=1``) so nothing is buffered.

    ``pixels``: what the input frames are, ``rgb24`` (the colour conversion and the even-size
    padding are ffmpeg's ``pad`` and ``scale`` filters) or ``yuv420p`` (:mod:`engine.yuv`, for
    ``mp4`` and ``webm``: the frames arrive converted and padded, and no filter is needed).
    ``repeats``: the frames at the ends that are not sent are made by ffmpeg's ``tpad``
    (``clone``) at the end of the filter chain, after any colour conversion, so each run's
    frame is converted once; the encoder still receives every frame.
    """
    args = _encoder_args(fmt, width, height)
    if pixels == "yuv420p":
        if not sends_yuv420(fmt, width, height):
            raise OutputFormatError(f"{fmt} is not encoded from yuv420p frames", value=fmt)
        at = args.index("-vf")
        args = args[:at] + args[at + 2 :]
    if repeats is None or not (repeats.first or repeats.last):
        return args
    tpad = f"tpad=start_mode=clone:start={repeats.first}:stop_mode=clone:stop={repeats.last}"
    if "-vf" not in args:
        return ["-vf", tpad, *args]
    at = args.index("-vf") + 1
    return [*args[:at], f"{args[at]},{tpad}", *args[at + 1 :]]


def sends_yuv420(fmt: str, width: int, height: int) -> bool:
    """The writer sends ffmpeg BT.709 yuv420p frames (:mod:`engine.yuv`): for mp4 (odd sides
    padded, as it pads them anyway) and for webm of even size (VP9 keeps an odd side odd,
    and gets rgb24 then)."""
    return fmt == "mp4" or (fmt == "webm" and yuv420_size(width, height) == (width, height))


# The colour tags of BT.709 limited range: of the encoded stream, and of yuv420p input frames.
_BT709_TAGS = ("-colorspace", "bt709", "-color_primaries", "bt709", "-color_trc", "bt709",
               "-color_range", "tv")  # fmt: skip


def _encoder_args(fmt: str, width: int, height: int) -> list[str]:
    bt709 = "scale=out_color_matrix=bt709:out_range=tv,format=yuv420p"
    tags = list(_BT709_TAGS)
    if fmt == "mp4":
        pad = "pad=ceil(iw/2)*2:ceil(ih/2)*2," if width % 2 or height % 2 else ""
        return [
            "-vf",
            pad + bt709,
            "-c:v",
            "libx264",
            "-preset",
            "veryfast",
            "-crf",
            "20",
            "-pix_fmt",
            "yuv420p",
            *tags,
            "-movflags",
            "+faststart",
            "-f",
            "mp4",
        ]
    if fmt == "webm":
        return [
            "-vf",
            bt709,
            "-c:v",
            "libvpx-vp9",
            "-crf",
            "32",
            "-b:v",
            "0",
            "-deadline",
            "good",
            "-cpu-used",
            "4",
            "-row-mt",
            "1",
            "-pix_fmt",
            "yuv420p",
            *tags,
            "-f",
            "webm",
        ]
    if fmt == "avi":
        return ["-c:v", "rawvideo", "-pix_fmt", "bgr24", "-f", "avi"]
    if fmt == "gif":
        return [
            "-vf",
            "split[a][b];[a]palettegen=stats_mode=single[p];[b][p]paletteuse=new=1",
            "-loop",
            "0",
            "-f",
            "gif",
        ]
    raise OutputFormatError(f"ffmpeg does not write {fmt!r}", value=fmt)


def ffmpeg_command(
    fmt: str,
    width: int,
    height: int,
    fps: float,
    output: str,
    source: str = "-",
    repeats: Repeats | None = None,
    pixels: str = "rgb24",
) -> list[str]:
    """The whole ffmpeg command reading raw frames from ``source`` (stdin by default):
    ``rgb24`` of ``width x height``, or ``yuv420p`` planes of the even size, tagged BT.709
    limited range (see :func:`ffmpeg_output_args`)."""
    rate = Fraction(fps).limit_denominator(1001)
    if pixels == "yuv420p":
        width, height = yuv420_size(width, height)
        tags = list(_BT709_TAGS)
    elif pixels == "rgb24":
        tags = []
    else:
        raise OutputFormatError(f"ffmpeg is sent rgb24 or yuv420p, not {pixels!r}", value=pixels)
    return [
        ffmpeg_exe(),
        "-hide_banner",
        "-loglevel",
        "error",
        "-y",
        "-f",
        "rawvideo",
        "-pix_fmt",
        pixels,
        *tags,
        "-s",
        f"{width}x{height}",
        "-r",
        f"{rate.numerator}/{rate.denominator}",
        "-i",
        source,
        *ffmpeg_output_args(fmt, width, height, repeats, pixels),
        output,
    ]


@functools.cache
def ffmpeg_exe() -> str:
    """The ffmpeg binary imageio-ffmpeg ships (or the one ``IMAGEIO_FFMPEG_EXE`` names).

    imageio-ffmpeg's own lookup runs ``ffmpeg -version`` to check the binary, 20 ms of every
    command-line render; its wheel's binary is taken as it is when it is there.
    """
    import imageio_ffmpeg

    if not os.environ.get("IMAGEIO_FFMPEG_EXE"):
        with contextlib.suppress(ImportError, AttributeError, KeyError):
            from imageio_ffmpeg._definitions import FNAME_PER_PLATFORM, get_platform
            from imageio_ffmpeg._utils import _get_bin_dir

            bundled = Path(_get_bin_dir()) / FNAME_PER_PLATFORM[get_platform()]
            if bundled.is_file() and os.access(bundled, os.X_OK):
                return str(bundled)
    return str(imageio_ffmpeg.get_ffmpeg_exe())


class FrameWriter:
    """Receives ``(H, W, 3)`` uint8 frames in order and writes them to one output.

    Use as a context manager, or call :meth:`close` after the last frame (which moves the
    output into place) or :meth:`abort` on failure (which removes everything written).
    """

    format: str
    path: Path
    #: The order of the channels :meth:`write` expects: ``"rgb"``, or ``"bgr"`` for a writer
    #: that stores BGR as it comes (render the frames in that order: no per-frame conversion).
    channels: str = "rgb"

    def write(self, frame: np.ndarray) -> None:
        raise NotImplementedError

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        """Finish the output and move it into place. ``should_stop``: polled while an encoder
        still works after the last frame (ffmpeg repeating a long hold); true aborts and
        raises :class:`RenderCanceled`."""
        raise NotImplementedError

    def abort(self) -> None:
        raise NotImplementedError

    def interrupt(self) -> None:
        """Unblock a :meth:`write` stuck in another thread (before :meth:`abort`)."""

    def __enter__(self) -> FrameWriter:
        return self

    def __exit__(self, exc_type: object, exc: object, tb: object) -> None:
        if exc_type is None:
            self.close()
        else:
            self.abort()


def open_writer(
    path: str | os.PathLike[str],
    width: int,
    height: int,
    fps: float,
    *,
    queue_frames: int = 2,
    repeats: Repeats | None = None,
) -> FrameWriter:
    """Open the writer for ``path`` (format from :func:`output_format`).

    Files are written under a temporary name beside ``path`` and renamed on :meth:`close`; a
    PNG folder receives ``frame_00000.png``, ``frame_00001.png``, ... directly. Frames are
    handed to the encoder by a thread through a queue of ``queue_frames`` frames.

    ``repeats``: the movie's runs of one frame at its ends (every frame is still written to
    the writer, each repeat as the same array object as its run's frame). ffmpeg is sent each
    run's frame once (:func:`ffmpeg_output_args`); a repeat that is another array is an error.
    A frame given again as the same object is encoded once for PNG frames, whatever the run.

    An ``.avi`` is written by :class:`AviWriter`, without ffmpeg, and takes BGR frames
    (``writer.channels == "bgr"``).
    """
    path = Path(path)
    fmt = output_format(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    writer: FrameWriter
    if fmt == "frames":
        writer = _PngWriter(path, fmt, None)
    elif fmt == "zip":
        writer = _PngWriter(path, fmt, _partial(path))
    elif fmt == "avi":
        writer = AviWriter(path, width, height, fps)
    else:
        writer = _FfmpegWriter(path, fmt, width, height, fps, repeats)
    return _ThreadedWriter(writer, queue_frames) if queue_frames > 0 else writer


def _partial(path: Path) -> Path:
    return path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.part")


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


_LIBC = _libc()  # loaded at import: the child must not dlopen between fork and exec
_PR_SET_PDEATHSIG = 1


def _die_with_this_thread() -> Callable[[], None] | None:
    """A ``preexec_fn`` asking Linux to SIGKILL the child when the thread that started it
    ends (its process killed included): an encoder left behind by a killed worker would be
    re-parented to init and go on eating memory. None where ``prctl`` does not exist.

    Linux ties the signal to the creating *thread*: the writer is opened by the render's own
    thread, which outlives it (a render ends by closing or aborting its writer)."""
    if _LIBC is None or not hasattr(_LIBC, "prctl"):
        return None
    parent = os.getpid()
    prctl = _LIBC.prctl

    def setup() -> None:
        prctl(_PR_SET_PDEATHSIG, signal.SIGKILL, 0, 0, 0)
        if os.getppid() != parent:  # the parent died before the request was in place
            os._exit(1)

    return setup


_STOP_POLL_SECONDS = 0.05
_NO_SPACE = re.compile(r"No space left on device", re.I)
_OUT_OF_MEMORY = re.compile(r"malloc of size \d+ failed|Cannot allocate memory|out of memory", re.I)


class _FfmpegWriter(FrameWriter):
    def __init__(
        self, path: Path, fmt: str, width: int, height: int, fps: float, repeats: Repeats | None
    ) -> None:
        self.path, self.format, self._size = path, fmt, (width, height)
        self._partial = _partial(path)
        self._repeats = repeats
        self._count = 0
        self._sent: np.ndarray | None = None  # the last frame sent, which ffmpeg may repeat
        # mp4 / webm frames go converted to yuv420p (half the bytes, no conversion in ffmpeg)
        yuv = sends_yuv420(fmt, width, height)
        self._yuv = np.empty(yuv420_bytes(width, height), np.uint8) if yuv else None
        self._stderr = tempfile.TemporaryFile()  # noqa: SIM115 (lives as long as ffmpeg)
        command = ffmpeg_command(
            fmt,
            width,
            height,
            fps,
            str(self._partial),
            repeats=repeats,
            pixels="rgb24" if self._yuv is None else "yuv420p",
        )
        self._process = subprocess.Popen(
            command,
            stdin=subprocess.PIPE,
            stdout=subprocess.DEVNULL,
            stderr=self._stderr,
            preexec_fn=_die_with_this_thread(),
        )
        if hasattr(fcntl, "F_SETPIPE_SZ") and self._process.stdin is not None:
            # A 1 MiB pipe instead of 64 KiB: sixteen times fewer wake-ups per 1080p frame.
            with contextlib.suppress(OSError):
                fcntl.fcntl(self._process.stdin.fileno(), fcntl.F_SETPIPE_SZ, 1 << 20)

    def write(self, frame: np.ndarray) -> None:
        k = self._count
        self._count += 1
        if self._repeats is not None and self._repeats.repeated(k):
            if frame is not self._sent:
                raise ValueError(f"frame {k} is not the frame that ffmpeg repeats there")
            return
        _check_frame(frame, self._size)
        assert self._process.stdin is not None
        data = np.ascontiguousarray(frame) if self._yuv is None else rgb_to_yuv420(frame, self._yuv)
        try:
            self._process.stdin.write(data.data.cast("B"))
        except (BrokenPipeError, ValueError):
            raise self._failure() from None
        self._sent = frame if self._repeats is not None else None

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        assert self._process.stdin is not None
        self._sent = None
        if self._repeats is not None and self._count != self._repeats.total:
            total = self._repeats.total
            self.abort()
            raise ValueError(f"{self._count} frames written of the {total} the repeats assume")
        with contextlib.suppress(BrokenPipeError):
            self._process.stdin.close()
        if self._wait(should_stop) != 0:
            error = self._failure()
            self.abort()
            raise error
        self._stderr.close()
        os.replace(self._partial, self.path)
        return self.path

    def _wait(self, should_stop: Callable[[], bool] | None) -> int:
        """ffmpeg's exit status; while it runs, ``should_stop`` is asked every
        :data:`_STOP_POLL_SECONDS` (its tail can be a thousand repeated frames to encode)."""
        while True:
            try:
                return self._process.wait(timeout=_STOP_POLL_SECONDS)
            except subprocess.TimeoutExpired:
                if should_stop is not None and should_stop():
                    self.abort()
                    raise RenderCanceled(
                        f"render canceled while ffmpeg encoded the last of {self._count} frames",
                        value=self._count,
                    ) from None

    def interrupt(self) -> None:
        self._process.kill()

    def abort(self) -> None:
        self._process.kill()
        self._process.wait()
        if self._process.stdin is not None:
            with contextlib.suppress(BrokenPipeError):
                self._process.stdin.close()
        self._stderr.close()
        self._partial.unlink(missing_ok=True)

    def _failure(self) -> RuntimeError | MemoryError | OSError:
        """ffmpeg's error: its last line, or the allocation that failed when it ran out of
        memory (its first line then; the last only says that nothing was written), or an
        ``OSError`` ENOSPC when it found the disk full."""
        self._process.wait()
        self._stderr.seek(0)
        lines = self._stderr.read().decode(errors="replace").strip().splitlines()
        short = [line for line in lines if _OUT_OF_MEMORY.search(line)]
        if short:
            return MemoryError(f"ffmpeg ran out of memory writing {self.format}: {short[0]}")
        full = [line for line in lines if _NO_SPACE.search(line)]
        if full:
            return OSError(errno.ENOSPC, f"ffmpeg could not write {self.format}: {full[0]}")
        detail = lines[-1] if lines else f"exit status {self._process.returncode}"
        return RuntimeError(f"ffmpeg could not write {self.format}: {detail}")


_AVI_RIFF_LIMIT = 1 << 30  # OpenDML: each RIFF chunk under 1 GiB, so that old readers cope
_AVI_SUPER_ENTRIES = 256  # RIFF chunks the super index has room for: 256 GiB of video
_AVI_CHUNK = b"00db"  # stream 0, uncompressed DIB


class AviWriter(FrameWriter):
    """Uncompressed AVI (BGR24 DIB, top-down), written straight from the frames' bytes.

    The file ffmpeg's ``-c:v rawvideo -pix_fmt bgr24 -f avi`` would hold, without the pipe
    and the second copy: each ``00db`` chunk is the frame's memory as it is. Files over 1 GiB
    follow OpenDML (AVI 2.0): the first ``RIFF AVI`` and then ``RIFF AVIX`` chunks of under
    1 GiB each, each ``movi`` list indexed by an ``ix00`` standard index, all reached from the
    ``indx`` super index in the stream header; the first RIFF also has an ``idx1`` for AVI 1.0
    readers. Takes ``(H, W, 3)`` uint8 frames in **BGR** order. DIB rows are padded to a
    multiple of 4 bytes: when ``3 * W`` is not one, each frame is copied into a padded buffer
    first (ffmpeg's own muxer leaves them unpadded, which the format does not allow).
    """

    channels = "bgr"

    def __init__(self, path: Path, width: int, height: int, fps: float) -> None:
        if width < 1 or height < 1:
            raise ValueError(f"AVI frame size must be positive, got {width}x{height}")
        self.path, self.format, self._size = path, "avi", (width, height)
        self._rate = Fraction(fps).limit_denominator(1001)
        stride = -(-width * 3 // 4) * 4
        self._frame_bytes = stride * height
        self._padded = np.zeros((height, stride), np.uint8) if stride != width * 3 else None
        self._riff_limit = _AVI_RIFF_LIMIT
        self._partial = _partial(path)
        self._fd = os.open(self._partial, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        self._riffs: list[tuple[int, int, int]] = []  # (ix00 offset, ix00 size, frames)
        self._first_riff_frames = 0
        self._total = 0
        try:
            header = self._header()
            self._pos = len(header)
            os.write(self._fd, header)
            self._riff_start = 0
            self._movi = len(header) - 4  # the 'movi' fourcc, idx1's origin
            self._offsets: list[int] = []  # this RIFF's chunk data offsets
        except BaseException:
            self.abort()
            raise

    def _header(self) -> bytes:
        width, height = self._size
        scale, rate = self._rate.denominator, self._rate.numerator
        usec = round(1e6 * scale / rate)
        avih = struct.pack(
            "<10I16x",
            usec,
            min((self._frame_bytes + 8) * rate // scale, 0xFFFFFFFF),
            0,
            0x910,  # AVIF_HASINDEX | AVIF_ISINTERLEAVED | AVIF_TRUSTCKTYPE
            self._first_riff_frames,
            0,
            1,
            self._frame_bytes,
            width,
            height,
        )
        strh = struct.pack(
            "<4s4sIHH8I4h",
            b"vids",
            b"\0\0\0\0",
            0,
            0,
            0,
            0,
            scale,
            rate,
            0,
            self._total,
            self._frame_bytes,
            0xFFFFFFFF,
            0,
            0,
            0,
            min(width, 0x7FFF),  # rcFrame is 16-bit; readers take the size from strf
            min(height, 0x7FFF),
        )
        # A negative height: rows top-down, as the frames are in memory.
        strf = struct.pack(
            "<IiiHHIIiiII", 40, width, -height, 1, 24, 0, self._frame_bytes, 0, 0, 0, 0
        )
        entries = b"".join(struct.pack("<QII", *riff) for riff in self._riffs)
        indx = struct.pack("<HBBI4s12x", 4, 0, 0, len(self._riffs), _AVI_CHUNK) + entries.ljust(
            16 * _AVI_SUPER_ENTRIES, b"\0"
        )
        strl = _list(b"strl", _chunk(b"strh", strh) + _chunk(b"strf", strf) + _chunk(b"indx", indx))
        odml = _list(b"odml", _chunk(b"dmlh", struct.pack("<I244x", self._total)))
        hdrl = _list(b"hdrl", _chunk(b"avih", avih) + strl + odml)
        # The RIFF and movi sizes are patched when the first RIFF closes.
        return b"RIFF\0\0\0\0AVI " + hdrl + b"LIST\0\0\0\0movi"

    def write(self, frame: np.ndarray) -> None:
        _check_frame(frame, self._size)
        chunk = 8 + self._frame_bytes
        n = len(self._offsets) + 1
        closing = 32 + 8 * n + (8 + 16 * n if not self._riffs else 0)  # ix00 (+ idx1)
        if self._offsets and self._pos + chunk + closing - self._riff_start > self._riff_limit:
            self._close_riff()
            self._open_riff()
        if self._padded is not None:
            self._padded[:, : frame.shape[1] * 3] = frame.reshape(frame.shape[0], -1)
            data = self._padded
        else:
            data = np.ascontiguousarray(frame)
        head = _AVI_CHUNK + struct.pack("<I", self._frame_bytes)
        parts: list[bytes | memoryview] = [head, data.data.cast("B")]
        expected = chunk
        while parts:  # os.writev may write less than asked (a signal, a full disk)
            written = os.writev(self._fd, parts)
            expected -= written
            parts = _advance(parts, written)
        self._offsets.append(self._pos + 8)
        self._pos += chunk
        self._total += 1

    def _close_riff(self) -> None:
        base = self._riff_start
        entries = b"".join(struct.pack("<II", offset - base, self._frame_bytes)
                           for offset in self._offsets)  # fmt: skip
        ix00 = _chunk(
            b"ix00",
            struct.pack("<HBBI4sQI", 2, 0, 1, len(self._offsets), _AVI_CHUNK, base, 0) + entries,
        )
        ix00_at = self._pos
        self._write_all(ix00)
        self._riffs.append((ix00_at, len(ix00), len(self._offsets)))
        movi_end = self._pos
        os.pwrite(self._fd, struct.pack("<I", movi_end - (self._movi + 4) + 4), self._movi - 4)
        if len(self._riffs) == 1:
            self._first_riff_frames = len(self._offsets)
            idx1 = b"".join(struct.pack("<4sIII", _AVI_CHUNK, 0x10, offset - 8 - self._movi,
                                        self._frame_bytes) for offset in self._offsets)  # fmt: skip
            self._write_all(_chunk(b"idx1", idx1))
        os.pwrite(self._fd, struct.pack("<I", self._pos - base - 8), base + 4)

    def _open_riff(self) -> None:
        if len(self._riffs) >= _AVI_SUPER_ENTRIES:
            raise RuntimeError(f"AVI longer than {_AVI_SUPER_ENTRIES} RIFF chunks")
        self._riff_start = self._pos
        self._movi = self._pos + 20
        self._offsets = []
        self._write_all(b"RIFF\0\0\0\0AVIXLIST\0\0\0\0movi")

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            view = view[os.write(self._fd, view) :]
        self._pos += len(data)

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        try:
            self._close_riff()
            # The header again, now with the counts and the super index; the sizes of the
            # first RIFF and its movi list, at either end, were written by _close_riff.
            header = self._header()
            os.pwrite(self._fd, header[8:-8], 8)
            os.close(self._fd)
            self._fd = -1
        except BaseException:
            self.abort()
            raise
        os.replace(self._partial, self.path)
        return self.path

    def abort(self) -> None:
        if self._fd >= 0:
            os.close(self._fd)
            self._fd = -1
        self._partial.unlink(missing_ok=True)


def _chunk(fourcc: bytes, data: bytes) -> bytes:
    pad = b"\0" if len(data) % 2 else b""
    return fourcc + struct.pack("<I", len(data)) + data + pad


def _list(kind: bytes, data: bytes) -> bytes:
    return _chunk(b"LIST", kind + data)


def _advance(parts: list[bytes | memoryview], written: int) -> list[bytes | memoryview]:
    while parts and written >= len(parts[0]):
        written -= len(parts[0])
        parts = parts[1:]
    if parts and written:
        parts = [memoryview(parts[0])[written:], *parts[1:]]
    return parts


class _PngWriter(FrameWriter):
    """PNG frames, sorted by name, into a folder or (``partial`` given) a zip archive."""

    def __init__(self, path: Path, fmt: str, partial: Path | None) -> None:
        self.path, self.format, self._partial = path, fmt, partial
        self._count = 0
        self._last: tuple[np.ndarray, bytes] | None = None  # a frame given again is not re-encoded
        self._written: list[Path] = []
        self._made_folder = False
        self._zip: zipfile.ZipFile | None = None
        if partial is not None:
            # PNG is already deflated: storing avoids compressing twice.
            self._zip = zipfile.ZipFile(partial, "w", compression=zipfile.ZIP_STORED)
        else:
            self._made_folder = not path.exists()
            path.mkdir(parents=True, exist_ok=True)

    def write(self, frame: np.ndarray) -> None:
        name = f"frame_{self._count:05d}.png"
        self._count += 1
        if self._last is not None and self._last[0] is frame:
            data = self._last[1]
        else:
            buffer = io.BytesIO()
            # Level 1: most of the size for a fraction of the default level's time.
            Image.fromarray(frame).save(buffer, format="PNG", compress_level=1)
            data = buffer.getvalue()
            self._last = (frame, data)
        if self._zip is not None:
            self._zip.writestr(name, data)
        else:
            target = self.path / name
            target.write_bytes(data)
            self._written.append(target)

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        self._last = None
        if self._zip is not None and self._partial is not None:
            self._zip.close()
            os.replace(self._partial, self.path)
        return self.path

    def abort(self) -> None:
        if self._zip is not None and self._partial is not None:
            self._zip.close()
            self._partial.unlink(missing_ok=True)
            return
        for written in self._written:
            written.unlink(missing_ok=True)
        if self._made_folder:
            shutil.rmtree(self.path, ignore_errors=True)


class _ThreadedWriter(FrameWriter):
    """Hands frames to ``inner`` from a thread through a bounded queue."""

    _DONE = None

    def __init__(self, inner: FrameWriter, depth: int) -> None:
        self.inner, self.format, self.path = inner, inner.format, inner.path
        self.channels = inner.channels
        self._queue: queue.Queue[np.ndarray | None] = queue.Queue(maxsize=depth)
        self._error: BaseException | None = None
        self._stopping = False
        self._thread = threading.Thread(target=self._run, name="overture-writer", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while (frame := self._queue.get()) is not None:
            if self._error is None and not self._stopping:
                try:
                    self.inner.write(frame)
                except BaseException as exc:  # re-raised in the caller's thread
                    self._error = exc

    def write(self, frame: np.ndarray) -> None:
        if self._error is not None:
            raise self._error
        self._queue.put(frame)

    def close(self, should_stop: Callable[[], bool] | None = None) -> Path:
        self._queue.put(self._DONE)
        self._thread.join()
        if self._error is not None:
            self.inner.abort()
            raise self._error
        return self.inner.close(should_stop)

    def abort(self) -> None:
        self._stopping = True
        self._drain()
        self.inner.interrupt()
        self._queue.put(self._DONE)
        self._thread.join()
        self.inner.abort()

    def _drain(self) -> None:
        while True:
            try:
                self._queue.get_nowait()
            except queue.Empty:
                return


def _check_frame(frame: np.ndarray, size: Size) -> None:
    if frame.dtype != np.uint8 or frame.shape != (size[1], size[0], 3):
        raise ValueError(
            f"frame must be ({size[1]}, {size[0]}, 3) uint8, got {frame.shape} {frame.dtype}"
        )
