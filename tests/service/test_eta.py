"""The ETA of a running job (service/eta.py): each frame weighed by what it costs, the rate
measured from the render's own reports (the encoder's count: engine.media's on_encoded), the
worker's expected end stored with its heartbeat."""

from __future__ import annotations

import time
from dataclasses import replace
from itertools import accumulate

import pytest
from waiting import wait_for

from engine.output_spec import OutputSpec
from engine.pipeline import render_overture
from engine.spec import OvertureSpec
from service.eta import (
    COSTS,
    MEASURED_REPEATS,
    LearnedCosts,
    RenderClock,
    cost_key,
    costs_of,
    frame_weights,
    picture_reach,
)
from service.worker import Heartbeat, frame_aspect


def spec_of(fmt: str = "mp4", codec: str | None = None, **fields) -> dict:
    return {**OvertureSpec(**fields).to_mapping(), "format": fmt, "codec": codec}


def test_the_picture_reaches_every_column_at_0_degrees_and_none_at_90():
    assert picture_reach(0, "vertical", 4 / 3) == 1
    assert picture_reach(90, "vertical", 4 / 3) < 1e-9
    reach = [picture_reach(a, "vertical", 16 / 9) for a in range(0, 91, 5)]
    assert reach == sorted(reach, reverse=True)
    # tan 45 = 1: column n moves down by n; a 4:3 frame's columns past 3/4 of its width
    # move down by more than its height, and show none of the picture.
    assert picture_reach(45, "vertical", 4 / 3) == pytest.approx(3 / 4)
    # The horizontal skew moves rows by m tan: the picture reaches every row of 4:3 at 45.
    assert picture_reach(45, "horizontal", 4 / 3) == 1


@pytest.mark.parametrize("key", sorted(COSTS))
def test_repeated_lead_and_hold_frames_weigh_their_formats_share(key):
    fmt, _, codec = key.partition("/")
    spec = spec_of(fmt, codec or None, lead=3, frames=7, hold=3)
    weights = frame_weights(spec)
    assert len(weights) == 13
    # Frames 1, 2 repeat the lead's frame 0; the 3 hold frames repeat the skew frame at 0.
    for k in (1, 2, 10, 11, 12):
        assert weights[k] == COSTS[key].repeat
    assert weights[0] == COSTS[key].base  # the lead: the background alone
    skew = weights[3:10]
    assert skew == tuple(sorted(skew))  # 90 degrees (the background alone) costs least
    assert skew[-1] == 1.0
    assert COSTS[key].base == 1 or skew[0] < skew[-1]


def test_over_a_background_image_every_new_frame_costs_alike():
    weights = frame_weights(spec_of("webm", frames=7, hold=3), background=True)
    assert weights[:7] == (1.0,) * 7 and weights[7:] == (COSTS["webm"].repeat,) * 3


def test_a_sequence_weighs_each_steps_plan_and_its_later_steps_show_a_picture():
    weights = frame_weights(spec_of("mp4", frames=6, hold=2), images=3)
    assert len(weights) == OvertureSpec(frames=6, hold=2).sequence_frames(3) == 24
    # Step 0 over the flat background; steps 1 and 2 over the image before them.
    assert weights[0] == COSTS["mp4"].base
    assert weights[8:22] == (1.0,) * 14
    assert weights[22:] == (COSTS["mp4"].repeat,) * 2  # the last step's hold


def test_out_holds_first_then_skews_away():
    weights = frame_weights(spec_of("mp4", direction="out", frames=5, hold=2))
    # The first hold frame is sent; the second and the skew frame at 0 degrees repeat it.
    assert weights[0] == 1.0 and weights[1:3] == (COSTS["mp4"].repeat,) * 2
    assert list(weights[3:]) == sorted(weights[3:], reverse=True)


