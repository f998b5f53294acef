"""The frame plan: steps 4-6 of the paper's overture algorithm.

Step 4 renders one frame per skew angle, step 5 repeats the still full image N2 times
("hold"), step 6 places the segments in order. "If the skewing results squeezed frame to full
frame, the still image repetition must be at the end of the skewing otherwise at the
beginning": so for ``in`` the order is lead, skew, hold and for ``out`` hold, skew, lead.
``lead`` frames show the background alone (the paper's movie 2 repeats it 3 times).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

from engine.schedule import skew_angles
from engine.spec import OvertureSpec

StepKind = Literal["lead", "skew", "hold"]


@dataclass(frozen=True)
class FrameStep:
    """One frame of the movie.

    Attributes
    ----------
    index : int
        Position in the movie, from 0.
    kind : {'lead', 'skew', 'hold'}
        Background alone, a skewed frame, or the still full image.
    angle : float or None
        The skew angle in degrees for ``skew`` frames, else None.
    """

    index: int
    kind: StepKind
    angle: float | None = None


def frame_plan(spec: OvertureSpec) -> list[FrameStep]:
    """The movie's frames in order (paper steps 4-6).

    Examples
    --------
    Paper movie 1: N1 = 7, N2 = 3, so 10 frames, the 3rd at 60 degrees.

    >>> plan = frame_plan(OvertureSpec(frames=7, hold=3))
    >>> len(plan), plan[2].angle
    (10, 60.0)
    """
    skew: list[tuple[StepKind, float | None]] = [("skew", float(a)) for a in skew_angles(spec)]
    lead: list[tuple[StepKind, float | None]] = [("lead", None)] * spec.lead
    hold: list[tuple[StepKind, float | None]] = [("hold", None)] * spec.hold
    order = lead + skew + hold if spec.direction == "in" else hold + skew + lead
    return [FrameStep(index=i, kind=kind, angle=angle) for i, (kind, angle) in enumerate(order)]


def still_of(step: FrameStep) -> StepKind | None:
    """The still image a step shows, or None for a skew frame of its own.

    Lead steps show the background alone and hold steps the full image; a skew step at 0
    degrees is the full image too (T is the identity there). Steps with the same still are
    one frame, rendered once (:func:`engine.frames.iter_frames`).
    """
    if step.kind == "skew":
        return "hold" if step.angle == 0.0 else None
    return step.kind


def repeated_ends(spec: OvertureSpec) -> tuple[int, int]:
    """``(first, last)``: the movie's frames ``1..first`` repeat frame 0 and its last ``last``
    frames repeat the one before them, being the same still (:func:`still_of`).

    Examples
    --------
    Paper movie 2 (lead 3, N1 = 7, N2 = 3): the lead's first frame is repeated twice; the
    last skew frame (0 degrees) is the full image, repeated by the three hold frames.

    >>> repeated_ends(OvertureSpec(lead=3, frames=7, hold=3))
    (2, 3)
    """
    stills = [still_of(step) for step in frame_plan(spec)]

    def run(sequence: list[StepKind | None]) -> int:
        length = 0
        while length + 1 < len(sequence) and sequence[0] and sequence[length + 1] == sequence[0]:
            length += 1
        return length

    first = run(stills)
    last = 0 if first == len(stills) - 1 else run(stills[::-1])
    return first, last
