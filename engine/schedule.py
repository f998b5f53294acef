"""The skew angle schedule: step 3 of the paper's overture algorithm.

"The skew angle vector x is generated which has the first element 90, decrement 90/(N1-1),
and the last element 0" (image entering, 'in'); "considering first element as 0, increment
as 90/(N1-1), and the last element as 90" gives the reverse ('out'). Easing reshapes the
spacing of the same N1 angles and keeps both end points.
"""

from __future__ import annotations

import numpy as np

from engine.errors import SpecError
from engine.spec import OvertureSpec


def ease(u: np.ndarray, easing: str) -> np.ndarray:
    """Map progress ``u`` in 0..1 to eased progress in 0..1 (0 -> 0, 1 -> 1).

    ``linear`` is the paper's; ``ease-in`` is quadratic (slow start), ``ease-out`` its mirror
    (slow end), ``ease-in-out`` the piecewise quadratic that is slow at both ends.
    """
    if easing == "linear":
        return u
    if easing == "ease-in":
        squared: np.ndarray = u * u
        return squared
    if easing == "ease-out":
        return 1.0 - (1.0 - u) ** 2
    if easing == "ease-in-out":
        return np.where(u < 0.5, 2.0 * u * u, 1.0 - 2.0 * (1.0 - u) ** 2)
    raise SpecError(f"unknown easing {easing!r}", field="easing", value=easing)


def skew_angles(spec: OvertureSpec) -> np.ndarray:
    """Skew angles in degrees, one per skew frame, in the order they are shown.

    ``direction='in'``: ``90, 90 - 90/(N1-1), ..., 0``; ``'out'``: ``0, ..., 90`` (paper,
    step 3). ``spec.angles``, when given, replaces the schedule as it is (in its own order).
    Easing is applied to the motion's progress, so ``ease-in`` starts slowly in either
    direction.

    Examples
    --------
    >>> skew_angles(OvertureSpec(frames=7)).tolist()
    [90.0, 75.0, 60.0, 45.0, 30.0, 15.0, 0.0]
    """
    if spec.angles is not None:
        return np.asarray(spec.angles, dtype=np.float64)
    n1 = spec.frames
    if spec.easing == "linear":
        # The paper's vector literally: first element, fixed decrement, last element exact.
        step = 90.0 / (n1 - 1)
        motion = np.array([90.0 - k * step for k in range(n1)])
        motion[-1] = 0.0
    else:
        u = np.arange(n1, dtype=np.float64) / (n1 - 1)
        motion = 90.0 * (1.0 - ease(u, spec.easing))
    motion = np.clip(motion, 0.0, 90.0)
    angles: np.ndarray = motion if spec.direction == "in" else 90.0 - motion
    return angles
