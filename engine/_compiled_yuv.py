"""Compiled RGB -> BT.709 limited-range yuv420p: what the mp4 and webm writers send ffmpeg.

The compiled fast path of :func:`engine.kernels.rgb_to_yuv420`, equal byte for byte to its
NumPy reference :func:`engine.yuv_reference.rgb_to_yuv420_reference`; the coefficients are
:mod:`engine.kernel_constants`' and the plane layout :mod:`engine.yuv`'s. Converting here
means ffmpeg does not convert each frame itself.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from engine.kernel_constants import CB_COEF, CR_COEF, SHIFT, Y_COEF
from engine.kernel_constants import JIT_OPTIONS as _JIT

U = np.uint64  # unsigned indices: a signed one costs a wraparound test per load


YUV_SIGNATURE = "void(u1[::1], i8, i8, u1[::1])"
_YR, _YG, _YB = Y_COEF
_BR, _BG, _BB = CB_COEF
_RR, _RG, _RB = CR_COEF
_HALF = 1 << (SHIFT - 1)


@nb.njit(inline="always", **_JIT)
def _luma(r, g, b):
    return np.uint8(16 + ((_YR * r + _YG * g + _YB * b + _HALF) >> SHIFT))


@nb.njit(inline="always", **_JIT)
def _chroma(r4, g4, b4, cr, cg, cb):
    return np.uint8(128 + ((cr * r4 + cg * g4 + cb * b4 + 4 * _HALF) >> (SHIFT + 2)))


@nb.njit(**_JIT)
def _luma_row(src, s0, out, o0, count):
    # a row's Y: three strided loads a pixel, which LLVM vectorises as an interleaved group
    for n in range(U(count)):
        s = U(s0) + U(3) * n
        r = np.int32(src[s])
        g = np.int32(src[s + U(1)])
        b = np.int32(src[s + U(2)])
        out[U(o0) + n] = _luma(r, g, b)


@nb.njit(**_JIT)
def _chroma_row(src, a, b, out, u, v, count):
    # Cb, Cr of the 2x2 blocks of rows a, b (byte offsets), ``count`` whole blocks
    for i in range(U(count)):
        s = U(a) + U(6) * i
        t = U(b) + U(6) * i
        r4 = np.int32(src[s]) + np.int32(src[s + U(3)]) + np.int32(src[t]) + np.int32(src[t + U(3)])
        g4 = (
            np.int32(src[s + U(1)])
            + np.int32(src[s + U(4)])
            + np.int32(src[t + U(1)])
            + np.int32(src[t + U(4)])
        )
        b4 = (
            np.int32(src[s + U(2)])
            + np.int32(src[s + U(5)])
            + np.int32(src[t + U(2)])
            + np.int32(src[t + U(5)])
        )
        out[U(u) + i] = _chroma(r4, g4, b4, _BR, _BG, _BB)
        out[U(v) + i] = _chroma(r4, g4, b4, _RR, _RG, _RB)


@nb.njit(**_JIT)
def _edge_block(src, rows, cols, out, q, i, w2, u0, v0):
    # a block with padding in it (an odd last row or column): black outside the frame
    r4 = 0
    g4 = 0
    b4 = 0
    for m in range(2 * q, 2 * q + 2):
        for n in range(2 * i, 2 * i + 2):
            r = g = b = 0
            if m < rows and n < cols:
                s = (m * cols + n) * 3
                r, g, b = np.int64(src[s]), np.int64(src[s + 1]), np.int64(src[s + 2])
            out[m * w2 + n] = _luma(r, g, b)
            r4 += r
            g4 += g
            b4 += b
    c = q * (w2 // 2) + i
    out[u0 + c] = _chroma(r4, g4, b4, _BR, _BG, _BB)
    out[v0 + c] = _chroma(r4, g4, b4, _RR, _RG, _RB)


@nb.njit(**_JIT)
def rgb_to_yuv420(src, rows, cols, out):
    """Flat ``(rows, cols, 3)`` RGB bytes -> flat yuv420p planes of the even size; padding
    pixels are black. Row pairs go a row of Y and a row of blocks at a time (1.4 ms a 1080p
    frame here, against 2.9 ms block by block); blocks with padding take the slow path."""
    w2 = cols + cols % 2
    h2 = rows + rows % 2
    u0 = w2 * h2
    v0 = u0 + (w2 // 2) * (h2 // 2)
    line = cols * 3
    for q in range(rows // 2):
        a = 2 * q * line
        _luma_row(src, a, out, 2 * q * w2, cols - cols % 2)
        _luma_row(src, a + line, out, (2 * q + 1) * w2, cols - cols % 2)
        _chroma_row(src, a, a + line, out, u0 + q * (w2 // 2), v0 + q * (w2 // 2), cols // 2)
        if cols % 2:
            _edge_block(src, rows, cols, out, q, cols // 2, w2, u0, v0)
    if rows % 2:
        for i in range(w2 // 2):
            _edge_block(src, rows, cols, out, rows // 2, i, w2, u0, v0)
