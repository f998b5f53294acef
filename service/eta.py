"""A running job's time left, from the work its frames still need rather than their count.

Frames of an overture do not cost alike (measured with ``bench/eta.py``): the encoder repeats
the lead and hold frames itself after the last frame is sent, at a small fraction of a new
frame's cost for most formats (H.264 and GIF encode a still almost for free, VP9 does not);
and a skew frame near 90 degrees shows mostly background, which every encoder compresses
faster than the whole picture at 0 degrees. Counting frames (the rate so far times the frames
left) therefore misjudged by about two: fast early frames and nearly free holds.

So each frame of the plan (:func:`engine.plan.frame_plan`) gets a weight: a skew frame
``base + (1 - base) * shown`` with ``shown`` the share of the picture in the frame
at its angle (a sheared 4:3 picture, :func:`shown_share`) and ``base`` the format's
:data:`SKEW_BASE`, a repeated frame its format's
:data:`REPEAT_WEIGHT`. The time per unit of weight is measured over the frames done
(``frames_done`` is the encoder's own count: :attr:`engine.media.FrameWriter.on_encoded`),
and the time left is that rate times the weight still to go.
"""

from __future__ import annotations

import functools
import json
import math
from typing import Any

from engine.errors import EngineError
from engine.plan import frame_plan, repeated_ends
from engine.spec import OvertureSpec

#: A repeated (lead / hold) frame's cost as a share of a whole new frame's, per format.
REPEAT_WEIGHT: dict[str, float] = {
    "mp4": 0.07,
    "webm": 0.75,
    "gif": 0.03,
    "avi": 1.0,  # uncompressed: every frame's bytes are written, a repeat's too
    "zip": 0.02,
    "frames": 0.02,
}
#: A format not measured yet is taken as in between.
DEFAULT_REPEAT_WEIGHT = 0.3
#: The share of a skew frame's cost that does not depend on how much of the picture shows
#: (GIF's palette and PNG's deflate work grow with the picture shown; AVI writes every
#: frame's bytes alike).
SKEW_BASE: dict[str, float] = {"gif": 0.25, "avi": 1.0, "zip": 0.1, "frames": 0.1}
DEFAULT_SKEW_BASE = 0.35
#: The picture's width over its height assumed by :func:`shown_share`.
ASPECT = 4 / 3


def shown_share(angle: float, axis: str) -> float:
    """The share of the picture inside the frame when skewed by ``angle`` degrees: with the
    vertical skew, column n moves down by ``n tan(angle)``, so it shows ``1 - (n / M) tan``
    of its height (0 once past the bottom); the horizontal skew is the transposed case."""
    tan = math.tan(math.radians(angle))
    if tan <= 0:
        return 1.0
    ratio = ASPECT if axis == "vertical" else 1 / ASPECT  # columns per row, along the shift
    # mean over x = n / N in 0..1 of max(0, 1 - ratio * tan * x)
    slope = ratio * tan
    return 1 - slope / 2 if slope <= 1 else 1 / (2 * slope)


@functools.lru_cache(maxsize=256)
def _weights(spec_json: str) -> tuple[float, ...]:
    data = json.loads(spec_json)
    spec = OvertureSpec.from_mapping(
        {
            k: data.get(k)
            for k in ("axis", "direction", "frames", "hold", "lead", "angles", "easing")
        }
    )
    fmt = str(data.get("format"))
    repeat = REPEAT_WEIGHT.get(fmt, DEFAULT_REPEAT_WEIGHT)
    base = SKEW_BASE.get(fmt, DEFAULT_SKEW_BASE)
    plan = frame_plan(spec)
    first, last = repeated_ends(spec)
    weights = []
    for k, step in enumerate(plan):
        if 1 <= k <= first or k >= len(plan) - last:
            weights.append(repeat)
        elif step.kind == "lead":  # sent once: the background alone
            weights.append(base)
        elif step.kind == "hold":  # sent once: the whole picture
            weights.append(1.0)
        else:
            weights.append(base + (1 - base) * shown_share(step.angle or 0.0, spec.axis))
    return tuple(weights)


def frame_weights(spec: dict[str, Any]) -> tuple[float, ...]:
    """The cost of each frame of a job's spec (its stored mapping), in showing order."""
    return _weights(json.dumps(spec, sort_keys=True))


def seconds_left(
    spec: dict[str, Any], frames_done: int, frames_total: int, elapsed: float
) -> float | None:
    """Seconds left of a render that took ``elapsed`` seconds for ``frames_done`` frames;
    None when nothing is done yet (no rate to go by)."""
    if frames_done <= 0 or elapsed <= 0:
        return None
    try:
        weights = frame_weights(spec)
    except (EngineError, ValueError, TypeError):  # another shape (a sequence): count frames
        weights = ()
    if len(weights) != frames_total:
        weights = (1.0,) * frames_total
    done = sum(weights[:frames_done])
    left = sum(weights[frames_done:])
    return elapsed * left / done if done > 0 else None
