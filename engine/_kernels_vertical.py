"""Numba kernel of the vertical shift: every column moves by its own integer offset.

``out[p, n] = src[p - c[n], n]`` for ``start[p] <= n < end[p]`` and the background elsewhere
(a vertical nearest skew, and the interior of vertical bilinear's second pass). Arrays are flat
bytes; background row ``p`` starts at ``p * bg_stride`` (0 repeats one row).

Why it is fast. Neighbouring columns share an offset in runs (``1 / tan`` pixels long at
small angles), and the runs are the same for every row: so a table of the runs (the output
byte where each starts and the source byte it reads, relative to the row) is built once per
frame, and each row is one pass over its runs with one fixed-size unaligned move per run, the
smallest of 4, 8, 16 or 32 bytes that holds the frame's longest run (longer runs take a
``memcpy`` each). A move may spill past its run: the row's runs are written left to right, so
the spill lands on the next run, or on the background, which is written after them. Two rows
are interleaved when the offset changes by at most one per column (their sources are then
neighbouring rows of the same cache lines); the background is one ``memcpy`` each side.
"""

from __future__ import annotations

import numba as nb
import numpy as np
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

_JIT = {"cache": True, "nogil": True, "boundscheck": False}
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


@intrinsic
def _stream64(typingctx, dst, d0, src, s0):
    """Moves 64 bytes with a non-temporal store; ``dst[d0]`` must be 64-byte aligned."""

    def codegen(context, builder, signature, args):
        dp, sp = _byte_pointers(context, builder, signature, args)
        line = ir.VectorType(ir.IntType(8), 64)
        value = builder.load(builder.bitcast(sp, line.as_pointer()), align=1)
        store = builder.store(value, builder.bitcast(dp, line.as_pointer()), align=64)
        store.set_metadata("nontemporal", builder.module.add_metadata([ir.IntType(32)(1)]))
        return context.get_dummy_value()

    return types.void(dst, d0, src, s0), codegen


@intrinsic
def _sfence(typingctx):
    """Orders the non-temporal stores before any later store (the frame's hand-over)."""

    def codegen(context, builder, signature, args):
        fence = builder.module.declare_intrinsic(
            "llvm.x86.sse.sfence", fnty=ir.FunctionType(ir.VoidType(), [])
        )
        builder.call(fence, [])
        return context.get_dummy_value()

    return types.void(), codegen


@nb.njit(**_JIT)
def copy_bytes(dst, d0, src, s0, count):
    """``dst[d0:d0 + count] = src[s0:s0 + count]`` (nothing when ``count <= 0``)."""
    if count > 0:
        _memcpy(dst, d0, src, s0, count)


STREAM_MIN = 1024  # bytes from which a copy streams past the caches


@nb.njit(**_JIT)
def stream_bytes(dst, d0, src, s0, count):
    """:func:`copy_bytes` with non-temporal stores for long copies: a frame is written once
    and read by the encoder, and skipping the read-for-ownership of every destination line
    measured ~25% faster for a copy from an image (a copy of a colour row, from L1, gains
    nothing). Call :func:`_sfence` once the frame is done."""
    if count < STREAM_MIN:
        copy_bytes(dst, d0, src, s0, count)
        return
    head = (-(dst.ctypes.data + d0)) & 63
    copy_bytes(dst, d0, src, s0, head)
    k = head
    while k + 64 <= count:
        _stream64(dst, d0 + k, src, s0 + k)
        k += 64
    copy_bytes(dst, d0 + k, src, s0 + k, count - k)


@nb.njit(**_JIT)
def run_table(c, ch, width, rows):
    """Runs of equal ``c``: ``tab[2j]`` the first byte of run ``j`` in a row, ``tab[2j + 1]``
    the source byte it reads (relative to the output row), ``tab[2 * runs]`` the row's end;
    ``run_of[n]`` the run of column ``n``; ``longest`` the longest run (bytes) of the columns
    that some row can see (``|c| < rows``)."""
    cols = c.shape[0]
    tab = np.empty(2 * cols + 2, dtype=np.int64)
    run_of = np.empty(cols, dtype=np.int64)
    j = -1
    longest = 0
    for n in range(cols):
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
    return tab, run_of, longest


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


@nb.njit(**_JIT)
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