def test_an_unmeasured_codec_takes_its_formats_costs_and_an_unknown_format_the_default():
    assert costs_of(spec_of("mp4", "hevc")) is COSTS["mp4/hevc"]
    assert costs_of(spec_of("webm", "vp9")) is COSTS["webm"]
    assert costs_of({"format": "nope"}).repeat > 0


def simulate(weights, *, start, rate, finish, reports=None):
    """A render that takes ``start`` seconds before its first frame, then ``rate`` seconds a
    unit of weight, then ``finish`` seconds: the times at which each frame is done."""
    at, times = start, []
    for w in weights:
        at += rate * w
        times.append(at)
    return times, at + finish


@pytest.mark.parametrize("key", ["mp4", "webm", "gif", "avi", "zip", "mov", "webp"])
def test_a_render_that_costs_what_the_weights_say_gets_the_exact_eta(key):
    """Frames that take exactly their weight: from the second report on, the ETA is the true
    time left; the start (4 s) is not taken for frame work, where the frame count and the
    rate from the attempt's start are off."""
    spec = spec_of(key, frames=24, hold=12, lead=2)
    weights = frame_weights(spec)
    total = len(weights)
    rate = 0.1
    finish = COSTS[key].finish * rate
    times, end = simulate(weights, start=4.0, rate=rate, finish=finish)
    clock = RenderClock.for_job(spec, total, 0.0)
    for done in range(1, total):
        clock.report(done, times[done - 1])
        if done >= total // 4:
            assert clock.seconds_left() == pytest.approx(end - times[done - 1])
            assert clock.ends_at() == pytest.approx(end)
    half = total // 2
    by_count = (total - half) * times[half - 1] / half
    assert abs(by_count - (end - times[half - 1])) > 0.15 * (end - times[half - 1])


def test_repeats_that_cost_otherwise_than_assumed_are_measured_once_they_run():
    spec = spec_of("mp4", frames=40, hold=600)
    weights = list(frame_weights(spec))
    dearer = 3 * COSTS["mp4"].repeat
    true = [w if w != COSTS["mp4"].repeat else dearer for w in weights]  # the hold 3x dearer
    times, end = simulate(true, start=1.0, rate=0.01, finish=COSTS["mp4"].finish * 0.01)
    clock = RenderClock.for_job(spec, len(weights), 0.0)
    measured = 0
    for done in range(1, len(weights)):
        clock.report(done, times[done - 1])
        left = end - times[done - 1]
        since = times[done - 1] - times[clock.repeats_from]
        if done > clock.repeats_from + MEASURED_REPEATS[1] and since >= MEASURED_REPEATS[0]:
            assert clock.seconds_left() == pytest.approx(left, rel=0.02)
            measured += 1
    assert clock.repeats_from == 40 and measured > 300


def _render_of(spec, clock, world, *, rate):
    """Feed ``clock`` a render of ``spec`` whose frames cost what ``world`` (FrameCosts)
    says, ``rate`` seconds a unit of weight; returns the reports' ETA errors (as shares of
    the true time left) from a quarter of the frames on, and the end."""
    true = frame_weights(spec, costs=world)
    times, end = simulate(true, start=1.0, rate=rate, finish=world.finish * rate)
    errors = []
    for done in range(1, len(true)):
        clock.report(done, times[done - 1])
        if done >= len(true) // 4:
            errors.append(
                abs(clock.seconds_left() - (end - times[done - 1])) / (end - times[done - 1])
            )
    return errors, end


