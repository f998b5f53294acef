"""Which compiled skew kernel runs, and its Python entry :func:`skew_into`.

The kernel is :func:`engine._kernels.render` (numba; :func:`engine.skew.skew_frame_reference`
is the NumPy reference it is tested against). It runs in one of two builds of the same source:

- ``aot``: the module ``engine._kernels_aot``, compiled ahead of time by
  ``python -m engine.build_kernels`` (the set-up runs it). It needs neither numba nor LLVM at
  run time, so a process's first frame costs nothing extra: importing numba and loading its
  cached machine code took about 0.4 s of every command-line render.
- ``jit``: numba's just-in-time build, used when the ahead-of-time module is missing or was
  built from other kernel sources than the ones installed (its :func:`source_digest` differs).

The choice is made once, at the first frame, and :func:`kernel_build` tells which it was.
"""

from __future__ import annotations

import hashlib
import importlib
from collections.abc import Callable
from functools import cache
from pathlib import Path

import numpy as np

__all__ = ["KERNEL_SOURCES", "kernel_build", "skew_into", "source_digest"]

AOT_MODULE = "engine._kernels_aot"
KERNEL_SOURCES = ("_kernels.py", "_kernels_vertical.py")


def source_digest() -> int:
    """A signed 64-bit digest of the kernel sources: what an ahead-of-time build must match."""
    digest = hashlib.sha256()
    for name in KERNEL_SOURCES:
        digest.update((Path(__file__).parent / name).read_bytes())
    return int.from_bytes(digest.digest()[:8], "little", signed=True)


def load_aot() -> Callable[..., None] | None:
    """The ahead-of-time ``render`` if it is built and current, else None."""
    try:
        module = importlib.import_module(AOT_MODULE)
    except ImportError:
        return None
    return module.render if module.source_digest() == source_digest() else None


def load_jit() -> Callable[..., None]:
    """numba's just-in-time ``render`` (imports numba; compiles or loads its cache when called)."""
    from engine._kernels import render

    return render


@cache
def _render() -> tuple[Callable[..., None], str]:
    aot = load_aot()
    return (aot, "aot") if aot is not None else (load_jit(), "jit")


def kernel_build() -> str:
    """``'aot'`` or ``'jit'``: the build that renders frames in this process."""
    return _render()[1]


def skew_into(
    src: np.ndarray,
    bg: np.ndarray,
    bg_step: int,
    out: np.ndarray,
    *,
    alpha: bool,
    vertical: bool,
    phi: float,
    fixed: int,
    sign: int,
    taps: int,
    scratch: np.ndarray | None = None,
    render: Callable[..., None] | None = None,
) -> None:
    """Skew ``src`` over ``bg`` into ``out`` by ``phi`` degrees (the paper's T^-1 per line).

    ``src`` (M, N, C), ``bg`` rows (R, N * C_out), ``out`` (M, N, C_out), all C-contiguous
    uint8; ``bg_step`` 0 repeats ``bg``'s one row. ``scratch``: a uint8 buffer of ``src.size``
    bytes to reuse (else one is allocated when needed). ``render``: a kernel build to use
    instead of this process's (tests compare the two). See :func:`engine._kernels.render`.
    """
    tan = float(np.tan(np.deg2rad(np.float64(phi))))
    (render or _render()[0])(
        src.reshape(-1),
        src.shape[2],
        alpha,
        bg.reshape(-1),
        bg_step * bg.shape[1],
        out.reshape(-1),
        out.shape[0],
        vertical,
        tan,
        fixed,
        sign,
        taps,
        np.empty(0, dtype=np.uint8) if scratch is None else scratch,
    )
