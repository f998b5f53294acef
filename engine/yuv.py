"""RGB frames to the encoder's YUV 4:2:0: BT.709, limited ("tv") range, in 16-bit fixed point.

What H.264 and VP9 store (``yuv420p``, tagged bt709 / tv). With full-range luma
``Y' = 0.2126 R + 0.7152 G + 0.0722 B`` (Rec. ITU-R BT.709, item 3.2):

- ``Y  = 16 + 219 / 255 * Y'`` for every pixel;
- ``Cb = 128 + 224 / 255 * (B - Y') / 1.8556`` and ``Cr = 128 + 224 / 255 * (R - Y') / 1.5748``
  once per 2x2 block, of the block's mean colour (chroma sited at the block's centre).

An odd width or height is padded by one black column / row at the right / bottom, as the
mp4's ``pad`` filter did before. Planes follow each other: Y (H2 x W2), Cb, Cr (H2/2 x W2/2),
``W2, H2`` the even size. :func:`rgb_to_yuv420_reference` is the NumPy reference;
:func:`engine.kernels.rgb_to_yuv420` the compiled kernel, equal to it byte for byte.
"""

from __future__ import annotations

import numpy as np

SHIFT = 16  # coefficients are round(c * 2**16)
KR, KB = 0.2126, 0.0722
_LUMA = np.array([KR, 1 - KR - KB, KB])


def _fixed(row: np.ndarray, scale: float, total: int) -> tuple[int, int, int]:
    """Round ``row * scale`` to fixed point, the largest term taking the rounding error so
    that the three sum to ``total`` (grey stays grey, white stays 235)."""
    fixed = np.rint(row * scale * (1 << SHIFT)).astype(np.int64)
    fixed[np.argmax(np.abs(fixed))] += total - fixed.sum()
    return int(fixed[0]), int(fixed[1]), int(fixed[2])


Y_COEF = _fixed(_LUMA, 219 / 255, round(219 / 255 * (1 << SHIFT)))
CB_COEF = _fixed((np.array([0, 0, 1.0]) - _LUMA) / (2 * (1 - KB)), 224 / 255, 0)
CR_COEF = _fixed((np.array([1.0, 0, 0]) - _LUMA) / (2 * (1 - KR)), 224 / 255, 0)


def yuv420_size(width: int, height: int) -> tuple[int, int]:
    """The even frame size the planes have."""
    return width + width % 2, height + height % 2


def yuv420_bytes(width: int, height: int) -> int:
    w2, h2 = yuv420_size(width, height)
    return w2 * h2 * 3 // 2


def rgb_to_yuv420_reference(frame: np.ndarray) -> np.ndarray:
    """``(H, W, 3)`` uint8 RGB -> the flat ``yuv420p`` bytes (see the module docstring)."""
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
