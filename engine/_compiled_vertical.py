"""Compiled vertical shift: every column moves by its own integer offset.

``out[p, n] = src[p - c[n], n]`` for ``start[p] <= n < end[p]`` and the background elsewhere
(a vertical nearest skew, and the interior of vertical bilinear's second pass). Arrays are flat
bytes; background row ``p`` starts at ``p * bg_stride`` (0 repeats one row).

Why it is fast. Neighbouring columns share an offset in runs (``1 / tan`` pixels long at
small angles), and the runs are the same for every row: so a table of the runs (the output
byte where each starts and the source byte it reads, relative to the row) is built once per
frame, and each row is one pass over its runs with one fixed-size unaligned move per run, the
smallest of 4, 8, 16 or 32 bytes that holds the frame's longest run (longer runs take a
``memcpy`` each). A move may spill past its run: the row's runs are written left to right, so
the spill lands on the next run, or on the background, which is written after them. Four rows
are interleaved when the offset changes by at most one per column (their sources are then
neighbouring rows of the same cache lines); steeper shears (every column its own run, of
3 bytes) go in bands of rows and blocks of columns, so that a block's source lines stay in
L1 through the band. The background is one ``memcpy`` each side.

Caching. :func:`engine._compiled_skew.render` calls :func:`vertical_shift`, and numba's
on-disk cache of ``render`` checks only ``_compiled_skew.py``'s date; the cache folder is
therefore keyed by :func:`engine.kernels.source_digest`, which covers this file too.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from numba.core import cgutils, types
from numba.extending import intrinsic

from engine.kernel_constants import JIT_OPTIONS as _JIT

U = np.uint64  # unsigned table indices: a signed index costs a wraparound test per load


def _byte_pointers(context, builder, signature, args):
    dst = context.make_array(signature.args[0])(context, builder, args[0])
    src = context.make_array(signature.args[2])(context, builder, args[2])
    d0 = context.cast(builder, args[1], signature.args[1], types.intp)
    s0 = context.cast(builder, args[3], signature.args[3], types.intp)
    return builder.gep(dst.data, [d0]), builder.gep(src.data, [s0])


@intrinsic
def _memcpy(typingctx, dst, d0, src, s0, count):
    """``dst[d0:d0 + count] = src[s0:s0 + count]`` by the C library's ``memcpy``."""

    def codegen(context, builder, signature, args):
        dp, sp = _byte_pointers(context, builder, signature, args)
        n = context.cast(builder, args[4], signature.args[4], types.intp)
        cgutils.raw_memcpy(builder, dp, sp, n, 1)
        return context.get_dummy_value()

    return types.void(dst, d0, src, s0, count), codegen


def _mover(size: int):
    """An intrinsic moving ``size`` bytes ``src[s0:] -> dst[d0:]``: one unaligned load and
    store (a constant-size ``memcpy``, which LLVM emits inline)."""

    @intrinsic
    def move(typingctx, dst, d0, src, s0):
        def codegen(context, builder, signature, args):
            dp, sp = _byte_pointers(context, builder, signature, args)
            cgutils.raw_memcpy(builder, dp, sp, context.get_constant(types.intp, size), 1)
            return context.get_dummy_value()

        return types.void(dst, d0, src, s0), codegen

    return move


_move4 = _mover(4)
_move8 = _mover(8)
_move16 = _mover(16)
_move32 = _mover(32)
MOVES = (4, 8, 16, 32)
# Steep shears go in bands of 16 rows and blocks of 32 columns: measured at 1080p, the moves
# at 60 degrees took 230 us a frame against 340 us row by row (75 degrees: 95 against 170);
# bands of 8 or 64 rows, or blocks of 64, were slower.
BAND, BLOCK = 16, 32


@nb.njit(inline="always", **_JIT)
def copy_bytes(dst, d0, src, s0, count):
    """``dst[d0:d0 + count] = src[s0:s0 + count]`` (nothing when ``count <= 0``)."""
    if count > 0:
        _memcpy(dst, d0, src, s0, count)


@nb.njit(**_JIT)
def run_table(c, ch, width, rows):
    """Runs of equal ``c``: ``tab[2j]`` the first byte of run ``j`` in a row, ``tab[2j + 1]``
    the source byte it reads (relative to the output row), ``tab[2 * runs]`` the row's end;
    ``run_of[n]`` the run of column ``n``; ``longest`` the longest run (bytes) and ``step`` the
    largest change of ``c`` between neighbours, both over the columns that some row can see
    (``|c| < rows``)."""
    cols = c.shape[0]
    tab = np.empty(2 * cols + 2, dtype=np.int64)
    run_of = np.empty(cols, dtype=np.int64)
    j = -1
    longest = 0
    step = 0
    for n in range(cols):
        if n > 0 and -rows < c[n] < rows and -rows < c[n - 1] < rows:
            step = max(step, abs(c[n] - c[n - 1]))
        if n == 0 or c[n] != c[n - 1]:
            j += 1
            tab[2 * j] = n * ch
            tab[2 * j + 1] = n * ch - c[n] * width
            if j > 0 and -rows < c[n - 1] < rows:
                longest = max(longest, tab[2 * j] - tab[2 * j - 2])
        run_of[n] = j
    tab[2 * j + 2] = cols * ch
    tab[2 * j + 3] = 0
    if -rows < c[cols - 1] < rows:
        longest = max(longest, tab[2 * j + 2] - tab[2 * j])
    return tab, run_of, longest, step


