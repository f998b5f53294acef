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
    skew = [("skew", float(a)) for a in skew_angles(spec)]
    lead = [("lead", None)] * spec.lead
    hold = [("hold", None)] * spec.hold
    order = lead + skew + hold if spec.direction == "in" else hold + skew + lead
    return [FrameStep(index=i, kind=kind, angle=angle) for i, (kind, angle) in enumerate(order)]


def frame_count(spec: OvertureSpec) -> int:
    """Number of frames in the movie: lead + skew frames + hold (paper: N1 + N2)."""
    return spec.total_frames
