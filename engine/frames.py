"""The overture's frames, one at a time: what the encoder consumes.

:func:`iter_frames` walks the frame plan (:mod:`engine.plan`) and yields finished frames, RGB
or, for a writer that takes them so (the AVI's bgr24), BGR: every step is per channel, so the
renderer swaps the inputs' channels and the background colour once and the frames come out in
that order at no cost per frame.
The hold frame (the still full image) and the lead frame (background alone) are rendered once
and the *same array* is yielded again for each repeat, so yielded arrays are read-only: a
consumer that wants to draw on a frame must copy it. Apart from those two, one frame is alive
at a time (each skew frame is a fresh array the generator does not keep).

:class:`FrameRenderer` holds what does not change between frames (the foreground in the form
the kernels read, the background rows) and renders any single angle, for the browser preview
and for tests; :func:`render_frame` is its one-shot form.

Compositing (see :mod:`engine.composite`): over ``spec.background_color`` when there is no
background image, ``out = fg * cov + color * (1 - cov)``; over an image with
``composite='mask'`` ``out = fg * a + bg * (1 - a)``, ``a = coverage * alpha``; with
``'paper-xor'`` the paper's ``r2 (x) xor(r2, r1) + r1`` on the skewed foreground filled with 0
(an RGBA foreground's alpha is ignored there: the paper's formula has none). With no
background image the composite is always the colour fill, as in the paper's first kind.
"""

from __future__ import annotations

from collections.abc import Iterator
from typing import Literal

import numpy as np

from engine import kernels
from engine.composite import (
    composite_paper_xor,
    opaque,
    over_alpha,
    over_premultiplied,
    premultiply,
    unpremultiply,
)
from engine.errors import EngineError, ImageError
from engine.kernel_constants import TAPS
from engine.plan import frame_plan, still_of
from engine.spec import EDGES_BY_AXIS, OvertureSpec

__all__ = ["CHANNEL_ORDERS", "Channels", "FrameRenderer", "iter_frames", "render_frame"]

#: The order of the colour channels in a frame (an alpha channel stays last).
Channels = Literal["rgb", "bgr"]
CHANNEL_ORDERS: tuple[Channels, ...] = ("rgb", "bgr")


def _check_image(name: str, image: object, channels: tuple[int, ...]) -> np.ndarray:
    if (
        not isinstance(image, np.ndarray)
        or image.dtype != np.uint8
        or image.ndim != 3
        or (image.shape[2] not in channels)
        or image.shape[0] < 1
        or image.shape[1] < 1
    ):
        shape = getattr(image, "shape", None)
        want = " or ".join(f"(M, N, {c})" for c in channels)
        raise ImageError(
            f"{name} must be a {want} uint8 array, got {shape}", field=name, value=shape
        )
    return np.ascontiguousarray(image)


def _in_order(image: np.ndarray, channels: Channels, *, owned: bool = False) -> np.ndarray:
    """``image`` with its colour channels in ``channels`` order: itself for ``'rgb'``, else
    red and blue swapped (alpha stays last), in place when ``owned`` (an array the renderer
    made), so that no more than one extra copy is ever alive."""
    if channels == "rgb":
        return image
    out = image if owned else image.copy()
    red = out[..., 0].copy()
    out[..., 0] = out[..., 2]
    out[..., 2] = red
    return out


