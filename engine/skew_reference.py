"""The NumPy reference of the paper's two shears of a digital image, by inverse mapping.

Image ``f[m, n]``: ``m`` is the row 0..M-1, ``n`` the column 0..N-1; arrays are ``(M, N, C)``
uint8 with C = 3 or 4. The paper (section "Skewing or Shearing a Digital Image") defines

* vertical skewing   ``m' = m + n tan(phi)``, ``n' = n``, ``T = [[1, tan], [0, 1]]``;
* horizontal skewing ``m' = m``, ``n' = m tan(phi) + n``, ``T = [[1, 0], [tan, 1]]``;

and computes the skewed image by applying ``T^-1`` to every output pixel and taking the nearest
source pixel, any source outside ``0..M-1`` / ``0..N-1`` giving the fill ("set to 0 gray
level"). The output has the input's size. Generalised by the line that stays fixed and the way
the image shears (``s`` = ``sign``)::

    vertical:   m = m' - s (n - n0) tan(phi),  n = n',  n0 = 0 ('left') or N-1 ('right')
    horizontal: n = n' - s (m - m0) tan(phi),  m = m',  m0 = 0 ('top') or M-1 ('bottom')

Numerics. ``tan = np.tan(np.deg2rad(phi))`` in float64, so 90 degrees gives ~1.6e16 and only
the fixed line stays. Each line's shift ``D = fl(s (k - k0) * tan)`` is one float64 product;
the source coordinate ``x = m' - D`` is then evaluated *exactly* by splitting ``D = K + F``
(``K = floor(D)``, ``F = D - K`` is exact), so every line moves by one integer offset and the
result does not depend on float64 cancellation in ``m' - D``. Nearest rounds half away from
zero (MATLAB's ``round``): with ``F == 0.5`` the source ``x = -0.5`` rounds to -1 (outside)
while ``x = 0.5`` rounds to 1, so such a line never samples its first source pixel.

Interpolation. ``bilinear`` and ``bicubic`` (Keys, a = -0.5, as MATLAB) resample the skew axis
only; the other coordinate is an integer. Taps outside the image are transparent:

* ``pixels`` = sum over in-range taps of ``w * f`` (the skewed image over 0, rounded, clipped
  to 0..255): the paper's "fill with 0" generalised;
* ``coverage`` = sum of the in-range weights, clipped to 0..1 (bicubic's negative lobes can
  make the raw sum leave 0..1 at the sheared edge). Compositing is then
  ``out = clip(P + background * (1 - coverage))`` with ``P`` the unclipped weighted sum.

This module is the reference the compiled fast path (:func:`engine.kernels.skew_into`, which
the frame renderer runs) is tested against; nothing in production imports it. Public
functions: :func:`skew_frame_reference` (plain NumPy, slow and exact) and
:func:`kernel_coverage_reference` (the fixed-point coverage the compiled kernels composite
with); the per-line tables the compiled kernels rebuild are :func:`line_shifts`,
:func:`nearest_lines` and :func:`tap_lines`. The constants are :mod:`engine.kernel_constants`'.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from engine.errors import EngineError
from engine.kernel_constants import KEYS_A, ONE
from engine.spec import EDGES_BY_AXIS, INTERPOLATIONS

__all__ = [
    "LineShifts",
    "NearestLines",
    "TapLines",
    "keys_weight",
    "kernel_coverage_reference",
    "line_shifts",
    "nearest_lines",
    "skew_frame_reference",
    "tap_lines",
]


@dataclass(frozen=True)
class LineShifts:
    """Each line's shift ``D = K + F`` along the skew axis (``K`` integer, ``0 <= F < 1``).

    ``count`` lines (columns for vertical, rows for horizontal) of ``extent`` pixels each.
    Shifts far outside the image are clamped (the line is empty either way).
    """

    extent: int
    k: np.ndarray  # int64, floor(D)
    f: np.ndarray  # float64, D - floor(D)


def _check(
    image: np.ndarray, phi: float, axis: str, edge: str | None, sign: int, interpolation: str
) -> str:
    if (
        not isinstance(image, np.ndarray)
        or image.dtype != np.uint8
        or image.ndim != 3
        or (image.shape[2] not in (3, 4))
    ):
        shape = getattr(image, "shape", None)
        raise EngineError(
            f"image must be a (M, N, 3|4) uint8 array, got {shape}", field="image", value=shape
        )
    if image.shape[0] < 1 or image.shape[1] < 1:
        raise EngineError(f"image is empty: {image.shape}", field="image", value=image.shape)
    if axis not in EDGES_BY_AXIS:
        raise EngineError(
            f"axis must be vertical or horizontal, got {axis!r}", field="axis", value=axis
        )
    if edge is None:
        edge = EDGES_BY_AXIS[axis][0]
    if edge not in EDGES_BY_AXIS[axis]:
        raise EngineError(
            f"edge {edge!r} does not belong to the {axis} axis", field="edge", value=edge
        )
    if sign not in (1, -1) or isinstance(sign, bool):
        raise EngineError(f"sign must be 1 or -1, got {sign!r}", field="sign", value=sign)
    if interpolation not in INTERPOLATIONS:
        raise EngineError(
            f"unknown interpolation {interpolation!r}", field="interpolation", value=interpolation
        )
    if isinstance(phi, bool) or not (
        isinstance(phi, (int, float, np.floating, np.integer)) and 0 <= phi <= 90
    ):
        raise EngineError(
            f"skew angle must be 0..90 degrees, got {phi!r}", field="angles", value=phi
        )
    return edge


def line_shifts(count: int, extent: int, phi: float, *, fixed: int, sign: int) -> LineShifts:
    """Per-line shift ``D_k = s (k - k0) tan(phi)`` of the inverse map ``x = x' - D_k``.

    Parameters
    ----------
    count : int
        Number of lines (N for vertical skew, M for horizontal).
    extent : int
        Pixels along each line (M for vertical, N for horizontal).
    phi : float
        Skew angle in degrees, 0..90.
    fixed : int
        ``k0``, the index of the line that stays fixed.
    sign : {1, -1}
        ``s``, the direction of the shear.
    """
    tan = np.tan(np.deg2rad(np.float64(phi)))
    d = (sign * (np.arange(count, dtype=np.int64) - fixed)).astype(np.float64) * tan
    # Beyond the image by more than a kernel's reach every tap is outside; clamping keeps
    # the integer part small (90 degrees gives |D| ~ 1.6e16 * count).
    limit = float(extent + 8)
    d = np.clip(d, -limit, limit)
    k = np.floor(d)
    return LineShifts(extent=extent, k=k.astype(np.int64), f=d - k)


@dataclass(frozen=True)
class NearestLines:
    """Nearest-neighbour table: output position ``p`` of line ``k`` samples ``p - c[k]``,
    valid for ``lo[k] <= p < hi[k]`` (both monotone in ``k``)."""

    c: np.ndarray
    lo: np.ndarray
    hi: np.ndarray


def nearest_lines(shifts: LineShifts) -> NearestLines:
    """Round half away from zero of ``x = p - K - F`` as one integer offset per line.

    ``F < 0.5``: ``p - K``; ``F > 0.5``: ``p - K - 1``; ``F == 0.5``: ``p - K`` when ``x > 0``
    and ``p - K - 1`` when ``x < 0``, so source 0 (reached only from ``x = -0.5``) is skipped.
    """
    k, f, extent = shifts.k, shifts.f, shifts.extent
    c = k + (f > 0.5)
    first = (f == 0.5).astype(np.int64)
    lo = np.clip(c + first, 0, extent)
    hi = np.clip(c + extent, 0, extent)
    return NearestLines(c=c, lo=lo, hi=np.maximum(hi, lo))


def keys_weight(x: np.ndarray) -> np.ndarray:
    """Keys' cubic convolution kernel with a = -0.5 (MATLAB's ``imresize`` bicubic)."""
    a = KEYS_A
    x = np.abs(x)
    x2, x3 = x * x, x * x * x
    inner = (a + 2) * x3 - (a + 3) * x2 + 1
    outer = a * x3 - 5 * a * x2 + 8 * a * x - 4 * a
    return np.where(x <= 1, inner, np.where(x < 2, outer, 0.0))


@dataclass(frozen=True)
class TapLines:
    """Interpolation table: output position ``p`` of line ``k`` samples the sources
    ``p + base[k] + j`` with weights ``weights[k, j]`` (float64) for ``j`` in ``0..taps-1``."""

    base: np.ndarray
    weights: np.ndarray

    def fixed_point(self) -> np.ndarray:
        """Weights as int32 in units of ``ONE`` (2**14), each line summing to ``ONE``."""
        w: np.ndarray = np.rint(self.weights * ONE).astype(np.int32)
        # Put the rounding residue on the heaviest tap so a full pixel stays exactly 1.
        heavy = np.argmax(w, axis=1)
        w[np.arange(w.shape[0]), heavy] += ONE - w.sum(axis=1, dtype=np.int32)
        return w


def tap_lines(shifts: LineShifts, interpolation: str) -> TapLines:
    """Taps and weights of ``x = p - K - F = (p - K - 1) + u`` with ``u = 1 - F``.

    Bilinear: sources ``p-K-1, p-K`` with weights ``F, 1-F``. Bicubic: sources
    ``p-K-2 .. p-K+1`` with Keys weights of the distances ``1+u, u, 1-u, 2-u``.
    """
    k, f = shifts.k, shifts.f
    if interpolation == "bilinear":
        return TapLines(base=-k - 1, weights=np.stack([f, 1.0 - f], axis=1))
    if interpolation == "bicubic":
        u = 1.0 - f
        dist = np.stack([1.0 + u, u, 1.0 - u, 2.0 - u], axis=1)
        return TapLines(base=-k - 2, weights=keys_weight(dist))
    raise EngineError(
        f"no taps for interpolation {interpolation!r}", field="interpolation", value=interpolation
    )


def _geometry(image: np.ndarray, phi: float, axis: str, edge: str, sign: int) -> LineShifts:
    rows, cols = image.shape[:2]
    if axis == "vertical":
        return line_shifts(cols, rows, phi, fixed=0 if edge == "left" else cols - 1, sign=sign)
    return line_shifts(rows, cols, phi, fixed=0 if edge == "top" else rows - 1, sign=sign)


def skew_frame_reference(
    image: np.ndarray,
    phi: float,
    *,
    axis: str,
    edge: str | None = None,
    sign: int = 1,
    interpolation: str = "nearest",
) -> tuple[np.ndarray, np.ndarray]:
    """Skew ``image`` by ``phi`` degrees (paper: vertical ``m' = m + n tan(phi)``, horizontal
    ``n' = m tan(phi) + n``) by inverse mapping ``T^-1``, keeping its size: plain NumPy, the
    reference the compiled kernels are tested against. Every output pixel is computed by
    vectorised gathers with float64 weights (slow, exact).

    Parameters
    ----------
    image : (M, N, C) uint8 array, C = 3 or 4
        ``f[m, n]``; all C channels are skewed alike (an alpha channel is not premultiplied).
    phi : float
        Skew angle in degrees, 0..90 (0 is the identity, 90 leaves only the fixed line).
    axis : {'vertical', 'horizontal'}
    edge : {'left', 'right'} (vertical), {'top', 'bottom'} (horizontal), or None
        The line that stays fixed; None is the paper's (left / top).
    sign : {1, -1}
        1 is the paper's positive ``tan``; -1 shears the other way.
    interpolation : {'nearest', 'bilinear', 'bicubic'}

    Returns
    -------
    pixels : (M, N, C) uint8 array
        The skewed image over 0: the in-range taps' weighted sum, rounded and clipped (with
        nearest exactly the paper's result with fill 0).
    coverage : (M, N) array
        Nearest: bool, true where the source is inside the image. Bilinear / bicubic:
        float32 in 0..1, the sum of the in-range weights clipped to 0..1.
    """
    edge = _check(image, phi, axis, edge, sign, interpolation)
    shifts = _geometry(image, phi, axis, edge, sign)
    # Work along axis 0 (the skew axis); the horizontal case is the transposed problem.
    src = image if axis == "vertical" else image.transpose(1, 0, 2)
    extent, lines = src.shape[:2]
    p = np.arange(extent, dtype=np.int64)[:, None]
    line = np.arange(lines)[None, :]
    if interpolation == "nearest":
        j = p - shifts.k[None, :]
        f = shifts.f[None, :]
        # x = j - F; half away from zero: F == .5 rounds up for x > 0 (j >= 1), down otherwise
        source = np.where(f < 0.5, j, np.where(f > 0.5, j - 1, np.where(j >= 1, j, j - 1)))
        valid = (source >= 0) & (source < extent)
        pixels = np.where(valid[..., None], src[np.clip(source, 0, extent - 1), line], 0)
        pixels = pixels.astype(np.uint8)
        coverage = valid
    else:
        taps = tap_lines(shifts, interpolation)
        acc = np.zeros(src.shape[:2] + (src.shape[2],), dtype=np.float64)
        cov = np.zeros(src.shape[:2], dtype=np.float64)
        for j in range(taps.weights.shape[1]):
            source = p + taps.base[None, :] + j
            valid = (source >= 0) & (source < extent)
            w = np.where(valid, taps.weights[None, :, j], 0.0)
            acc += w[..., None] * src[np.clip(source, 0, extent - 1), line]
            cov += w
        pixels = np.clip(np.floor(acc + 0.5), 0, 255).astype(np.uint8)
        coverage = np.clip(cov, 0.0, 1.0).astype(np.float32)
    if axis == "horizontal":
        pixels, coverage = pixels.transpose(1, 0, 2), coverage.T
    return np.ascontiguousarray(pixels), np.ascontiguousarray(coverage)


def kernel_coverage_reference(
    image: np.ndarray,
    phi: float,
    *,
    axis: str,
    edge: str | None = None,
    sign: int = 1,
    interpolation: str = "nearest",
) -> np.ndarray:
    """The coverage the compiled kernels composite ``image`` skewed by ``phi`` with.

    Nearest: bool, true where the source is inside the image (as :func:`skew_frame_reference`).
    Bilinear / bicubic: float32, the sum of the in-range taps' fixed-point weights
    (:meth:`TapLines.fixed_point`, in units of ``ONE`` = 2**14) clipped to 0..1, which is what
    the kernels blend the background with, ``out = clip(P + bg * (1 - coverage))``.
    """
    edge = _check(image, phi, axis, edge, sign, interpolation)
    rows, cols = image.shape[:2]
    shifts = _geometry(image, phi, axis, edge, sign)
    if interpolation == "nearest":
        return _nearest_coverage(nearest_lines(shifts), axis, rows, cols)
    return _tap_coverage(tap_lines(shifts, interpolation), axis, rows, cols)


def _nearest_coverage(table: NearestLines, axis: str, rows: int, cols: int) -> np.ndarray:
    extent = rows if axis == "vertical" else cols
    p = np.arange(extent)[:, None]
    mask = (p >= table.lo[None, :]) & (p < table.hi[None, :])
    return mask if axis == "vertical" else np.ascontiguousarray(mask.T)


def _tap_coverage(taps: TapLines, axis: str, rows: int, cols: int) -> np.ndarray:
    extent = rows if axis == "vertical" else cols
    p = np.arange(extent)[:, None]
    w = taps.fixed_point()
    cov = np.zeros((extent, w.shape[0]), dtype=np.int64)
    for j in range(w.shape[1]):
        source = p + taps.base[None, :] + j
        cov += np.where((source >= 0) & (source < extent), w[None, :, j], 0)
    cov = (np.clip(cov, 0, ONE) / ONE).astype(np.float32)
    return cov if axis == "vertical" else np.ascontiguousarray(cov.T)
