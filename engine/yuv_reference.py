"""The NumPy reference of the RGB -> yuv420p conversion (BT.709, limited range, fixed point).

The compiled fast path (:func:`engine.kernels.rgb_to_yuv420`, :mod:`engine._compiled_yuv`) is
tested against :func:`rgb_to_yuv420_reference` byte for byte; nothing in production imports
this module. The formulas and the planes' layout are :mod:`engine.yuv`'s.
"""

from __future__ import annotations

import numpy as np

from engine.kernel_constants import CB_COEF, CR_COEF, SHIFT, Y_COEF
from engine.yuv import yuv420_size

__all__ = ["rgb_to_yuv420_reference"]


def rgb_to_yuv420_reference(frame: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB -> the flat ``yuv420p`` bytes (see :mod:`engine.yuv`)."""
    height, width = frame.shape[:2]
    w2, h2 = yuv420_size(width, height)
    rgb = np.zeros((h2, w2, 3), np.int64)
    rgb[:height, :width] = frame
    half = 1 << (SHIFT - 1)
    y = 16 + ((rgb @ np.array(Y_COEF) + half) >> SHIFT)
    block = rgb.reshape(h2 // 2, 2, w2 // 2, 2, 3).sum(axis=(1, 3))  # 4x the mean colour
    planes = [y]
    for coef in (CB_COEF, CR_COEF):
        planes.append(128 + ((block @ np.array(coef) + 4 * half) >> (SHIFT + 2)))
    return np.concatenate([np.clip(p, 0, 255).astype(np.uint8).reshape(-1) for p in planes])
