"""Decoding input images into arrays, and fitting them to the frame.

:func:`probe_image` and :func:`load_image` accept JPEG (MPO too), PNG, WebP, BMP, TIFF and
GIF (first frame). Every input becomes an ``(M, N, 3)`` uint8 array, or ``(M, N, 4)`` when it
carries transparency (RGBA, LA, palette or PNG colour-key transparency). Greyscale, 1-bit,
palette, CMYK and YCbCr are converted to RGB; 16-bit greyscale is scaled
(``round(v * 255 / 65535)``), not clipped. The EXIF orientation is applied.
"""

from __future__ import annotations

import io
import os
import re
from dataclasses import dataclass
from pathlib import Path
from typing import BinaryIO

import numpy as np
from PIL import ExifTags, Image, ImageOps

from engine.errors import ImageDecodeError, ImageError, ImageTooLargeError
from engine.fit import Size, placement
from engine.imagefiles import INPUT_FORMATS, PrefetchedImage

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


def probe_image(data: bytes | str | os.PathLike[str], max_pixels: int | None = None) -> ImageInfo:
    """Decode ``data`` completely and describe it.

    Parameters
    ----------
    data : bytes or path
        The file's bytes, or the file (read from disk as Pillow decodes it, so an upload
        being checked is never held in memory whole; only its pixels are).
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
    if isinstance(data, (bytes, bytearray, memoryview)):
        with _open(data, max_pixels) as im:
            return _info(im)
    try:
        handle = open(data, "rb")  # noqa: SIM115 - closed below, after Pillow is done
    except OSError as exc:
        raise ImageError(
            f"cannot read {os.fspath(data)!r}: {exc.strerror}", value=os.fspath(data)
        ) from None
    with handle, _open(handle, max_pixels) as im:
        return _info(im)


def load_image(source: str | os.PathLike[str] | bytes, max_pixels: int | None = None) -> np.ndarray:
    """Decode an image file (a path or its bytes) into an ``(M, N, 3|4)`` uint8 array.

    The EXIF orientation is applied; images with transparency keep it as a fourth channel.
    Raises like :func:`probe_image`, and :class:`ImageError` for a file that cannot be read.
    """
    return decode_image(read_source(source), max_pixels)[0]


def peek_image(data: bytes | BinaryIO, max_pixels: int | None = None) -> ImageInfo:
    """Identify ``data`` (its bytes, or an open file, of which only the header is read) and
    check its size from the header alone, decoding no pixel.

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
    data: bytes | BinaryIO,
    max_pixels: int | None,
    *,
    load: bool = True,
    decoded: Image.Image | None = None,
) -> Image.Image:
    """Open (and with ``load`` decode) the image in ``data``: its bytes, or an open file."""
    if _is_empty(data):
        raise ImageDecodeError("the image file is empty", value=0)
    if decoded is not None and decoded.format in INPUT_FORMATS and load:
        return _checked(decoded, data, max_pixels)
    try:
        source = io.BytesIO(data) if isinstance(data, (bytes, bytearray, memoryview)) else data
        im = Image.open(source, formats=list(INPUT_FORMATS))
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
        reason = re.sub(r"\s*<_io\.\w+ (object at 0x[0-9a-f]+|name=[^>]*)>", "", str(exc))
        reason = reason.strip()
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
    im: Image.Image, data: bytes | BinaryIO, max_pixels: int | None, *, loaded: bool = True
) -> Image.Image:
    """``im`` (opened from ``data``) within ``max_pixels`` and, once loaded, not truncated."""
    pixels = im.width * im.height
    if max_pixels is not None and pixels > max_pixels:
        im.close()
        raise _too_large(pixels, max_pixels, (im.width, im.height))
    if loaded and im.format == "PNG" and not _contains(data, _PNG_END):
        # Pillow accepts a PNG cut off after its last image data; the file is still truncated.
        im.close()
        raise ImageDecodeError("truncated PNG image: no IEND chunk", value=im.format)
    return im


def _too_large(pixels: int, limit: int, size: Size | None = None) -> ImageTooLargeError:
    what = f"{size[0]}x{size[1]} = {pixels}" if size else str(pixels)
    return ImageTooLargeError(
        f"image has {what} pixels, more than the limit of {limit}", pixels=pixels, limit=limit
    )


def _head(data: bytes | BinaryIO) -> str:
    if isinstance(data, (bytes, bytearray, memoryview)):
        return repr(bytes(data[:16]))
    data.seek(0)
    return repr(data.read(16))


def _is_empty(data: bytes | BinaryIO) -> bool:
    if isinstance(data, (bytes, bytearray, memoryview)):
        return not data
    return os.fstat(data.fileno()).st_size == 0


# How much of a file :func:`_contains` reads at a time.
_SCAN_BYTES = 1024 * 1024


def _contains(data: bytes | BinaryIO, needle: bytes) -> bool:
    """Whether ``needle`` occurs in ``data`` (bytes, or a file read in chunks that overlap by
    ``len(needle) - 1`` bytes, so a needle across two chunks is found)."""
    if isinstance(data, (bytes, bytearray, memoryview)):
        return needle in data
    data.seek(0)
    tail = b""
    while chunk := data.read(_SCAN_BYTES):
        if needle in tail + chunk:
            return True
        tail = chunk[-(len(needle) - 1) :]
    return False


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
