"""An independent per-pixel reference of the paper's skew and overture frames.

Written from the paper's equations alone, one output pixel at a time, with exact rational
arithmetic for the inverse map so that rounding half away from zero is decided on the true
value of ``m' - s (n - n0) tan(phi)`` (``tan`` and the product ``s (n - n0) tan`` are float64,
as the engine specifies). Slow by design: for tiny images only.
"""

from __future__ import annotations

import math
from fractions import Fraction

import numpy as np


def tan_deg(phi: float) -> float:
    return float(np.tan(np.deg2rad(phi)))


def round_half_away(x: Fraction) -> int:
    """MATLAB's round: halves go away from zero."""
    if x >= 0:
        return math.floor(x + Fraction(1, 2))
    return -math.floor(-x + Fraction(1, 2))


def inverse(p: int, line: int, fixed: int, sign: int, tan: float) -> Fraction:
    """T^-1 along the skew axis: x = x' - s (line - fixed) tan, the product in float64."""
    shift = float(sign * (line - fixed)) * tan
    return Fraction(p) - Fraction(shift)


def keys(x: float) -> float:
    """Keys' cubic kernel, a = -0.5."""
    a = -0.5
    x = abs(x)
    if x <= 1:
        return (a + 2) * x**3 - (a + 3) * x**2 + 1
    if x < 2:
        return a * x**3 - 5 * a * x**2 + 8 * a * x - 4 * a
    return 0.0


def _setup(image: np.ndarray, axis: str, edge: str | None):
    rows, cols = image.shape[:2]
    if axis == "vertical":
        edge = edge or "left"
        fixed = 0 if edge == "left" else cols - 1
    else:
        edge = edge or "top"
        fixed = 0 if edge == "top" else rows - 1
    return rows, cols, fixed


def taps(
    image: np.ndarray,
    phi: float,
    m: int,
    n: int,
    *,
    axis: str,
    edge: str | None,
    sign: int,
    interpolation: str,
) -> list[tuple[float, np.ndarray]]:
    """The in-range (weight, source pixel) pairs that make output pixel (m, n)."""
    rows, cols, fixed = _setup(image, axis, edge)
    tan = tan_deg(phi)
    if axis == "vertical":
        x = inverse(m, n, fixed, sign, tan)
        extent = rows

        def at(i: int) -> np.ndarray:
            return image[i, n].astype(np.float64)
    else:
        x = inverse(n, m, fixed, sign, tan)
        extent = cols

        def at(i: int) -> np.ndarray:
            return image[m, i].astype(np.float64)

    if interpolation == "nearest":
        i = round_half_away(x)
        return [(1.0, at(i))] if 0 <= i < extent else []
    i0 = math.floor(x)
    u = float(x - i0)
    if interpolation == "bilinear":
        pairs = [(i0, 1.0 - u), (i0 + 1, u)]
    else:
        pairs = [(i0 - 1, keys(u + 1)), (i0, keys(u)), (i0 + 1, keys(1 - u)), (i0 + 2, keys(2 - u))]
    return [(w, at(i)) for i, w in pairs if 0 <= i < extent]


def skew(
    image: np.ndarray,
    phi: float,
    *,
    axis: str,
    edge: str | None = None,
    sign: int = 1,
    interpolation: str = "nearest",
) -> tuple[np.ndarray, np.ndarray]:
    """Unrounded skew: P = sum of in-range w * f (float64, (M, N, C)) and the raw in-range
    weight sum (float64, (M, N))."""
    rows, cols, channels = image.shape
    acc = np.zeros((rows, cols, channels))
    cov = np.zeros((rows, cols))
    for m in range(rows):
        for n in range(cols):
            for w, value in taps(
                image, phi, m, n, axis=axis, edge=edge, sign=sign, interpolation=interpolation
            ):
                acc[m, n] += w * value
                cov[m, n] += w
    return acc, cov