def test_a_worker_learns_what_its_machines_frames_cost_from_its_own_renders():
    """The costs in COSTS are the machine's they were fitted on: here the background alone
    costs 0.4 of a whole frame (not 0.15), the picture's reach counts a quarter (not three),
    a hold's repeat costs twice as much and the close takes three times as long. The first
    render's ETA is off; the next render of the format takes what the first measured and is
    right from a quarter on, at its own rate."""
    spec = spec_of("webp", frames=400, hold=200, lead=4)
    fitted = COSTS["webp"]
    world = replace(
        fitted, base=0.4, reach=0.25, repeat=2 * fitted.repeat, finish=3 * fitted.finish + 4
    )
    learned = LearnedCosts()
    assert learned.costs_of(spec) is fitted
    first = RenderClock.for_job(spec, 604, 0.0, costs=learned.costs_of(spec))
    errors, end = _render_of(spec, first, world, rate=0.05)
    assert max(errors) > 0.15
    learned.learn(spec, first, end)
    costs = learned.costs_of(spec)
    assert (costs.base, costs.reach) == (world.base, world.reach)
    assert costs.repeat == pytest.approx(world.repeat, rel=0.05)
    assert costs.finish == pytest.approx(world.finish, rel=0.05)
    assert (costs.ahead, costs.drain) == (fitted.ahead, fitted.drain)  # the encoder's queue
    second = RenderClock.for_job(spec, 604, 0.0, costs=costs)
    errors, _ = _render_of(spec, second, world, rate=0.08)  # a slower render: rates are its own
    assert max(errors) < 0.02
    # A render with no hold measures its new frames, and no repeat or close.
    still = spec_of("webp", frames=400, hold=0)
    clock = RenderClock.for_job(still, 400, 0.0, costs=fitted)
    _, end = _render_of(still, clock, replace(world, base=0.6), rate=0.05)
    learned.learn(still, clock, end)
    both = learned.costs_of(spec)
    assert both.base == pytest.approx(0.5)  # the median of the two renders'
    assert (both.reach, both.repeat, both.finish) == (costs.reach, costs.repeat, costs.finish)
    # A render too short to measure (its start outweighs its frames) teaches nothing.
    short = spec_of("webp", frames=40, hold=20)
    clock = RenderClock.for_job(short, 60, 0.0, costs=fitted)
    _, end = _render_of(short, clock, replace(world, base=1.0), rate=0.05)
    learned.learn(short, clock, end)
    assert learned.costs_of(spec).base == both.base
    # Each format (with its codec and preset) learns on its own.
    assert learned.costs_of(spec_of("mp4")) is COSTS["mp4"]
    assert cost_key(spec_of("mp4", "h264")) == cost_key(spec_of("mp4")) == "mp4"
    assert cost_key({**spec_of("mp4", "hevc"), "preset": "slow"}) == "mp4/hevc@slow"


def test_a_keyframe_in_a_long_hold_does_not_throw_the_eta():
    """An encoder makes a keyframe every so many frames (x265 every 250, VP9 every 128), which
    in a hold of repeats costs as much as many of them (here 19): measured over a short window
    just after one, the repeats looked dearer (hevc: +48% at frame 1250 of the issue's 1510,
    over the last 0.3 s; here 20% off). Over the latest half of the repeats, and at least a
    second of them, the ETA stays within 15%."""
    spec = spec_of("mp4", frames=200, hold=1500)
    weights = list(frame_weights(spec))
    clock = RenderClock.for_job(spec, len(weights), 0.0)
    held = clock.repeats_from
    true = [w + (3.0 if k > held and (k - held) % 250 == 0 else 0) for k, w in enumerate(weights)]
    times, end = simulate(true, start=1.0, rate=0.02, finish=COSTS["mp4"].finish * 0.02)
    worst = 0.0
    for done in range(1, len(weights)):
        clock.report(done, times[done - 1])
        left = end - times[done - 1]
        if done > held + 250 and left >= 1.0:
            worst = max(worst, abs(clock.seconds_left() / left - 1))
    assert 0 < worst <= 0.15


