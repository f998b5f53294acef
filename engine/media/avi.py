"""The uncompressed AVI muxer (OpenDML for files over 1 GiB), written without ffmpeg."""

from __future__ import annotations

import os
import struct
from collections.abc import Callable
from fractions import Fraction
from pathlib import Path

import numpy as np

from engine.media.base import FrameWriter, check_frame, partial_path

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
        self._partial = partial_path(path)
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
        check_frame(frame, self._size)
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
        while parts:  # os.writev may write less than asked (a signal, a full disk)
            written = os.writev(self._fd, parts)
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