class FrameRenderer:
    """Renders frames of one overture: fixed foreground, background and spec.

    Parameters
    ----------
    foreground : (M, N, 3) or (M, N, 4) uint8
        Already fitted to the output size (by the media layer).
    background : (M, N, 3) uint8 or None
        The background image, or None for ``spec.background_color``; (M, N, 4) RGBA too when
        ``spec.transparent`` (its alpha is kept).
    spec : OvertureSpec
    channels : {'rgb', 'bgr'}
        The channel order of the frames rendered (the inputs and ``spec`` are RGB).
    """

    def __init__(
        self,
        foreground: np.ndarray,
        background: np.ndarray | None,
        spec: OvertureSpec,
        *,
        channels: Channels = "rgb",
    ) -> None:
        if channels not in CHANNEL_ORDERS:
            raise EngineError(
                f"channels must be rgb or bgr, got {channels!r}", field="channels", value=channels
            )
        fg = _check_image("foreground", foreground, (3, 4))
        rows, cols = fg.shape[:2]
        self.transparent = spec.transparent
        if background is not None:
            bg = _check_image("background", background, (4, 3) if self.transparent else (3,))
            if bg.shape[:2] != (rows, cols):
                raise ImageError(
                    f"background is {bg.shape[1]}x{bg.shape[0]} but the foreground is "
                    f"{cols}x{rows}; fit both to the output size first",
                    field="background",
                    value=bg.shape,
                )
            bg = _in_order(bg, channels)
        if self.transparent:
            self._init_transparent(fg, None if background is None else bg, spec, channels)
            return
        red, green, blue = spec.fill
        self._color = (blue, green, red) if channels == "bgr" else (red, green, blue)
        self.spec = spec
        self.shape = (rows, cols, 3)
        self._vertical = spec.axis == "vertical"
        edge = spec.fixed_edge
        extent_axis = cols if self._vertical else rows
        self._fixed = 0 if edge == EDGES_BY_AXIS[spec.axis][0] else extent_axis - 1
        self._xor = background is not None and spec.composite == "paper-xor"
        if self._xor:
            src = np.ascontiguousarray(fg[..., :3])
            self._src = _in_order(src, channels, owned=not np.may_share_memory(src, fg))
            self._alpha = False
            self._bg_rows = np.zeros((1, cols * 3), dtype=np.uint8)
            self._bg_step = 0
            self._xor_bg = bg
        else:
            self._alpha = fg.shape[2] == 4
            self._src = (
                _in_order(premultiply(fg), channels, owned=True)
                if self._alpha
                else _in_order(fg, channels)
            )
            if background is None:
                row = np.tile(np.asarray(self._color, dtype=np.uint8), cols)
                self._bg_rows, self._bg_step = row.reshape(1, cols * 3), 0
            else:
                self._bg_rows, self._bg_step = bg.reshape(rows, cols * 3), 1
        self._background = None if background is None else bg
        # vertical bilinear's first pass; kept so that frames do not each allocate it
        self._scratch = (
            np.empty(self._src.size, dtype=np.uint8)
            if (self._vertical and spec.interpolation == "bilinear")
            else None
        )

    def _init_transparent(
        self, fg: np.ndarray, bg: np.ndarray | None, spec: OvertureSpec, channels: Channels
    ) -> None:
        rows, cols = fg.shape[:2]
        self.spec = spec
        self.shape = (rows, cols, 4)
        self._color = (0, 0, 0)
        self._vertical = spec.axis == "vertical"
        extent_axis = cols if self._vertical else rows
        self._fixed = 0 if spec.fixed_edge == EDGES_BY_AXIS[spec.axis][0] else extent_axis - 1
        # Every channel skewed alike over transparent black: the kernel's plain path.
        src = premultiply(fg) if fg.shape[2] == 4 else opaque(fg)
        self._src = _in_order(src, channels, owned=True)
        self._alpha = False
        self._bg_rows = np.zeros((1, cols * 4), dtype=np.uint8)
        self._bg_step = 0
        self._xor = bg is not None and spec.composite == "paper-xor"
        self._below: np.ndarray | None = None
        self._background = None
        if bg is not None:
            straight = bg if bg.shape[2] == 4 else opaque(bg)
            self._background = straight
            self._below = premultiply(straight)
        self._scratch = None

    def render(self, phi: float, *, out: np.ndarray | None = None) -> np.ndarray:
        """The frame skewed by ``phi`` degrees (0..90), composited; written into ``out``
        (a C-contiguous (M, N, 3) uint8 array) when given."""
        rows, cols, _ = self.shape
        if (
            isinstance(phi, bool)
            or not isinstance(phi, (int, float, np.number))
            or not (0 <= phi <= 90)
        ):
            raise EngineError(
                f"skew angle must be 0..90 degrees, got {phi!r}", field="angles", value=phi
            )
        if out is None:
            out = np.empty(self.shape, dtype=np.uint8)
        elif out.shape != self.shape or out.dtype != np.uint8 or not out.flags.c_contiguous:
            raise EngineError(
                f"out must be a C-contiguous {self.shape} uint8 array", field="out", value=out.shape
            )
        kernels.skew_into(
            self._src,
            self._bg_rows,
            self._bg_step,
            out,
            alpha=self._alpha,
            vertical=self._vertical,
            phi=phi,
            fixed=self._fixed,
            sign=self.spec.sign,
            taps=TAPS[self.spec.interpolation],
            scratch=self._scratch,
        )
        if self.transparent:
            return self._finish_transparent(out)
        if self._xor:
            out[...] = composite_paper_xor(out, self._xor_bg)
        return out

    def _finish_transparent(self, out: np.ndarray) -> np.ndarray:
        below = self._below
        if below is None:
            return unpremultiply(out)
        if self._xor:
            # the paper's formula on the colour (the skewed foreground filled with 0), the
            # alpha of "over"
            alpha = over_alpha(out[..., 3], below[..., 3])
            assert self._background is not None
            out[..., :3] = composite_paper_xor(out[..., :3], self._background[..., :3])
            out[..., 3] = alpha
            return out
        return unpremultiply(over_premultiplied(out, below, out))

    def hold(self) -> np.ndarray:
        """The still full image over the background (paper step 5)."""
        return self.render(0.0)

    def lead(self) -> np.ndarray:
        """The background alone."""
        if self._background is not None:
            return self._background.copy()
        if self.transparent:
            return np.zeros(self.shape, dtype=np.uint8)
        return np.broadcast_to(np.asarray(self._color, dtype=np.uint8), self.shape).copy()


def render_frame(
    foreground: np.ndarray,
    background: np.ndarray | None,
    spec: OvertureSpec,
    phi: float,
    *,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """One frame at skew angle ``phi`` degrees (the browser preview's single frame)."""
    return FrameRenderer(foreground, background, spec).render(phi, out=out)


def iter_frames(
    foreground: np.ndarray,
    background: np.ndarray | None,
    spec: OvertureSpec,
    *,
    channels: Channels = "rgb",
) -> Iterator[np.ndarray]:
    """Yield the movie's ``spec.total_frames`` frames in plan order (paper steps 4-6).

    Each frame is a read-only C-contiguous (M, N, 3) uint8 array ((M, N, 4) RGBA when
    ``spec.transparent``), its channels in
    ``channels`` order (the inputs are RGB either way). Hold and lead repeats are the same
    array object yielded again, never recomputed. Inputs are checked before the first frame
    is asked for.
    """
    renderer = FrameRenderer(foreground, background, spec, channels=channels)
    return _frames(renderer, spec)


def _frames(renderer: FrameRenderer, spec: OvertureSpec) -> Iterator[np.ndarray]:
    stills: dict[str, np.ndarray] = {}
    for step in frame_plan(spec):
        key = still_of(step)
        frame = None if key is None else stills.get(key)
        if frame is None:
            if step.kind == "skew":
                assert step.angle is not None  # a skew step always has its angle
                frame = renderer.render(step.angle)
            else:
                frame = renderer.hold() if step.kind == "hold" else renderer.lead()
            frame.flags.writeable = False
            if key is not None:
                stills[key] = frame
        yield frame
