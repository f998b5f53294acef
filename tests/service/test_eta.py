"""The ETA of a running job (service/eta.py): each frame weighed by what it costs to encode,
the encoder's own count as the progress (engine.media's on_encoded)."""

from __future__ import annotations

import math

import pytest

from engine.output_spec import OutputSpec
from engine.pipeline import render_overture
from engine.spec import OvertureSpec
from service.eta import REPEAT_WEIGHT, frame_weights, seconds_left, shown_share


def spec_of(fmt: str = "mp4", **fields) -> dict:
    return {**OvertureSpec(**fields).to_mapping(), "format": fmt}


def test_the_picture_shown_goes_from_all_at_0_degrees_to_none_at_90():
    assert shown_share(0, "vertical") == 1
    assert shown_share(90, "vertical") < 1e-9
    shares = [shown_share(a, "vertical") for a in range(0, 91, 5)]
    assert shares == sorted(shares, reverse=True)
    # tan 45 = 1; 4:3, columns 4/3 of the height down at the far edge: 1 / (2 * 4/3) shows.
    assert shown_share(45, "vertical") == pytest.approx(3 / 8)


@pytest.mark.parametrize("fmt", sorted(REPEAT_WEIGHT))
def test_repeated_lead_and_hold_frames_weigh_their_formats_share(fmt):
    weights = frame_weights(spec_of(fmt, lead=3, frames=7, hold=3))
    assert len(weights) == 13
    # Frames 1, 2 repeat the lead's frame 0; the 3 hold frames repeat the skew frame at 0.
    for k in (1, 2, 10, 11, 12):
        assert weights[k] == REPEAT_WEIGHT[fmt]
    skew = weights[3:10]
    assert skew == tuple(sorted(skew))  # 90 degrees (mostly background) costs least
    assert skew[-1] == 1.0
    assert fmt == "avi" or skew[0] < skew[-1]


def test_out_holds_first_then_skews_away():
    weights = frame_weights(spec_of("mp4", direction="out", frames=5, hold=2))
    # The first hold frame is sent; the second and the skew frame at 0 degrees repeat it.
    assert weights[0] == 1.0 and weights[1:3] == (REPEAT_WEIGHT["mp4"],) * 2
    assert list(weights[3:]) == sorted(weights[3:], reverse=True)


@pytest.mark.parametrize("fmt", ["mp4", "webm", "gif", "avi", "zip"])
def test_a_render_that_costs_what_the_weights_say_gets_the_exact_eta(fmt):
    """Frames that take exactly their weight in seconds: at every frame the ETA is the true
    time left, where the frame count alone would be off (by 2x for a long hold in mp4)."""
    spec = spec_of(fmt, frames=24, hold=12, lead=2)
    weights = frame_weights(spec)
    total = len(weights)
    for done in range(total // 4, total):
        elapsed = math.fsum(weights[:done])
        true_left = math.fsum(weights[done:])
        assert seconds_left(spec, done, total, elapsed) == pytest.approx(true_left)
    if fmt == "avi":  # every frame costs alike: the frame count is right
        assert set(weights) == {1.0}
    if fmt not in ("mp4", "gif"):  # the hold is what the frame count misjudges most
        return
    by_count = (total - total // 2) * math.fsum(weights[: total // 2]) / (total // 2)
    assert abs(by_count - math.fsum(weights[total // 2 :])) > 0.15 * math.fsum(
        weights[total // 2 :]
    )


def test_nothing_done_has_no_eta_and_another_shape_counts_frames():
    assert seconds_left(spec_of(), 0, 36, 5.0) is None
    assert seconds_left({"steps": [1, 2]}, 5, 10, 5.0) == pytest.approx(5.0)


@pytest.mark.parametrize("fmt", ["mp4", "webm", "gif"])
def test_the_progress_of_an_ffmpeg_render_is_the_encoders_count(tmp_path, foreground, fmt):
    """ffmpeg repeats the hold after the last frame is sent: progress counts what it encoded,
    so it does not reach the total while the hold is still being encoded."""
    reports: list[int] = []
    spec = OvertureSpec(frames=6, hold=30, width=64, height=48, fps=24)
    result = render_overture(
        foreground,
        tmp_path / f"out.{fmt}",
        spec,
        OutputSpec(format=fmt),
        on_progress=lambda done, total: reports.append(done),
    )
    assert result.frames == 36
    assert reports[-1] == 36
    assert reports == sorted(reports)
    # ffmpeg's count, not one report per frame written.
    assert len(reports) < 36
