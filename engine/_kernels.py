"""Numba kernels for the skew fast paths; :func:`engine.skew.skew_frame_reference` is the plain
NumPy reference they are tested against (exactly for nearest, within one level otherwise).

Entry point: :func:`engine.kernels.skew_into` (Python) -> :func:`render` (one numba call per
frame, which also builds the per-line tables of :mod:`engine.skew`). Every kernel writes a
finished frame: the skewed foreground composited over a background given as rows of bytes, row
``p`` at ``p * bg_stride`` (stride 0 repeats one row: a colour fill, or zeros for a bare skew).
Arrays are flat bytes. The same source is built twice (see :mod:`engine.kernels`): ahead of
time by :mod:`engine.build_kernels`, and by numba's JIT when that build is missing or stale.

Why it is fast. A shear moves each line (a column for vertical skew, a row for horizontal) by
one integer offset, and the valid positions of a line form one interval whose ends are
monotone across lines; so each output row is one covered interval between two background
fills. Horizontal: each row is one slide (a memcpy) of its source row. Vertical nearest:
:func:`engine._kernels_vertical.vertical_shift`, one fixed-size move per run of columns sharing
an offset. Vertical bilinear runs in two passes: every pair of source rows is blended with the
columns' weights (contiguous, 16 uint16 lanes a vector), then the blend is shifted like
nearest. Edge pixels (at most ``taps`` per line) take a per-pixel path with coverage and int
fixed-point weights (``ONE`` = 2**14); bicubic and RGBA use that per-pixel path throughout.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from engine._kernels_vertical import vertical_shift
from engine.skew import ONE, ONE_BITS
from engine.yuv import CB_COEF, CR_COEF, SHIFT, Y_COEF

HALF = ONE >> 1
_JIT = {"cache": True, "nogil": True, "boundscheck": False}


# ---------------------------------------------------------------------------------- nearest
# Arrays are flat; indices are cast to uint64 because numba's wraparound check on signed
# indices keeps LLVM from vectorising the copy loops (10x slower).

U = np.uint64


@nb.njit(**_JIT)
def _copy(dst, d0, src, s0, count):
    d0 = U(d0)
    s0 = U(s0)
    for k in range(U(count)):
        dst[d0 + k] = src[s0 + k]


@nb.njit(**_JIT)
def _horizontal_nearest(src, bg, bg_stride, out, rows, ch, c, lo, hi):
    width = out.shape[0] // rows
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        a = lo[p]
        b = hi[p]
        _copy(out, o, bg, bo, a * ch)
        _copy(out, o + a * ch, src, o + (a - c[p]) * ch, (b - a) * ch)
        _copy(out, o + b * ch, bg, bo + b * ch, width - b * ch)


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
def _vertical_nearest_alpha(src, bg, bg_stride, out, rows, c, start, end):
    width = out.shape[0] // rows
    swidth = src.shape[0] // rows
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        a = start[p]
        b = end[p]
        _copy(out, o, bg, bo, a * 3)
        for n in range(a, b):
            _blend(out, o + n * 3, src, (p - c[n]) * swidth + n * 4, bg, bo + n * 3, 1)
        _copy(out, o + b * 3, bg, bo + b * 3, width - b * 3)


@nb.njit(**_JIT)
def _horizontal_nearest_alpha(src, bg, bg_stride, out, rows, c, lo, hi):
    width = out.shape[0] // rows
    swidth = src.shape[0] // rows
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        a = lo[p]
        b = hi[p]
        _copy(out, o, bg, bo, a * 3)
        _blend(out, o + a * 3, src, p * swidth + (a - c[p]) * 4, bg, bo + a * 3, b - a)
        _copy(out, o + b * 3, bg, bo + b * 3, width - b * 3)


# ----------------------------------------------------------------------------- interpolated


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
def _vertical_resample(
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
        _copy(out, o, bg, bo, va * outc)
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
        _copy(out, o + vb * outc, bg, bo + vb * outc, width - vb * outc)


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
def _vertical_bilinear(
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
def _horizontal_resample(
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
        _copy(out, o, bg, bo, va * outc)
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
        _copy(out, o + vb * outc, bg, bo + vb * outc, width - vb * outc)


# ---------------------------------------------------------------------------------- tables
# The per-line tables of engine.skew (line_shifts, nearest_lines, tap_lines), rebuilt here so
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
    a = -0.5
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
                _vertical_nearest_alpha(src, bg, bg_stride, out, rows, c, start, end)
            else:
                vertical_shift(src, bg, bg_stride, out, rows, ch, c, start, end)
        elif alpha:
            _horizontal_nearest_alpha(src, bg, bg_stride, out, rows, c, lo, hi)
        else:
            _horizontal_nearest(src, bg, bg_stride, out, rows, ch, c, lo, hi)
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
            _vertical_bilinear(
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
        _vertical_resample(
            src, ch, alpha, bg, bg_stride, out, rows, base, w, first, vstart, vend, istart, iend
        )
    else:
        _horizontal_resample(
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


# ------------------------------------------------------------------------------ YUV 4:2:0
# engine.yuv's conversion (its NumPy reference is rgb_to_yuv420_reference): what the mp4 and
# webm writers send ffmpeg, so that it does not convert each frame itself.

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
