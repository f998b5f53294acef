"""Compiled nearest-neighbour rows of the skew: a slide of each line, RGB or premultiplied RGBA.

Part of the compiled fast path run by :func:`engine._compiled_skew.render` (the NumPy reference
is :func:`engine.skew_reference.skew_frame_reference`). A horizontal shear moves each row by
one integer offset (the paper's ``n = n' - s (m - m0) tan(phi)`` rounded half away from zero),
so a row is one copy of its source row between two background fills. A premultiplied RGBA
foreground is blended over the background, ``out = pa + bg (255 - alpha) / 255``, as it goes.
Arrays are flat bytes.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from engine.kernel_constants import JIT_OPTIONS as _JIT

# Arrays are flat; indices are cast to uint64 because numba's wraparound check on signed
# indices keeps LLVM from vectorising the copy loops (10x slower).

U = np.uint64


@nb.njit(**_JIT)
def copy_loop(dst, d0, src, s0, count):
    d0 = U(d0)
    s0 = U(s0)
    for k in range(U(count)):
        dst[d0 + k] = src[s0 + k]


@nb.njit(**_JIT)
def horizontal_nearest(src, bg, bg_stride, out, rows, ch, c, lo, hi):
    width = out.shape[0] // rows
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        a = lo[p]
        b = hi[p]
        copy_loop(out, o, bg, bo, a * ch)
        copy_loop(out, o + a * ch, src, o + (a - c[p]) * ch, (b - a) * ch)
        copy_loop(out, o + b * ch, bg, bo + b * ch, width - b * ch)


@nb.njit(**_JIT)
def _blend(out, o, src, s, bg, bo, count):
    # premultiplied RGBA over RGB: out = pa + bg * (255 - alpha) / 255, rounded
    o = U(o)
    s = U(s)
    bo = U(bo)
    for _ in range(U(count)):
        inv = 255 - np.int32(src[s + 3])
        for k in range(3):
            v = np.int32(bg[bo + k]) * inv + 128
            out[o + k] = np.int32(src[s + k]) + ((v + (v >> 8)) >> 8)
        o += U(3)
        bo += U(3)
        s += U(4)


@nb.njit(**_JIT)
def vertical_nearest_alpha(src, bg, bg_stride, out, rows, c, start, end):
    width = out.shape[0] // rows
    swidth = src.shape[0] // rows
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        a = start[p]
        b = end[p]
        copy_loop(out, o, bg, bo, a * 3)
        for n in range(a, b):
            _blend(out, o + n * 3, src, (p - c[n]) * swidth + n * 4, bg, bo + n * 3, 1)
        copy_loop(out, o + b * 3, bg, bo + b * 3, width - b * 3)


@nb.njit(**_JIT)
def horizontal_nearest_alpha(src, bg, bg_stride, out, rows, c, lo, hi):
    width = out.shape[0] // rows
    swidth = src.shape[0] // rows
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        a = lo[p]
        b = hi[p]
        copy_loop(out, o, bg, bo, a * 3)
        _blend(out, o + a * 3, src, p * swidth + (a - c[p]) * 4, bg, bo + a * 3, b - a)
        copy_loop(out, o + b * 3, bg, bo + b * 3, width - b * 3)
