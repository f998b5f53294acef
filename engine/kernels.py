"""Which build of the compiled kernels runs, and their Python entries.

:func:`skew_into` runs :func:`engine._compiled_skew.render` (numba; the NumPy reference it is
tested against is :func:`engine.skew_reference.skew_frame_reference`) and :func:`rgb_to_yuv420`
runs :func:`engine._compiled_yuv.rgb_to_yuv420` (reference:
:func:`engine.yuv_reference.rgb_to_yuv420_reference`). They run in one of two builds of the
same source:

- ``aot``: the module ``engine._compiled_aot``, compiled ahead of time by
  ``python -m engine.build_kernels`` (the set-up runs it). It needs neither numba nor LLVM at
  run time, so a process's first frame costs nothing extra: importing numba and loading its
  cached machine code took about 0.4 s of every command-line render.
- ``jit``: numba's just-in-time build, used when the ahead-of-time module is missing or was
  built from other sources than the ones installed (its :func:`source_digest` differs).

Both are keyed by :func:`source_digest`, the digest of :data:`KERNEL_SOURCES`: the compiled
modules and the one leaf they import (:mod:`engine.kernel_constants`), nothing else, so an edit
to a reference or to this file leaves the build current. numba's own cache checks only the
date of the file that defines each cached function, not of the functions it calls from other
files; so the JIT's cache lives in a folder named for the digest (:func:`jit_cache_dir`), and
an edit to any compiled source starts from a fresh cache.

The choice is made once, at the first frame, and :func:`kernel_build` tells which it was.
"""

from __future__ import annotations

import importlib
import os
import zlib
from collections.abc import Callable
from functools import cache
from pathlib import Path
from types import ModuleType
from typing import Literal

import numpy as np

from engine.yuv import yuv420_bytes

__all__ = [
    "KERNEL_SOURCES",
    "jit_cache_dir",
    "kernel_build",
    "rgb_to_yuv420",
    "skew_into",
    "source_digest",
]

AOT_MODULE = "engine._compiled_aot"
#: The compiled modules (each imports only numba, NumPy, the others and the leaf) and the leaf
#: whose constants they compile in; tests/engine/test_kernels.py holds this to their imports.
KERNEL_SOURCES = (
    "_compiled_skew.py",
    "_compiled_nearest.py",
    "_compiled_resample.py",
    "_compiled_vertical.py",
    "_compiled_yuv.py",
    "kernel_constants.py",
)
_PACKAGE = Path(__file__).parent


def source_digest() -> int:
    """A signed 64-bit digest of the kernel sources: what an ahead-of-time build must match
    (two CRC-32s, of the sources and of their reverse: a stale build is what it guards
    against, not an adversary)."""
    data = b"".join((_PACKAGE / name).read_bytes() for name in KERNEL_SOURCES)
    value = (zlib.crc32(data) << 32) | zlib.crc32(data[::-1])
    return value - (1 << 64) if value >= 1 << 63 else value


def load_aot() -> ModuleType | None:
    """The ahead-of-time module if it is built and current, else None."""
    try:
        module = importlib.import_module(AOT_MODULE)
    except ImportError:
        return None
    return module if module.source_digest() == source_digest() else None


def jit_cache_dir(base: str | os.PathLike[str] | None = None) -> Path:
    """The folder of numba's cache for these sources: ``kernels-<digest>`` under ``base``,
    by default ``$NUMBA_CACHE_DIR`` when set, else ``engine/__pycache__`` (numba's own
    default place)."""
    root = Path(base or os.environ.get("NUMBA_CACHE_DIR") or _PACKAGE / "__pycache__")
    return root / f"kernels-{source_digest() & (1 << 64) - 1:016x}"


def load_jit() -> ModuleType:
    """numba's just-in-time kernels (imports numba; each compiles or loads its cache, in
    :func:`jit_cache_dir`, when first called). Returns a module with ``render`` and
    ``rgb_to_yuv420``, as the ahead-of-time one has."""
    from numba.core import config

    # numba reads CACHE_DIR as each function is decorated, so it is set for these imports
    # only; it keeps a value set here until a NUMBA_ variable of the environment changes.
    settings = vars(config)  # its settings are set from the environment at run time
    saved: str = settings["CACHE_DIR"]
    settings["CACHE_DIR"] = str(jit_cache_dir(saved or None))
    try:
        skew = importlib.import_module("engine._compiled_skew")
        yuv = importlib.import_module("engine._compiled_yuv")
    finally:
        settings["CACHE_DIR"] = saved
    module = ModuleType("engine._compiled_jit", "numba's just-in-time build of the kernels")
    module.render = skew.render  # type: ignore[attr-defined]
    module.rgb_to_yuv420 = yuv.rgb_to_yuv420  # type: ignore[attr-defined]
    return module


@cache
def _kernels() -> tuple[ModuleType, Literal["aot", "jit"]]:
    aot = load_aot()
    return (aot, "aot") if aot is not None else (load_jit(), "jit")


def kernel_build() -> Literal["aot", "jit"]:
    """``'aot'`` or ``'jit'``: the build that renders frames in this process."""
    return _kernels()[1]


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
    instead of this process's (tests compare the two). See :func:`engine._compiled_skew.render`.
    """
    tan = float(np.tan(np.deg2rad(np.float64(phi))))
    (render or _kernels()[0].render)(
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


def rgb_to_yuv420(
    frame: np.ndarray, out: np.ndarray | None = None, *, convert: Callable[..., None] | None = None
) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB -> flat ``yuv420p`` bytes, BT.709 limited range, an odd side
    padded with black (:mod:`engine.yuv`); written into ``out`` (``yuv420_bytes(W, H)``
    bytes) when given. ``convert``: a kernel build to use instead of this process's."""
    rows, cols = frame.shape[:2]
    if out is None:
        out = np.empty(yuv420_bytes(cols, rows), dtype=np.uint8)
    src = np.ascontiguousarray(frame).reshape(-1)
    (convert or _kernels()[0].rgb_to_yuv420)(src, rows, cols, out)
    return out