def test_a_hold_repeated_faster_than_ffmpegs_period_is_measured_by_its_frames():
    """A writer that reports each frame (PNG, AVI) may make 500 repeats in 0.25 s: they are
    measured once the latest half of them is 24 reports, not after ffmpeg's 0.1 s period (at
    three quarters of the issue's 1510 frames, 0.3 s before the end, the ETA said 0.05 s)."""
    spec = spec_of("zip", frames=1000, hold=500)
    weights = list(frame_weights(spec))
    clock = RenderClock.for_job(spec, len(weights), 0.0)
    held = clock.repeats_from
    true = [w if k < held else 0.015 for k, w in enumerate(weights)]  # repeats: 0.5 ms
    times, end = simulate(true, start=0.1, rate=0.033, finish=COSTS["zip"].finish * 0.033)
    for done in range(1, len(weights)):
        clock.report(done, times[done - 1])
        if done > held + 2 * 24:
            assert clock.seconds_left() == pytest.approx(end - times[done - 1], rel=0.02)


def test_a_burst_of_repeats_as_a_writer_drains_its_queue_is_not_taken_for_their_rate():
    """AVI's first twenty repeats of the issue's 1510-frame job came four times faster than
    the rest (its writer draining its queue): measured from the first, the ETA said 0.96 s
    with 2.05 s left. Measured on the latest half of them it is within 15% from 60 on."""
    spec = spec_of("avi", frames=1000, hold=500)
    weights = list(frame_weights(spec))
    clock = RenderClock.for_job(spec, len(weights), 0.0)
    held = clock.repeats_from
    # the repeats cost what the weights say, the first twenty a quarter of it
    repeat = COSTS["avi"].repeat
    true = [
        w if k < held else repeat / 4 if k < held + 20 else repeat for k, w in enumerate(weights)
    ]
    times, end = simulate(true, start=0.1, rate=0.01, finish=COSTS["avi"].finish * 0.01)
    worst = 0.0
    for done in range(1, len(weights)):
        clock.report(done, times[done - 1])
        if done >= held + 60:
            worst = max(worst, abs(clock.seconds_left() / (end - times[done - 1]) - 1))
    assert worst <= 0.15


def test_nothing_reported_has_no_eta_and_a_plan_that_does_not_fit_counts_frames():
    clock = RenderClock.for_job(spec_of(), 36, 0.0)
    assert clock.seconds_left() is None and clock.ends_at() is None
    clock.report(0, 1.0)  # nothing done yet
    assert clock.seconds_left() is None
    counted = RenderClock.for_job({"steps": "nope"}, 10, 0.0)
    counted.report(2, 3.0)
    counted.report(5, 6.0)  # 1 s a frame since the first report; the start is not counted
    assert counted.seconds_left() == pytest.approx(5.0 + counted.finish)


def test_the_frames_aspect_comes_from_the_inputs_and_the_spec(foreground, background, tmp_path):
    assert frame_aspect(OvertureSpec(), foreground, None) == pytest.approx(64 / 48)
    assert frame_aspect(OvertureSpec(width=90, height=30), foreground, None) == 3
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"not an image")
    assert frame_aspect(OvertureSpec(), broken, None) == pytest.approx(4 / 3)


def test_the_workers_heartbeat_writes_the_end_its_clock_expects(store, settings):
    spec = spec_of("mp4", frames=8, hold=2)
    job = store.create(spec, {"foreground": "x.png"}, frames_total=10, max_attempts=1)[0]
    assert store.claim(job.id, "w1", 60) is not None
    heartbeat = Heartbeat(store, job.id, "w1", settings)
    heartbeat.clock = RenderClock.for_job(spec, 10, time.monotonic() - 3)
    heartbeat.progress(2, 10)
    heartbeat.progress(5, 10)
    left = heartbeat.clock.seconds_left()
    assert left is not None and left > 0
    expected = time.time() + left
    heartbeat.start()
    try:
        row = wait_for(
            lambda: (r := store.get(job.id)) is not None and r.frames_done == 5 and r,
            timeout=10,
            what="the heartbeat's progress",
        )
    finally:
        heartbeat.stop()
    assert row.eta_at == pytest.approx(expected, abs=0.5)


