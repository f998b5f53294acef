"""engine.schedule and engine.plan: the paper's angle vector and frame order (steps 3-6)."""

from __future__ import annotations

import numpy as np
import pytest

from engine.plan import FrameStep, frame_plan, repeated_ends
from engine.schedule import skew_angles
from engine.spec import OvertureSpec


def test_paper_angle_vector_for_seven_frames() -> None:
    # "the skew angle vector x contains the angles {90, 75, 60, 45, 30, 15, 0}"
    assert skew_angles(OvertureSpec(frames=7)).tolist() == [90, 75, 60, 45, 30, 15, 0]


def test_out_direction_reverses_the_vector() -> None:
    angles = skew_angles(OvertureSpec(frames=7, direction="out"))
    assert angles.tolist() == [0, 15, 30, 45, 60, 75, 90]


@pytest.mark.parametrize("frames", [2, 3, 5, 24, 97])
def test_linear_schedule_steps_by_90_over_n1_minus_1(frames) -> None:
    angles = skew_angles(OvertureSpec(frames=frames))
    assert len(angles) == frames and angles[0] == 90 and angles[-1] == 0
    np.testing.assert_allclose(np.diff(angles), -90 / (frames - 1))


@pytest.mark.parametrize("easing", ["ease-in", "ease-out", "ease-in-out"])
@pytest.mark.parametrize("direction", ["in", "out"])
def test_easing_keeps_the_end_points_and_order(easing, direction) -> None:
    angles = skew_angles(OvertureSpec(frames=9, easing=easing, direction=direction))
    start, end = (90, 0) if direction == "in" else (0, 90)
    assert (angles[0], angles[-1]) == (start, end)
    steps = np.diff(angles) * (1 if direction == "out" else -1)
    assert np.all(steps > 0)
    linear = 90 / 8
    if easing == "ease-in":  # slow start, fast end
        assert steps[0] < linear < steps[-1]
    elif easing == "ease-out":
        assert steps[0] > linear > steps[-1]
    else:
        assert steps[0] < linear and steps[-1] < linear and steps[3] > linear


def test_explicit_angles_replace_the_schedule() -> None:
    spec = OvertureSpec(angles=(10, 80, 45), direction="out", easing="ease-in")
    assert skew_angles(spec).tolist() == [10, 80, 45]
    assert [s.angle for s in frame_plan(spec) if s.kind == "skew"] == [10, 80, 45]


def test_paper_movie_1() -> None:
    # N1 = 7, N2 = 3: 10 frames, the 3rd (index 2) at 60 degrees, hold at the end
    spec = OvertureSpec(frames=7, hold=3)
    plan = frame_plan(spec)
    assert len(plan) == spec.total_frames == 10
    assert plan[2] == FrameStep(index=2, kind="skew", angle=60.0)
    assert [s.kind for s in plan] == ["skew"] * 7 + ["hold"] * 3


def test_paper_movie_2() -> None:
    # 3 background frames + 7 skew + 3 still: 13 frames, the 6th (index 5) at 60 degrees
    spec = OvertureSpec(frames=7, hold=3, lead=3)
    plan = frame_plan(spec)
    assert len(plan) == spec.total_frames == 13
    assert plan[5].kind == "skew" and plan[5].angle == 60.0
    assert [s.kind for s in plan] == ["lead"] * 3 + ["skew"] * 7 + ["hold"] * 3
    assert [s.index for s in plan] == list(range(13))


def test_out_puts_the_hold_first_and_the_lead_last() -> None:
    plan = frame_plan(OvertureSpec(frames=4, hold=2, lead=1, direction="out"))
    assert [(s.kind, s.angle) for s in plan] == [
        ("hold", None),
        ("hold", None),
        ("skew", 0.0),
        ("skew", 30.0),
        ("skew", 60.0),
        ("skew", 90.0),
        ("lead", None),
    ]


def test_no_hold_no_lead() -> None:
    plan = frame_plan(OvertureSpec(frames=2, hold=0))
    assert [(s.kind, s.angle) for s in plan] == [("skew", 90.0), ("skew", 0.0)]


@pytest.mark.parametrize(
    ("spec", "ends"),
    [
        (OvertureSpec(frames=7, hold=3, lead=3), (2, 3)),  # movie 2: lead run; 0 degrees + hold
        (OvertureSpec(frames=7, hold=3), (0, 3)),  # movie 1 starts with the 90-degree frame
        (OvertureSpec(frames=7, hold=3, lead=2, direction="out"), (3, 1)),
        (OvertureSpec(frames=7, hold=0), (0, 0)),
        (OvertureSpec(angles=(0.0, 0.0), hold=2), (3, 0)),  # one still throughout
        (OvertureSpec(angles=(90.0, 90.0), hold=0), (0, 0)),  # skew frames are each their own
    ],
)
def test_repeated_ends_count_the_frames_that_show_the_same_still(spec, ends) -> None:
    assert repeated_ends(spec) == ends
