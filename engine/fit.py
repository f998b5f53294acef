"""Fit geometry: the output frame's size and where an image of another size lands in it.

Pure arithmetic on ``(width, height)`` pairs; the resampling itself is done by
:func:`engine.media.fit_image`. Sizes here are ``(width, height)`` = ``(N, M)`` of an
``(M, N, C)`` array, as Pillow counts them.

The three modes:

- ``contain``: the whole image, scaled by ``min(W / w, H / h)``, centred; the rest of the frame
  is left uncovered (transparent, so the background shows through).
- ``cover``: the frame filled, scaled by ``max(W / w, H / h)``, the overflow cropped equally on
  both sides (centre crop).
- ``stretch``: scaled to ``W x H`` independently along each axis.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass

from engine.errors import SpecError
from engine.spec import FITS, OvertureSpec

Size = tuple[int, int]  # (width, height)


@dataclass(frozen=True)
class Placement:
    """How a source image maps into a destination frame.

    The source region ``box`` (``left, top, right, bottom`` in source pixels, fractional for a
    centre crop) is resampled to ``width x height`` and pasted at ``(x, y)`` of the frame.
    """

    box: tuple[float, float, float, float]
    x: int
    y: int
    width: int
    height: int

    @property
    def covers(self) -> bool:
        """True when the pasted image fills the whole destination frame."""
        return self.x == 0 and self.y == 0

    @property
    def size(self) -> Size:
        return (self.width, self.height)


def output_size(fg_size: Size, bg_size: Size | None, spec: OvertureSpec) -> Size:
    """The output frame's ``(width, height)``.

    An explicit ``spec.width`` / ``spec.height`` wins; else the background image's size; else
    the foreground's (the paper's case: every frame has the foreground's size).
    """
    _check_size("foreground", fg_size)
    if spec.width is not None and spec.height is not None:
        return (spec.width, spec.height)
    if bg_size is not None:
        _check_size("background", bg_size)
        return (int(bg_size[0]), int(bg_size[1]))
    return (int(fg_size[0]), int(fg_size[1]))


def placement(src_size: Size, dst_size: Size, fit: str) -> Placement:
    """Where an image of ``src_size`` lands in a frame of ``dst_size`` under ``fit``.

    Parameters
    ----------
    src_size, dst_size : (int, int)
        ``(width, height)`` of the source image and of the frame.
    fit : {'contain', 'cover', 'stretch'}

    Returns
    -------
    Placement
        ``contain``: the full source box, a centred rectangle of the scaled size (at least one
        pixel each way). ``cover``: a centred source box of the frame's aspect ratio, the whole
        frame as rectangle. ``stretch``: the full source box, the whole frame.
    """
    _check_size("source", src_size)
    _check_size("destination", dst_size)
    w, h = src_size
    dst_w, dst_h = dst_size
    full = (0.0, 0.0, float(w), float(h))
    if fit == "stretch" or (w, h) == (dst_w, dst_h):
        return Placement(full, 0, 0, dst_w, dst_h)
    if fit == "contain":
        scale = min(dst_w / w, dst_h / h)
        width = min(dst_w, max(1, round(w * scale)))
        height = min(dst_h, max(1, round(h * scale)))
        return Placement(full, (dst_w - width) // 2, (dst_h - height) // 2, width, height)
    if fit == "cover":
        scale = max(dst_w / w, dst_h / h)
        crop_w, crop_h = dst_w / scale, dst_h / scale
        left, top = (w - crop_w) / 2, (h - crop_h) / 2
        return Placement((left, top, left + crop_w, top + crop_h), 0, 0, dst_w, dst_h)
    raise SpecError(f"fit must be one of {', '.join(FITS)}; got {fit!r}", field="fit", value=fit)


def _check_size(name: str, size: Size) -> None:
    if len(size) != 2 or not all(isinstance(v, numbers.Integral) and v >= 1 for v in size):
        raise ValueError(f"{name} size must be two positive integers (width, height), got {size!r}")