@pytest.mark.parametrize("fmt", ["mp4", "webm", "gif", "webp"])
def test_the_progress_of_an_ffmpeg_render_is_the_encoders_count(tmp_path, foreground, fmt):
    """ffmpeg repeats the hold after the last frame is sent: progress counts what it encoded,
    so it does not reach the total while the hold is still being encoded. libwebp_anim hands
    over its packets only at the end: WebP's progress is the frames that entered the encoder
    (ffmpeg's -stats_enc_pre), the hold's too."""
    reports: list[int] = []
    spec = OvertureSpec(frames=6, hold=30, width=64, height=48, fps=24)
    if fmt == "webp":  # frames big enough to take the encoder a while
        spec = spec.replace(hold=60, width=480, height=360)
    result = render_overture(
        foreground,
        tmp_path / f"out.{fmt}",
        spec,
        OutputSpec(format=fmt),
        on_progress=lambda done, total: reports.append(done),
    )
    total = spec.total_frames
    assert result.frames == total
    assert reports[-1] == total
    assert reports == sorted(reports)
    if fmt == "webp":  # the frames that entered it, the hold's among them: on through the hold
        assert any(6 < done < total for done in reports)
    else:  # the encoder's count, not one report per frame written
        assert len(reports) < 36


def test_frames_that_weigh_nothing_give_no_rate_until_some_work_is_done():
    """A defect: a format whose background-only frames weighed 0 divided by the rounding
    error of their sum (an ETA of 10**16 seconds)."""
    clock = RenderClock(4, 0.0, weights=(0.1 + 0.2 - 0.3, 0.0, 1.0, 1.0), finish=0.0)
    clock.report(1, 1.0)
    clock.report(2, 2.0)
    assert clock.seconds_left() is None
    clock.report(3, 3.0)
    assert clock.seconds_left() == pytest.approx(2.0)  # 2 s a unit since the first report


def test_one_report_measures_from_the_first_frame_handed_over_not_from_the_start():
    """Decoding the inputs and starting the encoder (2 s here) are not frame work: a defect
    took them for it while there was one report (an ETA three times too long)."""
    clock = RenderClock(10, 0.0, finish=0.0)
    clock.sent(1, 2.0)
    clock.report(2, 3.0)
    assert clock.seconds_left() == pytest.approx(8 * (3.0 - 2.0) / 2)
    without = RenderClock(10, 0.0, finish=0.0)  # nothing handed over told: from the start
    without.report(2, 3.0)
    assert without.seconds_left() == pytest.approx(8 * 3.0 / 2)


def test_frames_handed_over_and_not_counted_yet_are_partly_done():
    """The encoder's count lags the frames it has (AV1's by some seventy): those are
    ``ahead`` done, so the rate is of the work really done between two reports."""
    clock = RenderClock(10, 0.0, finish=0.0, ahead=0.5)
    clock.sent(1, 0.0)
    clock.report(1, 1.0)
    clock.sent(5, 2.0)
    clock.report(3, 3.0)  # 3 counted and 2 more handed over: 3 + 0.5 * 2 = 4 units done
    assert clock.seconds_left() == pytest.approx((10 - 4) * (3.0 - 1.0) / (4 - 1))
    assert RenderClock.for_job(spec_of("mp4"), 36, 0.0).ahead == COSTS["mp4"].ahead


