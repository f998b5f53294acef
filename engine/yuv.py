"""The encoder's YUV 4:2:0 frames: BT.709, limited ("tv") range, and the planes' layout.

What H.264 and VP9 store (``yuv420p``, tagged bt709 / tv). With full-range luma
``Y' = 0.2126 R + 0.7152 G + 0.0722 B`` (Rec. ITU-R BT.709, item 3.2):

- ``Y  = 16 + 219 / 255 * Y'`` for every pixel;
- ``Cb = 128 + 224 / 255 * (B - Y') / 1.8556`` and ``Cr = 128 + 224 / 255 * (R - Y') / 1.5748``
  once per 2x2 block, of the block's mean colour (chroma sited at the block's centre).

in 16-bit fixed point (the coefficients are :mod:`engine.kernel_constants`'). An odd width or
height is padded by one black column / row at the right / bottom, as the mp4's ``pad`` filter
did before. Planes follow each other: Y (H2 x W2), Cb, Cr (H2/2 x W2/2), ``W2, H2`` the even
size. :func:`engine.kernels.rgb_to_yuv420` converts a frame (compiled,
:mod:`engine._compiled_yuv`); :func:`engine.yuv_reference.rgb_to_yuv420_reference` is its
NumPy reference, equal to it byte for byte.
"""

from __future__ import annotations

__all__ = ["yuv420_bytes", "yuv420_size"]


def yuv420_size(width: int, height: int) -> tuple[int, int]:
    """The even frame size the planes have."""
    return width + width % 2, height + height % 2


def yuv420_bytes(width: int, height: int) -> int:
    """The bytes of a frame's three planes."""
    w2, h2 = yuv420_size(width, height)
    return w2 * h2 * 3 // 2
