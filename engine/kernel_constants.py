"""The numbers the compiled kernels are built with: the one leaf they import.

Like scikit-image's ``_shared/interpolation``, on which its compiled warps depend, this module
holds only constants and imports nothing of the engine and not numba, so that the compiled
kernels (``engine._compiled_*``) and their NumPy references (:mod:`engine.skew_reference`,
:mod:`engine.yuv_reference`) share one definition of each number while the ahead-of-time
build's :func:`engine.kernels.source_digest` covers the compiled sources and this file only:
an edit to a reference does not make a build stale.

Skew (the paper's inverse mapping ``T^-1`` resampled along the skew axis): taps per
interpolation, the fixed-point 1.0 of the weights, and Keys' cubic parameter.

Colour: BT.709 limited-range ``yuv420p`` in 16-bit fixed point (Rec. ITU-R BT.709, item 3.2:
``Y' = 0.2126 R + 0.7152 G + 0.0722 B``; ``Y = 16 + 219 / 255 * Y'``,
``Cb = 128 + 224 / 255 * (B - Y') / 1.8556``, ``Cr = 128 + 224 / 255 * (R - Y') / 1.5748``).
"""

from __future__ import annotations

from typing import Final

import numpy as np

__all__ = [
    "CB_COEF",
    "CR_COEF",
    "JIT_OPTIONS",
    "KB",
    "KEYS_A",
    "KR",
    "ONE",
    "ONE_BITS",
    "SHIFT",
    "TAPS",
    "Y_COEF",
]

#: numba's options for every compiled kernel: cached, releasing the GIL, no bounds checks.
JIT_OPTIONS: Final = {"cache": True, "nogil": True, "boundscheck": False}

#: Source pixels each output pixel reads along the skew axis (the kernels' ``taps``).
TAPS: Final = {"nearest": 1, "bilinear": 2, "bicubic": 4}
ONE_BITS: Final = 14
#: Fixed-point 1.0 of the interpolation weights.
ONE: Final = 1 << ONE_BITS
#: Keys' cubic convolution parameter, as MATLAB's ``imresize`` bicubic.
KEYS_A: Final = -0.5

#: Colour coefficients are ``round(c * 2**SHIFT)``.
SHIFT: Final = 16
KR: Final = 0.2126
KB: Final = 0.0722
_LUMA = np.array([KR, 1 - KR - KB, KB])


def _fixed(row: np.ndarray, scale: float, total: int) -> tuple[int, int, int]:
    """Round ``row * scale`` to fixed point, the largest term taking the rounding error so
    that the three sum to ``total`` (grey stays grey, white stays 235)."""
    fixed = np.rint(row * scale * (1 << SHIFT)).astype(np.int64)
    fixed[np.argmax(np.abs(fixed))] += total - fixed.sum()
    return int(fixed[0]), int(fixed[1]), int(fixed[2])


Y_COEF: Final = _fixed(_LUMA, 219 / 255, round(219 / 255 * (1 << SHIFT)))
CB_COEF: Final = _fixed((np.array([0, 0, 1.0]) - _LUMA) / (2 * (1 - KB)), 224 / 255, 0)
CR_COEF: Final = _fixed((np.array([1.0, 0, 0]) - _LUMA) / (2 * (1 - KR)), 224 / 255, 0)