def test_the_encoders_queue_refills_with_the_holds_repeats_once_every_frame_is_handed_over():
    """AV1 counts a frame some seventy frames after it is handed over, and is ``ahead`` done
    with it by then. Once the last new frame is handed over, ffmpeg's repeats of the hold
    (``tpad``) fill the queue as fast as the encoder takes them, so its last seventy are as
    far done when they are counted, and counted faster (no new frame to look ahead at): a
    defect took them for work still to do (+40% to +60% in the hold's last second of the
    issue's 1510-frame job). Here an encoder that does exactly that gets the exact ETA at
    every report from a quarter on."""
    spec = spec_of("mp4", "av1", frames=400, hold=300)
    weights = frame_weights(spec)
    total, queue, ahead, rate = len(weights), 70, 0.75, 0.01
    held = RenderClock.for_job(spec, total, 0.0).repeats_from
    clock = RenderClock(total, 0.0, weights=weights, finish=0.0, repeats_from=held, ahead=ahead)
    # Counting frame k finishes it, (1 - ahead) of its cost, after the encoder's look at
    # the frame ``queue`` behind, ahead of it.
    times, at = [], 0.5
    for k, w in enumerate(weights):
        later = weights[k + queue] if k + queue < total else 0.0
        at += rate * ((1 - ahead) * w + ahead * later)
        times.append(at)
    end = at
    clock.sent(queue, 0.0)
    for done in range(1, total):
        clock.sent(min(done + queue, held), times[done - 1])
        clock.report(done, times[done - 1])
        if done >= total // 4 and clock.repeats_window() is not None or done == held:
            assert clock.seconds_left() == pytest.approx(end - times[done - 1], rel=1e-6)
    assert clock.repeats_window() is not None


def test_an_encoder_whose_queue_drains_no_faster_than_it_fills_gets_the_holds_end_right():
    """x265 counts a frame some forty frames after it is handed over, but its frame threads
    do the work in turn: the last frames of the hold come as slowly as the rest. A defect
    counted the queue's repeats ``ahead`` done as AV1's (its lookahead has done most of
    their work), and the ETA fell 30% short in the hold's last two seconds of the issue's
    job; ``drain`` (the share of a queued repeat done) is HEVC's own. Here an encoder that
    does just that gets the exact ETA at every report once the hold's rate is measured."""
    spec = spec_of("mp4", "hevc", frames=400, hold=300)
    weights = frame_weights(spec)
    total, queue, rate = len(weights), 40, 0.01
    held = RenderClock.for_job(spec, total, 0.0).repeats_from
    # Frame k is counted once the frames up to it are done, ``queue`` frames behind those
    # handed over.
    times = [0.5 + rate * done for done in accumulate(weights)]
    end = times[-1]

    def clock_with(drain: float | None) -> list[float]:
        clock = RenderClock(
            total, 0.0, weights=weights, finish=0.0, repeats_from=held, ahead=0.5, drain=drain
        )
        clock.sent(queue, 0.0)
        errors = []
        for done in range(1, total):
            clock.sent(min(done + queue, held), times[done - 1])
            clock.report(done, times[done - 1])
            if clock.repeats_window() is not None:
                errors.append(clock.seconds_left() - (end - times[done - 1]))
        return errors

    measured = clock_with(drain=0.0)
    assert len(measured) > total // 4
    assert measured == pytest.approx([0.0] * len(measured), abs=1e-6)
    assert min(clock_with(drain=None)) < -0.4 * queue * rate * weights[-1]  # ahead: short
    assert RenderClock.for_job(spec, total, 0.0).drain == COSTS["mp4/hevc"].drain


def test_the_progress_of_a_png_render_is_the_frames_written(tmp_path, make_image):
    """A defect: the progress of PNG frames counted the frames queued for the writer's
    thread, ahead of the files written (the hold's first frames then seemed to take the
    time of the skew frames still being written)."""
    folder = tmp_path / "frames"
    behind: list[tuple[int, int]] = []

    def on_progress(done: int, total: int) -> None:
        written = len(list(folder.glob("frame_*.png"))) if folder.exists() else 0
        if done > written:
            behind.append((done, written))

    render_overture(
        make_image("big.png", width=640, height=480),
        folder,
        OvertureSpec(frames=12, hold=4),
        OutputSpec(format="frames"),
        on_progress=on_progress,
    )
    assert len(list(folder.glob("frame_*.png"))) == 16
    assert behind == []
