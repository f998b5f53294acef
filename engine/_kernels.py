"""Numba kernels for the skew fast paths; :func:`engine.skew.skew_frame_reference` is the plain
NumPy reference they are tested against.

Every kernel writes a finished frame: the skewed foreground composited over a background given
as rows of bytes, ``bg[p * bg_step]`` for output row ``p`` (``bg_step = 0`` repeats one row:
a colour fill, or zeros for a bare skew). Images are passed as 2-D byte views ``(M, N * C)``.

A shear moves each line (a column for vertical skew, a row for horizontal) by one integer offset
(see :mod:`engine.skew`), and the valid positions of a line form one interval whose ends are
monotone across lines. So for each output row the covered columns are one interval: outside it
the row is a copy of the background, inside it the vertical nearest kernel copies runs of
columns that share an offset (contiguous bytes of one source row) and the horizontal kernels
slide a whole row. Interpolated kernels blend with int32 fixed-point weights (``ONE`` = 2**14)
and take a per-pixel path with coverage only on the at most ``taps`` edge pixels per line.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from engine.skew import ONE, ONE_BITS

HALF = ONE >> 1
_JIT = {"cache": True, "nogil": True, "boundscheck": False}


def line_ranges(
    lo: np.ndarray, hi: np.ndarray, extent: int, increasing: bool
) -> tuple[np.ndarray, np.ndarray]:
    """For each position ``p < extent``, the lines ``[start, end)`` with ``lo <= p < hi``.

    ``lo`` and ``hi`` are monotone in the same direction (``increasing`` or not), so the lines
    valid at one position are one interval.
    """
    p = np.arange(extent, dtype=np.int64)
    count = lo.shape[0]
    if increasing:
        end = np.searchsorted(lo, p, side="right")
        start = np.searchsorted(hi, p, side="right")
    else:
        start = count - np.searchsorted(lo[::-1], p, side="right")
        end = count - np.searchsorted(hi[::-1], p, side="right")
    return start.astype(np.int64), np.maximum(end, start).astype(np.int64)


LONG_RUN = 16  # mean run length (pixels) from which whole-run copies beat pixel moves


def _runs(c: np.ndarray) -> tuple[np.ndarray, bool]:
    """``ends[k]``: the first line after ``k`` with another offset; and whether runs are long."""
    count = c.shape[0]
    bounds = np.append(np.flatnonzero(np.diff(c)) + 1, count)
    ends = bounds[np.searchsorted(bounds, np.arange(count), side="right")].astype(np.int64)
    return ends, bounds.shape[0] * LONG_RUN <= count


def _increasing(c: np.ndarray) -> bool:
    return bool(c[-1] >= c[0])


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


@nb.njit(inline="always", **_JIT)
def _load8(a, i):
    # LLVM merges these byte loads (and _store8's stores) into one 8-byte move; a plain
    # byte loop cannot be merged because source and destination might alias.
    return (
        U(a[i])
        | (U(a[i + U(1)]) << U(8))
        | (U(a[i + U(2)]) << U(16))
        | (U(a[i + U(3)]) << U(24))
        | (U(a[i + U(4)]) << U(32))
        | (U(a[i + U(5)]) << U(40))
        | (U(a[i + U(6)]) << U(48))
        | (U(a[i + U(7)]) << U(56))
    )


@nb.njit(inline="always", **_JIT)
def _store8(a, i, v):
    for k in range(8):
        a[i + U(k)] = np.uint8((v >> U(8 * k)) & U(255))


@nb.njit(**_JIT)
def _copy8(dst, d0, src, s0, count):
    # Copies count bytes rounded up to 8: the caller guarantees that the slack lies inside
    # both buffers and is overwritten later. Short runs (a few pixels) cost ~1 ns this way
    # against ~4 ns for a vectorised loop's set-up.
    d = U(d0)
    s = U(s0)
    e = d + U(count)
    while d < e:
        _store8(dst, d, _load8(src, s))
        d += U(8)
        s += U(8)


@nb.njit(**_JIT)
def _vertical_nearest(src, bg, bg_stride, out, rows, ch, delta, start, end, ends, long_runs):
    # Runs of columns sharing an offset are copied whole when they are long (small angles);
    # otherwise pixel by pixel with one 8-byte move each: at the angles that cost (runs of a
    # few pixels) a per-run loop measured slower than this.
    width = out.shape[0] // rows
    cols = width // ch
    lim = cols - (8 + ch - 1) // ch + 1  # pixels whose 8-byte move stays inside the row
    for p in range(rows):
        o = p * width
        bo = p * bg_stride
        a = start[p]
        b = end[p]
        if long_runs:
            n = a
            while n < b:
                e = min(ends[n], b)
                d = o + n * ch
                _copy(out, d, src, d + delta[n], (e - n) * ch)
                n = e
        else:
            m = max(min(b, lim), a)
            for n in range(a, m):
                d = o + n * ch
                _store8(out, U(d), _load8(src, U(d + delta[n])))
            for n in range(m, b):
                d = o + n * ch
                _copy(out, d, src, d + delta[n], ch)
        # the fills come last: the 8-byte moves spill a few bytes to the right
        _copy(out, o, bg, bo, a * ch)
        _copy(out, o + b * ch, bg, bo + b * ch, width - b * ch)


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


def nearest(
    src: np.ndarray,
    bg: np.ndarray,
    bg_step: int,
    out: np.ndarray,
    channels: int,
    vertical: bool,
    c: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    alpha: bool = False,
) -> None:
    """Nearest-neighbour skew of ``src`` over ``bg`` into ``out`` (2-D byte views).

    ``c, lo, hi`` is :class:`engine.skew.NearestLines`. With ``alpha`` the source is
    premultiplied RGBA (``channels`` = 4) and ``out`` / ``bg`` are RGB; otherwise ``out``
    and ``bg`` have the source's ``channels``.
    """
    rows = out.shape[0]
    flat_src, flat_bg, flat_out = src.reshape(-1), bg.reshape(-1), out.reshape(-1)
    stride = bg_step * bg.shape[1]
    if vertical:
        start, end = line_ranges(lo, hi, rows, _increasing(c))
        if alpha:
            _vertical_nearest_alpha(flat_src, flat_bg, stride, flat_out, rows, c, start, end)
        else:
            delta = -c * src.shape[1]
            ends, long_runs = _runs(c)
            _vertical_nearest(
                flat_src,
                flat_bg,
                stride,
                flat_out,
                rows,
                channels,
                delta,
                start,
                end,
                ends,
                long_runs,
            )
    elif alpha:
        _horizontal_nearest_alpha(flat_src, flat_bg, stride, flat_out, rows, c, lo, hi)
    else:
        _horizontal_nearest(flat_src, flat_bg, stride, flat_out, rows, channels, c, lo, hi)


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
    vstart,
    vend,
    istart,
    iend,
    ends,
    long_runs,
    w0b,
    w1b,
):
    outc = 3 if alpha else ch
    width = out.shape[0] // rows
    swidth = src.shape[0] // rows
    taps = w.shape[1]
    offs = np.zeros(4, dtype=np.int64)
    valid = np.ones(4, dtype=np.bool_)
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
        if taps == 2 and not alpha and long_runs:
            n = ia
            while n < ib:
                e = min(ends[n], ib)
                r = (p + base[n]) * swidth
                _bilinear_run(out, o, src, r, r + swidth, w0b, w1b, n * ch, e * ch)
                n = e
        elif taps == 2 and ch == 3 and not alpha:
            for n in range(ia, ib):
                s0 = U((p + base[n]) * swidth + n * 3)
                s1 = s0 + U(swidth)
                d = U(o + n * 3)
                w0 = np.int32(w[n, 0])
                w1 = np.int32(w[n, 1])
                out[d] = (w0 * np.int32(src[s0]) + w1 * np.int32(src[s1]) + HALF) >> ONE_BITS
                out[d + U(1)] = (
                    w0 * np.int32(src[s0 + U(1)]) + w1 * np.int32(src[s1 + U(1)]) + HALF
                ) >> ONE_BITS
                out[d + U(2)] = (
                    w0 * np.int32(src[s0 + U(2)]) + w1 * np.int32(src[s1 + U(2)]) + HALF
                ) >> ONE_BITS
        else:
            for j in range(taps):
                valid[j] = True
            for n in range(ia, ib):
                for j in range(taps):
                    offs[j] = (p + base[n] + j) * swidth + n * ch
                _pixel(src, ch, alpha, out, o + n * outc, bg, bo + n * outc, offs, w[n], valid)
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
def _bilinear_run(out, o, src, s0, s1, w0, w1, lo, hi):
    # Columns whose two taps come from the same pair of source rows: contiguous bytes.
    o = U(o)
    s0 = U(s0)
    s1 = U(s1)
    for k in range(U(lo), U(hi)):
        out[o + k] = (
            w0[k] * np.int32(src[s0 + k]) + w1[k] * np.int32(src[s1 + k]) + HALF
        ) >> ONE_BITS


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


def resample(
    src: np.ndarray,
    channels: int,
    alpha: bool,
    bg: np.ndarray,
    bg_step: int,
    out: np.ndarray,
    vertical: bool,
    base: np.ndarray,
    w: np.ndarray,
    first: np.ndarray,
) -> None:
    """Bilinear / bicubic skew of ``src`` over ``bg`` into ``out`` (2-D byte views).

    ``base`` and ``w`` (int32, units of ``ONE``) are :class:`engine.skew.TapLines`;
    ``first`` is each line's lowest valid source index (0). ``alpha`` as in :func:`nearest`.
    """
    rows = out.shape[0]
    taps = w.shape[1]
    extent = rows if vertical else out.shape[1] // (3 if alpha else channels)
    any_lo, any_hi = first - base - (taps - 1), extent - base
    all_lo, all_hi = first - base, extent - base - taps + 1
    flat_src, flat_bg, flat_out = src.reshape(-1), bg.reshape(-1), out.reshape(-1)
    stride = bg_step * bg.shape[1]
    if vertical:
        increasing = bool(base[-1] <= base[0])
        vstart, vend = line_ranges(any_lo, any_hi, extent, increasing)
        istart, iend = line_ranges(all_lo, all_hi, extent, increasing)
        ends, long_runs = _runs(base)
        w0b = np.repeat(w[:, 0], channels)
        w1b = np.repeat(w[:, 1], channels)
        _vertical_resample(
            flat_src,
            channels,
            alpha,
            flat_bg,
            stride,
            flat_out,
            rows,
            base,
            w,
            first,
            vstart,
            vend,
            istart,
            iend,
            ends,
            long_runs,
            w0b,
            w1b,
        )
    else:
        _horizontal_resample(
            flat_src,
            channels,
            alpha,
            flat_bg,
            stride,
            flat_out,
            rows,
            base,
            w,
            first,
            *(np.clip(x, 0, extent) for x in (any_lo, any_hi, all_lo, all_hi)),
        )
