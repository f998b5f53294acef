"""The compiled skew: one numba call per frame, the paper's ``T^-1`` for every output pixel.

The compiled fast path of :func:`engine.kernels.skew_into`; the plain NumPy reference it is
tested against is :func:`engine.skew_reference.skew_frame_reference` (exactly for nearest,
within one level otherwise). :func:`render` builds the per-line tables of the reference
(:func:`engine.skew_reference.line_shifts`, ``nearest_lines``, ``tap_lines``) and runs the
row kernels of :mod:`engine._compiled_nearest`, :mod:`engine._compiled_resample` and
:mod:`engine._compiled_vertical`. Every kernel writes a finished frame: the skewed foreground
composited over a background given as rows of bytes, row ``p`` at ``p * bg_stride`` (stride 0
repeats one row: a colour fill, or zeros for a bare skew). Arrays are flat bytes. The same
source is built twice (see :mod:`engine.kernels`): ahead of time by :mod:`engine.build_kernels`,
and by numba's JIT when that build is missing or stale. These modules import only numba, NumPy
and :mod:`engine.kernel_constants`, the sources the build's digest covers.

Why it is fast. A shear moves each line (a column for vertical skew, a row for horizontal) by
one integer offset, and the valid positions of a line form one interval whose ends are
monotone across lines; so each output row is one covered interval between two background
fills. Horizontal: each row is one slide (a memcpy) of its source row. Vertical nearest:
:func:`engine._compiled_vertical.vertical_shift`, one fixed-size move per run of columns
sharing an offset. Interpolated: fixed-point weights (``ONE`` = 2**14), see
:mod:`engine._compiled_resample`.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from engine._compiled_nearest import (
    horizontal_nearest,
    horizontal_nearest_alpha,
    vertical_nearest_alpha,
)
from engine._compiled_resample import horizontal_resample, vertical_bilinear, vertical_resample
from engine._compiled_vertical import vertical_shift
from engine.kernel_constants import JIT_OPTIONS as _JIT
from engine.kernel_constants import KEYS_A, ONE

# ---------------------------------------------------------------------------------- tables
# The per-line tables of engine.skew_reference (line_shifts, nearest_lines, tap_lines), here so
# that a frame costs one call: in NumPy they took a few hundred microseconds per frame.


@nb.njit(**_JIT)
def _shifts(count, extent, tan, fixed, sign):
    k = np.empty(count, dtype=np.int64)
    f = np.empty(count, dtype=np.float64)
    limit = float(extent + 8)
    for i in range(count):
        d = float(sign * (i - fixed)) * tan
        d = min(max(d, -limit), limit)
        fl = np.floor(d)
        k[i] = np.int64(fl)
        f[i] = d - fl
    return k, f


@nb.njit(**_JIT)
def _ranges(lo, hi, extent, increasing):
    # positions p: lines valid where lo <= p < hi; lo, hi monotone alike -> one interval
    count = lo.shape[0]
    n_lo = np.zeros(extent + 1, dtype=np.int64)
    n_hi = np.zeros(extent + 1, dtype=np.int64)
    for i in range(count):
        n_lo[min(max(lo[i], 0), extent)] += 1
        n_hi[min(max(hi[i], 0), extent)] += 1
    start = np.empty(extent, dtype=np.int64)
    end = np.empty(extent, dtype=np.int64)
    below_lo = 0
    below_hi = 0
    for p in range(extent):
        below_lo += n_lo[p]  # lines with lo <= p
        below_hi += n_hi[p]  # lines with hi <= p
        if increasing:
            a, b = below_hi, below_lo
        else:
            a, b = count - below_lo, count - below_hi
        start[p] = a
        end[p] = max(a, b)
    return start, end


@nb.njit(**_JIT)
def _keys(x):
    """Keys' cubic convolution kernel, ``a = KEYS_A`` (MATLAB's bicubic)."""
    a = KEYS_A
    x = abs(x)
    if x <= 1.0:
        return (a + 2) * x * x * x - (a + 3) * x * x + 1
    if x < 2.0:
        return a * x * x * x - 5 * a * x * x + 8 * a * x - 4 * a
    return 0.0


# render's one signature, for the ahead-of-time build (engine.build_kernels)
RENDER_SIGNATURE = "void(u1[::1], i8, b1, u1[::1], i8, u1[::1], i8, b1, f8, i8, i8, i8, u1[::1])"


@nb.njit(**_JIT)
def render(src, ch, alpha, bg, bg_stride, out, rows, vertical, tan, fixed, sign, taps, scratch):
    """Skew ``src`` over ``bg`` into ``out`` (flat byte arrays), building the tables.

    ``taps``: 1 nearest, 2 bilinear, 4 bicubic. ``alpha``: ``src`` is premultiplied RGBA
    and ``out`` / ``bg`` are RGB; otherwise all have ``ch`` channels. ``bg`` row ``p`` starts
    at ``p * bg_stride`` (0 repeats one row). ``tan`` is ``np.tan(np.deg2rad(phi))``.
    ``scratch``: a byte buffer the size of ``src`` reused between frames (vertical bilinear's
    first pass), or a smaller one to have it allocated.
    """
    outc = 3 if alpha else ch
    cols = out.shape[0] // rows // outc
    count, extent = (cols, rows) if vertical else (rows, cols)
    k, f = _shifts(count, extent, tan, fixed, sign)
    integral = True
    for i in range(count):
        if f[i] != 0.0:
            integral = False
    increasing = sign > 0  # D = s (k - k0) tan grows with k iff s > 0
    if taps == 1 or integral:
        # integral shifts put all weight on one tap: every interpolation is this exact copy
        c = np.empty(count, dtype=np.int64)
        lo = np.empty(count, dtype=np.int64)
        hi = np.empty(count, dtype=np.int64)
        for i in range(count):
            c[i] = k[i] + (1 if f[i] > 0.5 else 0)
            first = 1 if f[i] == 0.5 else 0  # x = -0.5 rounds away from zero, to -1
            lo[i] = min(max(c[i] + first, 0), extent)
            hi[i] = max(min(max(c[i] + extent, 0), extent), lo[i])
        if vertical:
            start, end = _ranges(lo, hi, extent, increasing)
            if alpha:
                vertical_nearest_alpha(src, bg, bg_stride, out, rows, c, start, end)
            else:
                vertical_shift(src, bg, bg_stride, out, rows, ch, c, start, end)
        elif alpha:
            horizontal_nearest_alpha(src, bg, bg_stride, out, rows, c, lo, hi)
        else:
            horizontal_nearest(src, bg, bg_stride, out, rows, ch, c, lo, hi)
        return
    base = np.empty(count, dtype=np.int64)
    w = np.empty((count, taps), dtype=np.int32)
    wf = np.empty(taps, dtype=np.float64)
    for i in range(count):
        if taps == 2:
            base[i] = -k[i] - 1
            wf[0] = f[i]
            wf[1] = 1.0 - f[i]
        else:
            u = 1.0 - f[i]
            base[i] = -k[i] - 2
            wf[0] = _keys(1.0 + u)
            wf[1] = _keys(u)
            wf[2] = _keys(1.0 - u)
            wf[3] = _keys(2.0 - u)
        total = 0
        heavy = 0
        for j in range(taps):
            w[i, j] = np.int32(np.rint(wf[j] * ONE))
            total += w[i, j]
            if w[i, j] > w[i, heavy]:
                heavy = j
        w[i, heavy] += ONE - total  # a full pixel stays exactly 1
    first = np.zeros(count, dtype=np.int64)
    any_lo = first - base - (taps - 1)
    any_hi = extent - base
    all_lo = first - base
    all_hi = extent - base - taps + 1
    if vertical:
        vstart, vend = _ranges(any_lo, any_hi, extent, increasing)
        istart, iend = _ranges(all_lo, all_hi, extent, increasing)
        w0b = np.empty(count * ch, dtype=np.int32)
        w1b = np.empty(count * ch, dtype=np.int32)
        for i in range(count):
            for q in range(ch):
                w0b[i * ch + q] = w[i, 0]
                w1b[i * ch + q] = w[i, 1]
        if taps == 2 and not alpha:
            if scratch.shape[0] < src.shape[0]:
                scratch = np.empty(src.shape[0], dtype=np.uint8)
            w0b8 = np.empty(count * ch, dtype=np.uint16)
            w1b8 = np.empty(count * ch, dtype=np.uint16)
            for i in range(count * ch):
                w0b8[i] = np.uint16((w0b[i] + 32) >> 6)
                w1b8[i] = np.uint16(256) - w0b8[i]
            # source rows whose blend some interior pixel reads: r = p + base in [0, rows - 1)
            used_lo = np.maximum(base, 0)
            used_hi = np.maximum(np.minimum(base + rows, rows - 1), used_lo)
            cstart, cend = _ranges(used_lo, used_hi, rows, not increasing)
            vertical_bilinear(
                cstart,
                cend,
                src,
                ch,
                bg,
                bg_stride,
                out,
                rows,
                base,
                w,
                first,
                vstart,
                vend,
                istart,
                iend,
                w0b8,
                w1b8,
                scratch,
            )
            return
        vertical_resample(
            src, ch, alpha, bg, bg_stride, out, rows, base, w, first, vstart, vend, istart, iend
        )
    else:
        horizontal_resample(
            src,
            ch,
            alpha,
            bg,
            bg_stride,
            out,
            rows,
            base,
            w,
            first,
            np.clip(any_lo, 0, extent),
            np.clip(any_hi, 0, extent),
            np.clip(all_lo, 0, extent),
            np.clip(all_hi, 0, extent),
        )