@nb.njit(**_JIT)
def _span2(out, src, o, oq, tab, j0, j1, size):
    # the same runs of two rows, interleaved
    if size == 4:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            _move4(out, o + tab[j], src, o + tab[j + U(1)])
            _move4(out, oq + tab[j], src, oq + tab[j + U(1)])
    elif size == 8:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            _move8(out, o + tab[j], src, o + tab[j + U(1)])
            _move8(out, oq + tab[j], src, oq + tab[j + U(1)])
    elif size == 16:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            _move16(out, o + tab[j], src, o + tab[j + U(1)])
            _move16(out, oq + tab[j], src, oq + tab[j + U(1)])
    else:
        for j in range(U(2 * j0), U(2 * j1), U(2)):
            _move32(out, o + tab[j], src, o + tab[j + U(1)])
            _move32(out, oq + tab[j], src, oq + tab[j + U(1)])


@nb.njit(**_JIT)
def _runs_by_copy(out, src, o, tab, run_of, a, b, ch):
    # long runs: one exact memcpy each, the first and last clipped to [a, b)
    if a < b:
        for j in range(run_of[a], run_of[b - 1] + 1):
            x = max(tab[2 * j], a * ch)
            y = min(tab[2 * j + 2], b * ch)
            stream_bytes(out, o + x, src, o + x + tab[2 * j + 1] - tab[2 * j], y - x)


@nb.njit(**_JIT)
def vertical_shift(src, bg, bg_stride, out, rows, ch, c, start, end):
    """``out[p, n] = src[p - c[n], n]`` for ``start[p] <= n < end[p]``, background elsewhere.

    ``src``, ``out``: flat (rows, cols, ch) bytes; ``bg`` row ``p`` at ``p * bg_stride``. Every
    ``c[n]`` that a row reads must keep ``p - c[n]`` inside ``src`` (as the callers' ranges do).
    """
    width = out.shape[0] // rows
    cols = width // ch
    tab, run_of, longest = run_table(c, ch, width, rows)
    size = 0  # runs too long for one move: memcpy each
    for m in MOVES:
        if size == 0 and longest <= m:
            size = m
    # columns from lim on are copied byte by byte: a move there could leave the row
    lim = cols if size == 0 else max((width - size) // ch + 1, 0)
    pair = abs(c[cols - 1] - c[0]) <= cols
    step = 2 if (pair and size != 0) else 1
    for p in range(0, rows, step):
        q = min(p + step - 1, rows - 1)
        o = p * width
        oq = q * width
        if size == 0:
            for r in range(p, q + 1):
                _runs_by_copy(out, src, r * width, tab, run_of, start[r], end[r], ch)
        else:
            ap = start[p]
            bp = min(end[p], lim)
            aq = start[q]
            bq = min(end[q], lim)
            j0p = j1p = j0q = j1q = 0
            # each row's first run starts at the row's start, maybe inside the run
            if ap < bp:
                j0p = run_of[ap]
                j1p = run_of[bp - 1] + 1
                d = ap * ch
                _move(out, o + d, src, o + d + tab[2 * j0p + 1] - tab[2 * j0p], size)
                j0p += 1
            if q != p:
                if aq < bq:
                    j0q = run_of[aq]
                    j1q = run_of[bq - 1] + 1
                    d = aq * ch
                    _move(out, oq + d, src, oq + d + tab[2 * j0q + 1] - tab[2 * j0q], size)
                    j0q += 1
                ja = max(j0p, j0q)
                jb = max(min(j1p, j1q), ja)
                _span(out, src, o, tab, j0p, min(ja, j1p), size)
                _span(out, src, oq, tab, j0q, min(ja, j1q), size)
                _span2(out, src, o, oq, tab, ja, jb, size)
                _span(out, src, o, tab, max(jb, j0p), j1p, size)
                _span(out, src, oq, tab, max(jb, j0q), j1q, size)
            else:
                _span(out, src, o, tab, j0p, j1p, size)
            for r in range(p, q + 1):
                orow = r * width
                for n in range(max(start[r], lim), end[r]):
                    j = run_of[n]
                    s = orow + n * ch + tab[2 * j + 1] - tab[2 * j]
                    for k in range(ch):
                        out[orow + n * ch + k] = src[s + k]
        # the background last: the moves spill a few bytes past the runs
        for r in range(p, q + 1):
            orow = r * width
            bo = r * bg_stride
            a = start[r]
            e = max(end[r], a)
            if bg_stride == 0:
                copy_bytes(out, orow, bg, bo, a * ch)
                copy_bytes(out, orow + e * ch, bg, bo + e * ch, width - e * ch)
            else:
                stream_bytes(out, orow, bg, bo, a * ch)
                stream_bytes(out, orow + e * ch, bg, bo + e * ch, width - e * ch)
    _sfence()
