"""The overture spec: every choice that decides an overture's frames.

Field names are the project's vocabulary, shared by the engine, the command line and the
HTTP API: ``axis``, ``direction``, ``frames`` (the paper's N1), ``hold`` (N2), ``lead``,
``fps``, ``interpolation``, ``composite``, ``background_color``, ``fit``, ``width``,
``height``, ``edge``, ``sign``, ``angles``, ``easing``.

The defaults are the paper's: vertical axis, image entering (angles 90 -> 0), nearest
neighbour, black background, the edge at index 0 fixed with a positive tan (m' = m + n tan phi).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields, replace
from typing import Any, Literal, TypeVar

from engine.color import RGB, TRANSPARENT, parse_background
from engine.errors import SpecError

Axis = Literal["vertical", "horizontal"]
Direction = Literal["in", "out"]
Interpolation = Literal["nearest", "bilinear", "bicubic"]
Composite = Literal["mask", "paper-xor"]
Fit = Literal["contain", "cover", "stretch"]
Edge = Literal["left", "right", "top", "bottom"]
Easing = Literal["linear", "ease-in", "ease-out", "ease-in-out"]

AXES: tuple[str, ...] = ("vertical", "horizontal")
DIRECTIONS: tuple[str, ...] = ("in", "out")
INTERPOLATIONS: tuple[str, ...] = ("nearest", "bilinear", "bicubic")
COMPOSITES: tuple[str, ...] = ("mask", "paper-xor")
FITS: tuple[str, ...] = ("contain", "cover", "stretch")
EASINGS: tuple[str, ...] = ("linear", "ease-in", "ease-out", "ease-in-out")
#: Frames per second: from one frame every 100 s to 240 a second. The floor keeps ffmpeg's
#: rational frame rate (``Fraction(fps).limit_denominator(1001)``) and a GIF's 16-bit
#: centisecond delay (at most 655.35 s) exact enough; below it a rate rounds to nothing.
FPS_RANGE: tuple[float, float] = (0.01, 240.0)
#: The longest side of an output frame, in pixels, whatever the format: H.264 (libx264) refuses
#: a side over 16384, and every size a job derives (encoder padding, thumbnails) stays bounded
#: by the frame's pixels only when no side is extreme.
MAX_SIDE = 16384
EDGES_BY_AXIS: dict[str, tuple[str, str]] = {
    # The first edge of each pair is the paper's: the line at index 0 stays fixed.
    "vertical": ("left", "right"),  # columns shift along m; column n = 0 or N-1 stays
    "horizontal": ("top", "bottom"),  # rows shift along n; row m = 0 or M-1 stays
}


#: The fields a step of a sequence may set for itself (:class:`StepSpec`); the others are the
#: sequence's, one for every step.
STEP_FIELDS: tuple[str, ...] = ("axis", "direction", "edge", "sign", "frames", "hold", "easing")


@dataclass(frozen=True)
class StepSpec:
    """One step of a sequence of overtures (image k entering over image k-1): the fields of
    :data:`STEP_FIELDS` it sets for itself; None takes the sequence's (top-level) value.
    Checked when the :class:`OvertureSpec` holding it is built."""

    axis: Axis | None = None
    direction: Direction | None = None
    edge: Edge | None = None
    sign: int | None = None
    frames: int | None = None
    hold: int | None = None
    easing: Easing | None = None

    def overrides(self) -> dict[str, Any]:
        """The fields it sets, by name."""
        return {
            f.name: getattr(self, f.name) for f in fields(self) if getattr(self, f.name) is not None
        }


@dataclass(frozen=True)
class OvertureSpec:
    """What to render. Validated on construction; invalid fields raise :class:`SpecError`.

    Parameters
    ----------
    axis : {'vertical', 'horizontal'}
        Vertical skew: m' = m + n tan(phi), n' = n. Horizontal: m' = m, n' = m tan(phi) + n.
    direction : {'in', 'out'}
        ``in``: angles 90 -> 0, the image forms (the paper's "vertically downward" example),
        hold frames after. ``out``: angles 0 -> 90, the image leaves, hold frames before.
    frames : int
        N1, the number of skew frames (at least 2).
    hold : int
        N2, repeats of the still full image (step 5 of the paper).
    lead : int
        Frames of the background alone, before the skew frames for ``in``, after them for
        ``out`` (the paper's movie 2 uses 3).
    fps : float
        Frames per second of the video (24, as the paper says), within :data:`FPS_RANGE`
        (and the output format's ``max_fps``: :func:`engine.output_spec.check_format`).
    interpolation : {'nearest', 'bilinear', 'bicubic'}
        ``nearest`` is the paper's; the others anti-alias the sheared edge by coverage.
    composite : {'mask', 'paper-xor'}
        How the skewed foreground meets an image background. ``mask``: the warp's coverage
        (times the foreground's alpha) decides. ``paper-xor``: r2 (x) xor(r2, r1) + r1.
    background_color : (r, g, b) or 'transparent'
        Fill of the uncovered region when there is no background image. ``'transparent'``
        renders RGBA frames whose alpha is the skewed foreground's coverage (times its own
        alpha), for the formats that keep alpha (:func:`engine.output_spec.check_format`);
        a background image then keeps its own alpha too.
    fit : {'contain', 'cover', 'stretch'}
        How a foreground of another size is fitted to the output frame.
    width, height : int or None
        Output size, each 1..:data:`MAX_SIDE`; by default the background image's size, else
        the foreground's.
    edge : {'left', 'right'} for vertical, {'top', 'bottom'} for horizontal, or None
        The line of the image that stays fixed; None means the paper's (left / top).
    sign : {1, -1}
        Which way the image shears: 1 is the paper's positive tan (down for vertical,
        right for horizontal), -1 the opposite.
    angles : tuple of float or None
        Explicit skew angles in degrees (each 0..90) replacing the schedule.
    easing : {'linear', 'ease-in', 'ease-out', 'ease-in-out'}
        Reshapes the schedule's spacing; ``linear`` is the paper's 90/(N1-1) step.
    steps : tuple of StepSpec or None
        For a sequence of images (each entering over the one before): step k's own axis,
        direction, edge, sign, frames, hold and easing (:class:`StepSpec`, or mappings of
        them); a step without an entry, and every field an entry leaves out, takes the values
        above. See :meth:`step_specs`.
    """

    axis: Axis = "vertical"
    direction: Direction = "in"
    frames: int = 24
    hold: int = 12
    lead: int = 0
    fps: float = 24.0
    interpolation: Interpolation = "nearest"
    composite: Composite = "mask"
    background_color: RGB | Literal["transparent"] = (0, 0, 0)
    fit: Fit = "contain"
    width: int | None = None
    height: int | None = None
    edge: Edge | None = None
    sign: int = 1
    angles: tuple[float, ...] | None = None
    easing: Easing = "linear"
    steps: tuple[StepSpec, ...] | None = None

    def __post_init__(self) -> None:
        check_choice("axis", self.axis, AXES)
        check_choice("direction", self.direction, DIRECTIONS)
        check_choice("interpolation", self.interpolation, INTERPOLATIONS)
        check_choice("composite", self.composite, COMPOSITES)
        check_choice("fit", self.fit, FITS)
        check_choice("easing", self.easing, EASINGS)
        check_integer("frames", self.frames, minimum=2)
        check_integer("hold", self.hold, minimum=0)
        check_integer("lead", self.lead, minimum=0)
        for name in ("width", "height"):
            value = getattr(self, name)
            if value is not None:
                check_integer(name, value, minimum=1, maximum=MAX_SIDE)
        if (self.width is None) != (self.height is None):
            raise SpecError(
                "width and height must be given together",
                field="width",
                value=(self.width, self.height),
            )
        if (
            isinstance(self.fps, bool)
            or not isinstance(self.fps, (int, float))
            or not (math.isfinite(self.fps) and FPS_RANGE[0] <= self.fps <= FPS_RANGE[1])
        ):
            low, high = FPS_RANGE
            raise SpecError(
                f"fps must be a number from {low:g} to {high:g}, got {self.fps!r}",
                field="fps",
                value=self.fps,
            )
        if self.sign not in (1, -1) or isinstance(self.sign, bool):
            raise SpecError(
                f"sign must be 1 or -1, got {self.sign!r}", field="sign", value=self.sign
            )
        if self.edge is not None and self.edge not in EDGES_BY_AXIS[self.axis]:
            allowed = " or ".join(EDGES_BY_AXIS[self.axis])
            raise SpecError(
                f"edge for the {self.axis} axis must be {allowed}, got {self.edge!r}",
                field="edge",
                value=self.edge,
            )
        try:
            object.__setattr__(self, "background_color", parse_background(self.background_color))
        except SpecError as exc:
            raise SpecError(exc.message, field="background_color", value=exc.value) from None
        if self.angles is not None:
            angles = tuple(self.angles) if isinstance(self.angles, (list, tuple)) else ()
            if len(angles) < 1 or not all(
                not isinstance(a, bool)
                and isinstance(a, (int, float))
                and math.isfinite(a)
                and 0 <= a <= 90
                for a in angles
            ):
                raise SpecError(
                    "angles must be a non-empty list of degrees, each 0..90",
                    field="angles",
                    value=self.angles,
                )
            object.__setattr__(self, "angles", tuple(float(a) for a in angles))

        self._check_steps()

    def _check_steps(self) -> None:
        if self.steps is None:
            return
        if not isinstance(self.steps, (list, tuple)):
            raise SpecError(
                "steps must be a list of objects, one per image of the sequence",
                field="steps",
                value=self.steps,
            )
        steps = []
        for k, step in enumerate(self.steps):
            if isinstance(step, dict):
                try:
                    step = build_from_mapping(StepSpec, step)
                except SpecError as exc:
                    allowed = ", ".join(STEP_FIELDS)
                    raise SpecError(
                        f"steps[{k}]: {exc.message} (a step may set {allowed})",
                        field="steps",
                        value=exc.value,
                    ) from None
            if not isinstance(step, StepSpec):
                raise SpecError(
                    f"steps[{k}] must be an object, got {step!r}", field="steps", value=step
                )
            steps.append(step)
        object.__setattr__(self, "steps", tuple(steps) if steps else None)
        for k in range(len(steps)):
            try:
                self.step_spec(k)
            except SpecError as exc:
                raise SpecError(
                    f"steps[{k}]: {exc.message}", field="steps", value=exc.value
                ) from None

    def step_spec(self, k: int) -> OvertureSpec:
        """The overture of step ``k`` (from 0) of a sequence: this spec with step ``k``'s own
        fields (:attr:`steps`), without steps, and with the ``lead`` only in the first step.
        A step that sets ``frames`` drops explicit ``angles``; one that changes the axis
        without an ``edge`` takes the new axis's default edge when the sequence's edge does
        not fit it."""
        overrides = self.steps[k].overrides() if self.steps and k < len(self.steps) else {}
        changes: dict[str, Any] = {"steps": None, **overrides}
        if k > 0:
            changes["lead"] = 0
        if "frames" in overrides:
            changes["angles"] = None
        axis = overrides.get("axis", self.axis)
        edges = EDGES_BY_AXIS.get(axis, ()) if isinstance(axis, str) else ()  # bad: refused below
        if "edge" not in overrides and self.edge is not None and edges and self.edge not in edges:
            changes["edge"] = None
        return replace(self, **changes)

    def step_specs(self, count: int) -> list[OvertureSpec]:
        """The overtures of a sequence of ``count`` images (:meth:`step_spec` of each);
        :class:`SpecError` on ``steps`` when it has more entries than images."""
        if self.steps is not None and len(self.steps) > count:
            raise SpecError(
                f"steps has {len(self.steps)} entries but the sequence has {count} "
                f"image{'s' if count != 1 else ''}",
                field="steps",
                value=len(self.steps),
            )
        if count == 1 and self.steps is None:
            return [self]
        return [self.step_spec(k) for k in range(count)]

    def sequence_frames(self, count: int) -> int:
        """Frames of the video of a sequence of ``count`` images: lead + the sum of each
        step's skew frames and hold (:attr:`total_frames` for one image)."""
        return sum(step.total_frames for step in self.step_specs(count))

    @property
    def transparent(self) -> bool:
        """The frames are RGBA over transparency (``background_color='transparent'``)."""
        return self.background_color == TRANSPARENT

    @property
    def fill(self) -> RGB:
        """The colour of the uncovered region as RGB: ``background_color``, or black (0, 0, 0)
        under transparency (the colour a transparent pixel carries)."""
        color = self.background_color
        return (0, 0, 0) if isinstance(color, str) else color

    @property
    def fixed_edge(self) -> str:
        """The edge that stays fixed, resolving None to the paper's (left / top)."""
        return self.edge or EDGES_BY_AXIS[self.axis][0]

    @property
    def skew_frame_count(self) -> int:
        """Number of skew frames: ``len(angles)`` if given, else N1."""
        return len(self.angles) if self.angles is not None else self.frames

    @property
    def total_frames(self) -> int:
        """lead + skew frames + hold: the paper's N1 + N2 (+ lead, 3 + 7 + 3 = 13 in movie 2)."""
        return self.lead + self.skew_frame_count + self.hold

    @classmethod
    def from_mapping(cls, data: dict[str, Any]) -> OvertureSpec:
        """Build a spec from a plain mapping (JSON, CLI); unknown keys raise SpecError, a
        None value takes the default."""
        return build_from_mapping(cls, data)

    def to_mapping(self) -> dict[str, Any]:
        """The spec as JSON-ready plain values (background_color as ``#rrggbb``)."""
        from engine.color import format_color

        out: dict[str, Any] = {}
        for f in fields(self):
            if f.name.startswith("_"):
                continue
            value = getattr(self, f.name)
            if f.name == "background_color" and not isinstance(value, str):
                value = format_color(value)
            elif f.name == "angles" and value is not None:
                value = list(value)
            elif f.name == "steps" and value is not None:
                value = [step.overrides() for step in value]
            out[f.name] = value
        return out

    def replace(self, **changes: Any) -> OvertureSpec:
        """A copy with some fields changed (validated again)."""
        return replace(self, **changes)


_Spec = TypeVar("_Spec")


def build_from_mapping(cls: type[_Spec], data: dict[str, Any]) -> _Spec:
    """``cls(**data)`` for a frozen spec dataclass, refusing unknown keys once (a
    :class:`SpecError` naming the first) and leaving out None values (the default then)."""
    known = {f.name for f in fields(cls) if not f.name.startswith("_")}  # type: ignore[arg-type]
    unknown = sorted(set(data) - known)
    if unknown:
        raise SpecError(
            f"unknown spec field(s): {', '.join(unknown)}", field=unknown[0], value=unknown
        )
    try:
        return cls(**{k: v for k, v in data.items() if v is not None})
    except TypeError as exc:  # a value of the wrong kind that comparisons choked on
        raise SpecError(str(exc)) from None


def check_choice(name: str, value: object, allowed: tuple[str, ...]) -> None:
    """Refuse ``value`` unless it is one of ``allowed`` (:class:`SpecError` on ``name``)."""
    if value not in allowed:
        raise SpecError(
            f"{name} must be one of {', '.join(allowed)}; got {value!r}", field=name, value=value
        )


def check_frame_size(size: tuple[int, int], *, field: str = "width") -> None:
    """Refuse an output frame ``(width, height)`` with a side over :data:`MAX_SIDE`."""
    if max(size) > MAX_SIDE:
        raise SpecError(
            f"the output frame of {size[0]}x{size[1]} has a side over {MAX_SIDE} pixels",
            field=field,
            value=list(size),
        )


def check_integer(name: str, value: object, *, minimum: int, maximum: int | None = None) -> None:
    """Refuse anything but an int (not a bool) from ``minimum`` to ``maximum``."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or value < minimum
        or (maximum is not None and value > maximum)
    ):
        bound = f">= {minimum}" if maximum is None else f"{minimum}..{maximum}"
        raise SpecError(
            f"{name} must be an integer {bound}, got {value!r}", field=name, value=value
        )