@nb.njit(inline="always", **_JIT)
def _move(out, d, src, s, size):
    if size == 4:
        _move4(out, d, src, s)
    elif size == 8:
        _move8(out, d, src, s)
    elif size == 16:
        _move16(out, d, src, s)
    else:
        _move32(out, d, src, s)


@nb.njit(inline="always", **_JIT)
def _span(out, src, o, tab, j0, j1, size):
    # runs j0 <= j < j1 of the row at byte o, left to right; the size test is hoisted so
    # that each loop is four instructions a run
    if size == 4:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            _move4(out, o + tab[j], src, o + tab[j + U(1)])
    elif size == 8:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            _move8(out, o + tab[j], src, o + tab[j + U(1)])
    elif size == 16:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            _move16(out, o + tab[j], src, o + tab[j + U(1)])
    else:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            _move32(out, o + tab[j], src, o + tab[j + U(1)])


@nb.njit(inline="always", **_JIT)
def _span4(out, src, o0, o1, o2, o3, tab, j0, j1, size):
    # the same runs of four rows, interleaved
    if size == 4:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            t0 = tab[j]
            t1 = tab[j + U(1)]
            _move4(out, o0 + t0, src, o0 + t1)
            _move4(out, o1 + t0, src, o1 + t1)
            _move4(out, o2 + t0, src, o2 + t1)
            _move4(out, o3 + t0, src, o3 + t1)
    elif size == 8:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            t0 = tab[j]
            t1 = tab[j + U(1)]
            _move8(out, o0 + t0, src, o0 + t1)
            _move8(out, o1 + t0, src, o1 + t1)
            _move8(out, o2 + t0, src, o2 + t1)
            _move8(out, o3 + t0, src, o3 + t1)
    elif size == 16:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            t0 = tab[j]
            t1 = tab[j + U(1)]
            _move16(out, o0 + t0, src, o0 + t1)
            _move16(out, o1 + t0, src, o1 + t1)
            _move16(out, o2 + t0, src, o2 + t1)
            _move16(out, o3 + t0, src, o3 + t1)
    else:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            t0 = tab[j]
            t1 = tab[j + U(1)]
            _move32(out, o0 + t0, src, o0 + t1)
            _move32(out, o1 + t0, src, o1 + t1)
            _move32(out, o2 + t0, src, o2 + t1)
            _move32(out, o3 + t0, src, o3 + t1)


@nb.njit(inline="always", **_JIT)
def _runs_by_copy(out, src, o, tab, run_of, a, b, ch):
    # long runs: one exact memcpy each, the first and last clipped to [a, b)
    if a < b:
        for j in range(run_of[a], run_of[b - 1] + 1):
            x = max(tab[2 * j], a * ch)
            y = min(tab[2 * j + 2], b * ch)
            _memcpy(out, o + x, src, o + x + tab[2 * j + 1] - tab[2 * j], y - x)


@nb.njit(inline="always", **_JIT)
def _quad(src, bg, bg_stride, out, ch, width, tab, run_of, start, end, size, lim, p, j0, j1):
    # rows p .. p + 3: the runs all four have interleaved, each row's others before and after
    for i in range(4):
        r = p + i
        a = start[r]
        b = min(end[r], lim)
        j0[i] = j1[i] = 0
        # the row's first run starts at the row's start, maybe inside the run
        if a < b:
            j0[i] = run_of[a]
            j1[i] = run_of[b - 1] + 1
            d = r * width + a * ch
            _move(out, d, src, d + tab[2 * j0[i] + 1] - tab[2 * j0[i]], size)
            j0[i] += 1
    ja = max(max(j0[0], j0[1]), max(j0[2], j0[3]))
    jb = max(min(min(j1[0], j1[1]), min(j1[2], j1[3])), ja)
    for i in range(4):
        _span(out, src, (p + i) * width, tab, j0[i], min(ja, j1[i]), size)
    o = p * width
    _span4(out, src, o, o + width, o + 2 * width, o + 3 * width, tab, ja, jb, size)
    for i in range(4):
        _span(out, src, (p + i) * width, tab, max(jb, j0[i]), j1[i], size)
    for r in range(p, p + 4):
        _tail_and_background(src, bg, bg_stride, out, ch, width, tab, run_of, start, end, lim, r)


