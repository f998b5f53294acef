"""Putting the skewed foreground on its background (the paper's two overture kinds).

Skewing "over user-defined background color" fills the uncovered region with the colour;
"over user-provided image frame" the paper combines foreground ``r1`` (filled with 0 where
uncovered) and background ``r2`` per channel as ``r2 (x) xor(r2, r1) + r1``. Overture offers
that formula as ``composite='paper-xor'`` (:func:`composite_paper_xor`) and, by default,
``'mask'``: the warp's coverage (times the foreground's alpha) decides,
``out = fg * a + bg * (1 - a)``, so a black foreground pixel stays black. The colour fill and
the mask are fused into the compiled skew (:func:`engine.kernels.skew_into`, run by
:mod:`engine.frames`); tests hold them against tests/engine/reference.py.

An RGBA foreground is premultiplied by its alpha (:func:`premultiply`) *before* skewing, so
that interpolation mixes colour and alpha alike; its skewed alpha channel is then
``coverage * alpha``. Arithmetic is uint8 / uint16 fixed point with rounding (``x / 255`` as
``(x + 128 + ((x + 128) >> 8)) >> 8``).
"""

from __future__ import annotations

import numpy as np


def _div255(x: np.ndarray) -> np.ndarray:
    """Round ``x / 255`` for ``0 <= x <= 255 * 255`` (uint32 in, uint8 out)."""
    x = x + 128
    out: np.ndarray = ((x + (x >> 8)) >> 8).astype(np.uint8)
    return out


def premultiply(rgba: np.ndarray) -> np.ndarray:
    """``(r a, g a, b a, a) / 255`` rounded: the form in which an RGBA foreground is skewed."""
    alpha = rgba[..., 3:4].astype(np.uint32)
    out = np.empty_like(rgba)
    out[..., :3] = _div255(rgba[..., :3].astype(np.uint32) * alpha)
    out[..., 3] = rgba[..., 3]
    return out


def opaque(rgb: np.ndarray) -> np.ndarray:
    """An RGB image as RGBA with alpha 255 everywhere (a new array)."""
    out = np.empty((*rgb.shape[:2], 4), dtype=np.uint8)
    out[..., :3] = rgb[..., :3]
    out[..., 3] = 255
    return out


def over_premultiplied(top: np.ndarray, below: np.ndarray, out: np.ndarray) -> np.ndarray:
    """Porter-Duff *over* of premultiplied RGBA images: ``out = top + below (1 - a_top)``
    per channel, alpha included, rounded; written into ``out`` (may be ``top``)."""
    keep = 255 - top[..., 3:4].astype(np.uint32)
    out[...] = top + _div255(below.astype(np.uint32) * keep)
    return out


def over_alpha(top: np.ndarray, below: np.ndarray) -> np.ndarray:
    """The alpha of *over*: ``a_top + a_below (1 - a_top)``, rounded (uint8 planes)."""
    keep = 255 - top.astype(np.uint32)
    out: np.ndarray = top + _div255(below.astype(np.uint32) * keep)
    return out


def unpremultiply(rgba: np.ndarray) -> np.ndarray:
    """Premultiplied RGBA to straight alpha, in place: ``c = round(c 255 / a)`` (at most 255)
    where ``0 < a < 255``; fully opaque and fully transparent pixels are left as they are
    (a transparent one is all zeros already). Only the partly covered pixels are touched,
    which for an opaque foreground are just the sheared edge."""
    flat = rgba.reshape(-1, 4)
    alpha = flat[:, 3]
    partial = np.flatnonzero((alpha - np.uint8(1)) < 254)  # 1..254; uint8 wraps 0 to 255
    if partial.size:
        pixels = flat[partial]
        a = pixels[:, 3:4].astype(np.uint32)
        colour = (pixels[:, :3].astype(np.uint32) * 255 + a // 2) // a
        pixels[:, :3] = np.minimum(colour, 255)
        flat[partial] = pixels
    return rgba


def composite_paper_xor(foreground: np.ndarray, background: np.ndarray) -> np.ndarray:
    """The paper's ``r2 (x) xor(r2, r1) + r1`` per channel, as MATLAB evaluates it.

    ``xor`` is the logical xor of non-zero values, ``uint8 .* logical`` keeps ``r2`` where
    the xor is true and gives 0 elsewhere, and ``+`` saturates at 255. So a channel shows the
    foreground where it is non-zero and the background where it is 0: the paper's artefact
    (a zero channel of the foreground lets the background through) is kept.

    Parameters
    ----------
    foreground : (M, N, 3) uint8
        ``r1``: the skewed foreground filled with 0 where uncovered.
    background : (M, N, 3) uint8
        ``r2``.
    """
    fg = foreground[..., :3]
    mask = np.logical_xor(background != 0, fg != 0)
    total = background.astype(np.uint16) * mask + fg
    image: np.ndarray = np.minimum(total, 255).astype(np.uint8)
    return image