def frame(
    foreground: np.ndarray,
    background: np.ndarray | None,
    color: tuple[int, int, int],
    phi: float,
    *,
    axis: str,
    edge: str | None = None,
    sign: int = 1,
    interpolation: str = "nearest",
    composite: str = "mask",
) -> np.ndarray:
    """One overture frame as float64 before the final rounding (paper + the engine's docs).

    Colour: out = P + color (1 - cov). Mask: a = coverage * alpha, out = fg a + bg (1 - a),
    with an RGBA foreground's colour weighted by its alpha before resampling. Paper-xor:
    r2 .* xor(r2, r1) + r1 with r1 the skewed foreground rounded to uint8, 0 outside.
    """
    rows, cols = foreground.shape[:2]
    bg = (
        np.broadcast_to(np.asarray(color, dtype=np.float64), (rows, cols, 3))
        if background is None
        else background.astype(np.float64)
    )
    if background is not None and composite == "paper-xor":
        acc, _ = skew(
            foreground[..., :3], phi, axis=axis, edge=edge, sign=sign, interpolation=interpolation
        )
        r1 = np.clip(np.floor(acc + 0.5), 0, 255).astype(np.uint8)
        r2 = background
        out = np.zeros((rows, cols, 3))
        for m in range(rows):
            for n in range(cols):
                for c in range(3):
                    x = bool(r2[m, n, c] != 0) != bool(r1[m, n, c] != 0)  # MATLAB xor
                    # uint8 .* logical -> uint8; uint8 + uint8 saturates at 255
                    out[m, n, c] = min(int(r2[m, n, c]) * int(x) + int(r1[m, n, c]), 255)
        return out
    fg = foreground.astype(np.float64)
    if foreground.shape[2] == 4:
        alpha = fg[..., 3:4] / 255.0
        weighted = np.concatenate([fg[..., :3] * alpha, alpha], axis=2)
    else:
        weighted = np.concatenate([fg, np.ones((rows, cols, 1))], axis=2)
    out = np.zeros((rows, cols, 3))
    for m in range(rows):
        for n in range(cols):
            total = np.zeros(4)
            for w, value in taps(
                weighted, phi, m, n, axis=axis, edge=edge, sign=sign, interpolation=interpolation
            ):
                total += w * value
            a = min(max(total[3], 0.0), 1.0)
            out[m, n] = total[:3] + bg[m, n] * (1.0 - a)
    return np.clip(out, 0, 255)


def transparent_frame(
    foreground: np.ndarray,
    background: np.ndarray | None,
    phi: float,
    *,
    axis: str,
    edge: str | None = None,
    sign: int = 1,
    interpolation: str = "nearest",
) -> np.ndarray:
    """One frame of a transparent overture, float64 (M, N, 4) with straight alpha in 0..255.

    The foreground weighted by its alpha (1 for RGB) is resampled like every channel, over
    nothing: a_top = clip(sum w a), c_top = sum w c a (premultiplied). Under it the background
    (RGBA or RGB, else none) by Porter-Duff over: a = a_top + a_bg (1 - a_top), premultiplied
    colour c_top + c_bg a_bg (1 - a_top); the colour is that divided by a (0 where a = 0).
    """
    rows, cols = foreground.shape[:2]
    fg = foreground.astype(np.float64)
    alpha = fg[..., 3:4] / 255.0 if foreground.shape[2] == 4 else np.ones((rows, cols, 1))
    weighted = np.concatenate([fg[..., :3] * alpha, alpha], axis=2)
    if background is None:
        below = np.zeros((rows, cols, 4))
    else:
        bg = background.astype(np.float64)
        bg_alpha = bg[..., 3:4] / 255.0 if background.shape[2] == 4 else np.ones((rows, cols, 1))
        below = np.concatenate([bg[..., :3] * bg_alpha, bg_alpha], axis=2)
    out = np.zeros((rows, cols, 4))
    for m in range(rows):
        for n in range(cols):
            total = np.zeros(4)
            for w, value in taps(
                weighted, phi, m, n, axis=axis, edge=edge, sign=sign, interpolation=interpolation
            ):
                total += w * value
            a_top = min(max(total[3], 0.0), 1.0)
            a = a_top + below[m, n, 3] * (1.0 - a_top)
            colour = total[:3] + below[m, n, :3] * (1.0 - a_top)
            out[m, n, :3] = np.clip(colour / a, 0, 255) if a > 0 else 0.0
            out[m, n, 3] = a * 255.0
    return out