@nb.njit(inline="always", **_JIT)
def _tail_and_background(src, bg, bg_stride, out, ch, width, tab, run_of, start, end, lim, r):
    o = r * width
    for n in range(max(start[r], lim), end[r]):
        j = run_of[n]
        s = o + n * ch + tab[2 * j + 1] - tab[2 * j]
        for k in range(ch):
            out[o + n * ch + k] = src[s + k]
    # the background last: the moves spill a few bytes past the runs
    bo = r * bg_stride
    a = start[r]
    e = max(end[r], a)
    copy_bytes(out, o, bg, bo, a * ch)
    copy_bytes(out, o + e * ch, bg, bo + e * ch, width - e * ch)


@nb.njit(inline="always", **_JIT)
def _steep_band(src, out, width, soff, start, end, lim, p0, p1, block):
    # Rows p0 .. p1 - 1 of a steep shear (the offset changes by more than one a column, so
    # each column is a run and a row's neighbouring pixels come from rows far apart): the
    # columns go in blocks of ``block``, each block through all the band's rows, so that the
    # source lines a block reads (a few dozen rows of a few cache lines) stay in L1 across the
    # band instead of one line a pixel coming from L2.
    lo = start[p0]
    hi = min(end[p0], lim)
    for p in range(p0 + 1, p1):
        lo = min(lo, start[p])
        hi = max(hi, min(end[p], lim))
    for n0 in range(lo, hi, block):
        n1 = min(n0 + block, hi)
        for p in range(p0, p1):
            o = U(p * width)
            for n in range(U(max(start[p], n0)), U(min(min(end[p], lim), n1))):
                _move4(out, o + U(3) * n, src, o + U(soff[n]))


@nb.njit(**_JIT)
def vertical_shift(src, bg, bg_stride, out, rows, ch, c, start, end):
    """``out[p, n] = src[p - c[n], n]`` for ``start[p] <= n < end[p]``, background elsewhere.

    ``src``, ``out``: flat (rows, cols, ch) bytes; ``bg`` row ``p`` at ``p * bg_stride``. Every
    ``c[n]`` that a row reads must keep ``p - c[n]`` inside ``src`` (as the callers' ranges do).
    """
    width = out.shape[0] // rows
    cols = width // ch
    tab, run_of, longest, step = run_table(c, ch, width, rows)
    size = 0  # runs too long for one move: memcpy each
    for m in MOVES:
        if size == 0 and longest <= m:
            size = m
    # columns from lim on are copied byte by byte: a move there could leave the row
    lim = cols if size == 0 else max((width - size) // ch + 1, 0)
    # Four rows at a time when the offset changes by at most one a column: their sources are
    # then neighbouring rows of the same cache lines (measured 10-20% faster at 15-45 degrees
    # than two rows, and two than one); at steeper angles one row at a time was faster.
    first = 0
    if size == 4 and step > 1 and ch == 3:
        soff = np.empty(cols, dtype=np.int64)  # column n reads byte o + soff[n] of row o
        for n in range(cols):
            soff[n] = n * ch - c[n] * width
        while first + BAND <= rows:
            _steep_band(src, out, width, soff, start, end, lim, first, first + BAND, BLOCK)
            for p in range(first, first + BAND):
                _tail_and_background(
                    src, bg, bg_stride, out, ch, width, tab, run_of, start, end, lim, p
                )
            first += BAND
    elif size != 0 and step <= 1:
        j0 = np.zeros(4, dtype=np.int64)
        j1 = np.zeros(4, dtype=np.int64)
        while first + 4 <= rows:
            _quad(
                src,
                bg,
                bg_stride,
                out,
                ch,
                width,
                tab,
                run_of,
                start,
                end,
                size,
                lim,
                first,
                j0,
                j1,
            )
            first += 4
    # the rest one row at a time, but two rows' runs before their backgrounds (measured ~8%
    # faster at 90 degrees, where a row is one pixel and two background copies)
    for p0 in range(first, rows, 2):
        p1 = min(p0 + 2, rows)
        for p in range(p0, p1):
            o = p * width
            a = start[p]
            b = min(end[p], lim)
            if size == 0:
                _runs_by_copy(out, src, o, tab, run_of, a, end[p], ch)
            elif a < b:
                j0p = run_of[a]
                d = o + a * ch
                _move(out, d, src, d + tab[2 * j0p + 1] - tab[2 * j0p], size)
                _span(out, src, o, tab, j0p + 1, run_of[b - 1] + 1, size)
        for p in range(p0, p1):
            _tail_and_background(
                src, bg, bg_stride, out, ch, width, tab, run_of, start, end, lim, p
            )
