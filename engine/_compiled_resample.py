"""Compiled bilinear and bicubic skew: per-pixel taps with coverage, and the fast interiors.

Part of the compiled fast path run by :func:`engine._compiled_skew.render` (the NumPy reference
is :func:`engine.skew_reference.skew_frame_reference`). Only the skew axis is resampled; taps
outside the image are transparent, so ``out = clip(P + bg * (1 - coverage))`` with ``P`` the
weighted sum of the in-range taps, weights in fixed point (``ONE`` = 2**14). Edge pixels (at
most ``taps`` per line) take the per-pixel path :func:`_pixel`; bicubic and RGBA use it
throughout. Vertical bilinear runs in two passes: every pair of source rows is blended with
the columns' weights (contiguous, 16 uint16 lanes a vector), then the blend is shifted like
nearest (:func:`engine._compiled_vertical.vertical_shift`).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from engine._compiled_nearest import U, copy_loop
from engine._compiled_vertical import vertical_shift
from engine.kernel_constants import JIT_OPTIONS as _JIT
from engine.kernel_constants import ONE, ONE_BITS

HALF = ONE >> 1


@nb.njit(**_JIT)
def _pixel(src, ch, alpha, out, o, bg, bo, offs, w, valid):
    """One output pixel from ``taps`` source pixels at byte offsets ``offs`` (invalid taps
    are transparent): ``out = clip(P + bg * (1 - coverage))`` in fixed point."""
    acc0 = 0
    acc1 = 0
    acc2 = 0
    acc3 = 0
    cov = 0
    for j in range(w.shape[0]):
        if valid[j]:
            wj = np.int64(w[j])
            s = U(offs[j])
            cov += wj
            acc0 += wj * src[s]
            acc1 += wj * src[s + U(1)]
            acc2 += wj * src[s + U(2)]
            if ch == 4:
                acc3 += wj * src[s + U(3)]
    o = U(o)
    bo = U(bo)
    if alpha:
        keep = 255 * ONE - min(max(acc3, 0), 255 * ONE)
        out[o] = min(max((acc0 + (np.int64(bg[bo]) * keep) // 255 + HALF) >> ONE_BITS, 0), 255)
        out[o + U(1)] = min(
            max((acc1 + (np.int64(bg[bo + U(1)]) * keep) // 255 + HALF) >> ONE_BITS, 0), 255
        )
        out[o + U(2)] = min(
            max((acc2 + (np.int64(bg[bo + U(2)]) * keep) // 255 + HALF) >> ONE_BITS, 0), 255
        )
    else:
        keep = ONE - min(max(cov, 0), ONE)
        out[o] = min(max((acc0 + np.int64(bg[bo]) * keep + HALF) >> ONE_BITS, 0), 255)
        out[o + U(1)] = min(max((acc1 + np.int64(bg[bo + U(1)]) * keep + HALF) >> ONE_BITS, 0), 255)
        out[o + U(2)] = min(max((acc2 + np.int64(bg[bo + U(2)]) * keep + HALF) >> ONE_BITS, 0), 255)
        if ch == 4:
            out[o + U(3)] = min(
                max((acc3 + np.int64(bg[bo + U(3)]) * keep + HALF) >> ONE_BITS, 0), 255
            )


@nb.njit(**_JIT)
def _vertical_edge(
    src, ch, alpha, out, o, bg, bo, p, rows, swidth, outc, base, w, first, n0, n1, offs, valid
):
    taps = w.shape[1]
    for n in range(n0, n1):
        for j in range(taps):
            r = p + base[n] + j
            valid[j] = r >= first[n] and r < rows
            offs[j] = r * swidth + n * ch
        _pixel(src, ch, alpha, out, o + n * outc, bg, bo + n * outc, offs, w[n], valid)


@nb.njit(**_JIT)
def vertical_resample(
    src, ch, alpha, bg, bg_stride, out, rows, base, w, first, vstart, vend, istart, iend
):
    # The general path (bicubic, RGBA): pixel by pixel.
    outc = 3 if alpha else ch
    width = out.shape[0] // rows
    swidth = src.shape[0] // rows
    taps = w.shape[1]
    offs = np.zeros(4, dtype=np.int64)
    valid = np.ones(4, dtype=np.bool_)
    inner = np.ones(4, dtype=np.bool_)
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        va = vstart[p]
        vb = vend[p]
        ia = min(max(istart[p], va), vb)
        ib = min(max(iend[p], ia), vb)
        copy_loop(out, o, bg, bo, va * outc)
        _vertical_edge(
            src,
            ch,
            alpha,
            out,
            o,
            bg,
            bo,
            p,
            rows,
            swidth,
            outc,
            base,
            w,
            first,
            va,
            ia,
            offs,
            valid,
        )
        for n in range(ia, ib):
            for j in range(taps):
                offs[j] = (p + base[n] + j) * swidth + n * ch
            _pixel(src, ch, alpha, out, o + n * outc, bg, bo + n * outc, offs, w[n], inner)
        _vertical_edge(
            src,
            ch,
            alpha,
            out,
            o,
            bg,
            bo,
            p,
            rows,
            swidth,
            outc,
            base,
            w,
            first,
            ib,
            vb,
            offs,
            valid,
        )
        copy_loop(out, o + vb * outc, bg, bo + vb * outc, width - vb * outc)


@nb.njit(**_JIT)
def _row_blend(g, src, swidth, rows, ch, w0b, w1b, cstart, cend):
    # g[m] = w0 * src[m] + w1 * src[m + 1] with per-column weights: contiguous and
    # vectorisable, unlike blending at the sheared positions. 8-bit weights (w0 + w1 = 256)
    # keep the sums in uint16, 16 lanes a vector: within half a level of the exact blend.
    # Only the columns [cstart, cend) that some output pixel takes from row m are blended.
    for m in range(rows - 1):
        a = U(m * swidth)
        b = a + U(swidth)
        for k in range(U(cstart[m] * ch), U(cend[m] * ch)):
            g[a + k] = np.uint8(
                (w0b[k] * np.uint16(src[a + k]) + w1b[k] * np.uint16(src[b + k]) + np.uint16(128))
                >> np.uint16(8)
            )


@nb.njit(**_JIT)
def vertical_bilinear(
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
    w0b,
    w1b,
    g,
):
    # Two passes: blend each pair of source rows with the columns' weights (g), then the
    # interior is an integer shift of g per column (the nearest kernel, which also lays the
    # background outside it); the edge pixels, with their coverage, are written last.
    width = out.shape[0] // rows
    _row_blend(g, src, width, rows, ch, w0b, w1b, cstart, cend)
    inner_start = np.empty(rows, dtype=np.int64)
    inner_end = np.empty(rows, dtype=np.int64)
    for p in range(rows):
        inner_start[p] = min(max(istart[p], vstart[p]), vend[p])
        inner_end[p] = min(max(iend[p], inner_start[p]), vend[p])
    vertical_shift(g, bg, bg_stride, out, rows, ch, -base, inner_start, inner_end)
    offs = np.zeros(4, dtype=np.int64)
    valid = np.ones(4, dtype=np.bool_)
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        _vertical_edge(
            src,
            ch,
            False,
            out,
            o,
            bg,
            bo,
            p,
            rows,
            width,
            ch,
            base,
            w,
            first,
            vstart[p],
            inner_start[p],
            offs,
            valid,
        )
        _vertical_edge(
            src,
            ch,
            False,
            out,
            o,
            bg,
            bo,
            p,
            rows,
            width,
            ch,
            base,
            w,
            first,
            inner_end[p],
            vend[p],
            offs,
            valid,
        )


@nb.njit(**_JIT)
def _horizontal_bilinear(out, o, src, s, ch, w0, w1, count):
    o = U(o)
    s = U(s)
    d = U(ch)
    for k in range(U(count)):
        out[o + k] = (w0 * np.int32(src[s + k]) + w1 * np.int32(src[s + d + k]) + HALF) >> ONE_BITS


@nb.njit(**_JIT)
def _horizontal_edge(
    src, ch, alpha, out, o, bg, bo, so, cols, outc, b, wp, first, n0, n1, offs, valid
):
    taps = wp.shape[0]
    for n in range(n0, n1):
        for j in range(taps):
            r = n + b + j
            valid[j] = r >= first and r < cols
            offs[j] = so + r * ch
        _pixel(src, ch, alpha, out, o + n * outc, bg, bo + n * outc, offs, wp, valid)


@nb.njit(**_JIT)
def horizontal_resample(
    src, ch, alpha, bg, bg_stride, out, rows, base, w, first, vstart, vend, istart, iend
):
    outc = 3 if alpha else ch
    width = out.shape[0] // rows
    swidth = src.shape[0] // rows
    cols = swidth // ch
    taps = w.shape[1]
    offs = np.zeros(4, dtype=np.int64)
    valid = np.ones(4, dtype=np.bool_)
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        so = p * swidth
        va = vstart[p]
        vb = vend[p]
        ia = min(max(istart[p], va), vb)
        ib = min(max(iend[p], ia), vb)
        b = base[p]
        wp = w[p]
        copy_loop(out, o, bg, bo, va * outc)
        _horizontal_edge(
            src, ch, alpha, out, o, bg, bo, so, cols, outc, b, wp, first[p], va, ia, offs, valid
        )
        if taps == 2 and not alpha:
            _horizontal_bilinear(
                out,
                o + ia * ch,
                src,
                so + (ia + b) * ch,
                ch,
                np.int32(wp[0]),
                np.int32(wp[1]),
                (ib - ia) * ch,
            )
        else:
            for j in range(taps):
                valid[j] = True
            for n in range(ia, ib):
                for j in range(taps):
                    offs[j] = so + (n + b + j) * ch
                _pixel(src, ch, alpha, out, o + n * outc, bg, bo + n * outc, offs, wp, valid)
        _horizontal_edge(
            src, ch, alpha, out, o, bg, bo, so, cols, outc, b, wp, first[p], ib, vb, offs, valid
        )
        copy_loop(out, o + vb * outc, bg, bo + vb * outc, width - vb * outc)
