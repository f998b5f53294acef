"""Benchmark: how right a running job's ETA is, for every format, against the frame count.

Run: ``.venv/bin/python bench/eta.py`` (``--configs all`` for five overtures instead of one;
``--save F`` / ``--load F`` keep the recorded renders; ``--measure`` prints
:data:`service.eta.COSTS` as a worker learns them, ``--fit`` fits them to the renders)

Each format's overture of ``examples/garden.jpg`` is rendered in this process by
:func:`engine.pipeline.render_overture`, recording every progress report (the encoder's own
frame count, as the worker gets it) with its time. At the reports where a quarter, half and
three quarters of the frames are done, the ETA the service would answer (a
:class:`service.eta.RenderClock` fed those reports, as the worker feeds it) is compared with
the time the render really still took; the baseline is the estimate by frame count alone (the
rate so far times the frames left), from the same reports. Each is rendered ``--repeat`` times
(5: as many renders as a worker's learned costs are the median of,
:data:`service.eta.LEARNED_RENDERS`), one round of every format after the other, and the
median taken: on a shared machine a burst of load slows one render after its ETA was given,
which no estimate can foresee.
Printed: the error of each in per cent of the true time left (the target: within 15% from a
quarter of the frames on, or within the 0.1 s between two of ffmpeg's reports where that is
more: :func:`tolerance`); and from a quarter on (every report, not only those three), the
share of the time that ours is on target and its largest error while a second or more is left,
and at how many steps of 2.5% of the frames the median of the renders is on target (as at the
three checkpoints, at every step). All of it twice: with :data:`service.eta.COSTS` alone (each
render as a worker's first of its format), and as one worker renders them, in the order they
were rendered, each with the costs its format's renders before it measured
(:class:`service.eta.LearnedCosts`, as the worker does).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import tempfile
import time
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))  # bench/engine.py must not stand for the engine package

import numpy as np  # noqa: E402

from engine.output_spec import OutputSpec  # noqa: E402
from engine.pipeline import render_overture  # noqa: E402
from engine.plan import frame_plan, repeated_ends  # noqa: E402
from engine.spec import OvertureSpec  # noqa: E402
from service import eta  # noqa: E402

#: Every format with its default codec, and mp4's other codecs.
FORMATS = (
    "mp4", "webm", "gif", "avi", "zip", "frames", "mov", "apng", "webp", "mp4/hevc", "mp4/av1",
)  # fmt: skip
#: The overtures measured: the first by default, all with ``--configs all``.
CONFIGS: dict[str, dict[str, Any]] = {
    # the job (1510 frames): a render long enough for its ETA to matter
    "1280x720, 10 + 1000 + 500": {
        "width": 1280,
        "height": 720,
        "frames": 1000,
        "hold": 500,
        "lead": 10,
    },  # fmt: skip
    # a ten-second overture at 24 fps (rendered in 1 to 12 s, by format)
    "1280x720, 160 + 80 hold": {"width": 1280, "height": 720, "frames": 160, "hold": 80},
    "640x480, 48 + 24 hold": {"width": 640, "height": 480, "frames": 48, "hold": 24},
    "960x540 out, 120 + 60": {
        "width": 960,
        "height": 540,
        "frames": 120,
        "hold": 60,
        "direction": "out",
    },  # fmt: skip
    "960x540 horizontal, lead 24": {
        "width": 960,
        "height": 540,
        "frames": 120,
        "hold": 60,
        "lead": 24,
        "axis": "horizontal",
    },  # fmt: skip
}
DEFAULT = next(iter(CONFIGS))
SHARES = (0.25, 0.5, 0.75)
#: The points ``--fit`` weighs: every 2.5% of the frames from a quarter on, so that the costs
#: fit the whole render from a quarter on, the hold's end too, not three moments of it.
FIT_SHARES = tuple(k / 40 for k in range(10, 40))
#: How many times ``--fit`` counts a point of the benchmark's overture (the issue's job, which
#: the target is stated for) against one of the others: those decide between costs that are
#: as good on it (an AVI of 4 GB is slowed by the disk's writeback, its short ones are not).
FIT_WEIGHT = 10
#: Reports from a quarter on with less than this left are not in the "largest error" column.
MIN_LEFT = 1.0
#: The target: within 15% of the true time left, or within the period of ffmpeg's progress
#: reports (``-stats_period 0.1``, :class:`engine.media.ffmpeg.FfmpegWriter`) where that is
#: more: a report can be that late, so no estimate from the reports is finer.
TARGET, REPORT_PERIOD = 0.15, 0.1


def tolerance(true_left: float) -> float:
    """How far off an ETA may be, in seconds, when ``true_left`` seconds are left."""
    return max(TARGET * true_left, REPORT_PERIOD)


EXAMPLE = ROOT / "examples" / "garden.jpg"


@dataclass
class Run:
    """One recorded render: its progress reports ``(seconds, frames done, frames handed to
    the encoder by then)``, when the first frame was handed over, and its end."""

    config: str
    key: str  # format or format/codec
    marks: list[tuple[float, int, int]]
    end: float
    total: int
    first_sent: float | None = None

    @property
    def mapping(self) -> dict[str, Any]:
        fmt, _, codec = self.key.partition("/")
        spec = OvertureSpec(**CONFIGS[self.config])
        return {**spec.to_mapping(), "format": fmt, "codec": codec or None}

    @property
    def aspect(self) -> float:
        return CONFIGS[self.config]["width"] / CONFIGS[self.config]["height"]


def record(config: str, key: str, folder: Path) -> Run:
    """Render one format's overture into a folder of its own (as a job renders into its own:
    replacing the last render's output, gigabytes of AVI still being written back, would
    stall the close), recording its reports; the folder is removed after it is timed."""
    with tempfile.TemporaryDirectory(dir=folder) as own:
        return _record(config, key, Path(own))


def _record(config: str, key: str, folder: Path) -> Run:
    fmt, _, codec = key.partition("/")
    spec = OvertureSpec(**CONFIGS[config])
    marks: list[tuple[float, int, int]] = []
    sent = 0  # the frames handed to the encoder so far
    first_sent: float | None = None  # when the first was

    def on_sent(frames: int) -> None:
        nonlocal sent, first_sent
        sent = frames
        if first_sent is None:
            first_sent = time.monotonic() - start

    start = time.monotonic()
    output = folder / (f"out-{fmt}{codec}" + ("" if fmt == "frames" else f".{fmt}"))
    render_overture(
        EXAMPLE,
        output,
        spec,
        OutputSpec(format=fmt, codec=codec or None),
        thumbnails=folder / f"thumbs-{fmt}{codec}",
        on_progress=lambda done, total: marks.append((time.monotonic() - start, done, sent)),
        on_sent=on_sent,
    )
    return Run(config, key, marks, time.monotonic() - start, spec.total_frames, first_sent)


def clock_of(run: Run, costs: eta.FrameCosts | None = None) -> eta.RenderClock:
    """The service's clock for the run, as the worker makes it (with ``costs``: the format's
    :data:`service.eta.COSTS` when None)."""
    return eta.RenderClock.for_job(run.mapping, run.total, 0.0, aspect=run.aspect, costs=costs)


def ours_by_report(run: Run, costs: eta.FrameCosts | None = None) -> list[float]:
    """The service's seconds left at each of the run's reports: one clock fed the reports in
    turn, as the worker feeds it."""
    return _fed(run, costs)[1]


def _fed(run: Run, costs: eta.FrameCosts | None) -> tuple[eta.RenderClock, list[float]]:
    clock = clock_of(run, costs)
    if run.first_sent is not None:
        clock.sent(1, run.first_sent)
    left = []
    for at, done, sent in run.marks:
        clock.sent(sent, at)
        clock.report(done, at)
        left.append(clock.seconds_left() or 0.0)
    return clock, left


def ours_as_a_worker(runs: list[Run], *, learning: bool = True) -> dict[int, list[float]]:
    """:func:`ours_by_report` of every run (by ``id``), the runs taken in the order they were
    rendered, as one worker renders them in turn: each with the costs its format's renders
    before it measured (:class:`service.eta.LearnedCosts`), or with ``learning`` False, each
    with :data:`service.eta.COSTS` (as a worker's first render of its format)."""
    learned = eta.LearnedCosts()
    ours = {}
    for run in runs:
        clock, ours[id(run)] = _fed(run, learned.costs_of(run.mapping) if learning else None)
        learned.learn(run.mapping, clock, run.end)
    return ours


def measure(runs: list[Run]) -> None:
    """Print each format's :class:`service.eta.FrameCosts` as a worker of this machine would
    learn them: for each of :data:`service.eta.LEARNED`, the median over the runs of what
    :class:`service.eta.LearnedCosts` measured of each alone (its clock with
    :data:`service.eta.COSTS`, as a worker's first render: the fit weighs the lead's repeats
    with their ``repeat``, so run again once they are set it moves a little, webm's ``reach``
    0.25 to 0.19); the rest, and a cost no run measured (a hold too fast to time: PNG's), as
    they are."""
    seen: dict[str, dict[str, list[float]]] = {}
    mappings: dict[str, dict[str, Any]] = {}
    for run in runs:
        one = eta.LearnedCosts(keep=1)
        one.learn(run.mapping, _fed(run, None)[0], run.end)
        mappings[run.key] = run.mapping
        for name, values in one.to_mapping().get(eta.cost_key(run.mapping), {}).items():
            seen.setdefault(run.key, {}).setdefault(name, []).extend(values)
    for key, measured in seen.items():
        medians = {n: round(float(np.median(v)), 2) for n, v in measured.items()}
        costs = replace(eta.costs_of(mappings[key]), **medians)
        renders = max(len(v) for v in measured.values())
        print(f'    "{key}": {costs!r},  # the median of {renders} renders')


def index_at(run: Run, share: float) -> int | None:
    return next(
        (j for j, (_, done, _) in enumerate(run.marks) if share * run.total <= done < run.total),
        None,
    )


def errors_at(run: Run, share: float, ours: list[float]) -> tuple[float, float, float] | None:
    """At the report where ``share`` of the run's frames are done: the true time left, and
    the errors of ours (``ours``: :func:`ours_by_report`) and of the frame count, as shares
    of it (None: no report there)."""
    j = index_at(run, share)
    if j is None:
        return None
    at, done, _ = run.marks[j]
    true = run.end - at
    ours_left = ours[j]
    by_count = (run.total - done) * at / done
    return true, (ours_left - true) / true, (by_count - true) / true


def report_rows(
    runs: list[Run], reports: list[float], ours_of: dict[int, list[float]]
) -> tuple[float, int, int]:
    """Print the errors of each overture and format, the median over its renders (when it
    was rendered more than once: a noisy neighbour slows one render, not all), and how long
    ours is on target from a quarter on (:func:`time_on_target`) and at every 2.5% of the
    frames from a quarter on, the median of the renders (:func:`steps_on_target`); added to
    ``reports``: the seconds on target, of how many, and the steps on target, of how many);
    return the largest error at a quarter, half or three quarters, and how many of those
    points are on target (:func:`tolerance`), of how many."""
    worst, on_target, points = 0.0, 0, 0
    print("overture / format       done  true left  ETA error          frame count  renders")
    groups: dict[tuple[str, str], list[Run]] = {}
    for run in runs:
        groups.setdefault((run.config, run.key), []).append(run)
    for (config, key), group in groups.items():
        ours = [ours_of[id(run)] for run in group]
        for share in SHARES:
            found = [
                e
                for e in (
                    errors_at(run, share, left) for run, left in zip(group, ours, strict=True)
                )
                if e is not None
            ]
            if not found:
                last = max(d for run in group for _, d, _ in run.marks if d < run.total)
                print(
                    f"{config[:14]:14} {key:9} {share:4.0%}  no report: the encoder's count "
                    f"goes from {last} to {group[0].total} at the end"
                )
                continue
            true, error, count_error = (
                float(np.median(column)) for column in zip(*found, strict=True)
            )
            spread = max(abs(e - error) for _, e, _ in found)
            worst = max(worst, abs(error))
            hit = abs(error) * true <= tolerance(true)
            on_target, points = on_target + hit, points + 1
            print(
                f"{config[:14]:14} {key:9} {share:4.0%}  {true:7.2f} s  {error:+5.0%} "
                f"{' ' if hit else '!'} (±{spread:3.0%})  {count_error:+6.0%}  {len(found)}"
            )
        hit, shown, largest = time_on_target(group, ours)
        steps_hit, steps = steps_on_target(group, ours)
        for k, value in enumerate((hit, shown, steps_hit, steps)):
            reports[k] += value
        if shown:
            print(
                f"{'':14} {key:9} from 25% on, on target {hit / shown:.0%} of the time, and "
                f"at {steps_hit} of {steps} steps of 2.5% (median of the renders); largest "
                f"error ({MIN_LEFT:.0f} s or more left): {largest:.0%}"
            )
    return worst, on_target, points


def steps_on_target(group: list[Run], ours: list[list[float]]) -> tuple[int, int]:
    """At how many of :data:`FIT_SHARES` (every 2.5% of the frames from a quarter on) the
    median of the renders' errors is on target, of how many (``ours``:
    :func:`ours_by_report` of each): as the three checkpoints, but at every step; the median,
    as there, since a burst of load on this shared machine slows one render, not all."""
    hit = steps = 0
    for share in FIT_SHARES:
        found = [
            (error * true, true)  # in seconds
            for true, error, _ in filter(
                None, (errors_at(run, share, left) for run, left in zip(group, ours, strict=True))
            )
        ]
        if found:
            error, true = (float(np.median(column)) for column in zip(*found, strict=True))
            hit += abs(error) <= tolerance(true)
            steps += 1
    return hit, steps


def time_on_target(group: list[Run], ours: list[list[float]]) -> tuple[float, float, float]:
    """How long ours is on target from the report where a quarter of the frames are done to
    the end, of how long (all renders of one overture and format; ``ours``:
    :func:`ours_by_report` of each; each report's ETA is shown until the next report: a
    writer that reports each frame makes a 500-frame hold in 0.25 s), and its largest error
    there while at least :data:`MIN_LEFT` is left."""
    on_target = shown = largest = 0.0
    for run, lefts in zip(group, ours, strict=True):
        until = [at for at, _, _ in run.marks[1:]] + [run.end]
        for (at, done, _), left, next_at in zip(run.marks, lefts, until, strict=True):
            if 0.25 * run.total <= done < run.total:
                true = run.end - at
                shown += next_at - at
                on_target += (next_at - at) * (abs(left - true) <= tolerance(true))
                if true >= MIN_LEFT:
                    largest = max(largest, abs(left - true) / true)
    return on_target, shown, largest


def frame_kinds(run: Run) -> dict[str, Any]:
    """The run's frames as the weights' parts: which are repeats, leads (the background
    alone), whole pictures, and each skew frame's reach and cover (:mod:`service.eta`)."""
    spec = OvertureSpec(**CONFIGS[run.config])
    clock = clock_of(run)
    repeat = np.zeros(run.total)
    lead, whole, skew = np.zeros(run.total), np.zeros(run.total), np.zeros(run.total)
    reach, cover = np.zeros(run.total), np.zeros(run.total)
    first, last = repeated_ends(spec)
    for k, frame in enumerate(frame_plan(spec)):
        if 1 <= k <= first or k >= run.total - last:
            repeat[k] = 1
        elif frame.kind == "lead":
            lead[k] = 1
        elif frame.kind == "hold":
            whole[k] = 1
        else:
            skew[k] = 1
            reach[k] = eta.picture_reach(frame.angle or 0.0, spec.axis, run.aspect)
            cover[k] = eta.picture_cover(frame.angle or 0.0, spec.axis, run.aspect)
    parts = {"repeat": repeat, "lead": lead, "whole": whole, "skew": skew}
    parts |= {"reach": reach * skew, "cover": cover * skew}
    cumulative = {k: np.concatenate([[0.0], np.cumsum(v)]) for k, v in parts.items()}
    return {"cum": cumulative, "repeats_from": clock.repeats_from}


#: The grid ``--fit`` searches: base, reach, repeat, finish, ahead (and drain, in turn).
GRID_BASE = [b / 20 for b in range(1, 21)]
GRID_REACH = [m / 8 for m in range(9)]
GRID_REPEAT = [0.0, 0.01, 0.02, 0.03, *(r / 25 for r in range(1, 38))]
GRID_FINISH = [0.0, 0.2, 0.5, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, 8.0, 12.0]
GRID_AHEAD = [a / 8 for a in range(9)]


def fit(runs: list[Run]) -> None:
    """Grid-fit each format's :class:`service.eta.FrameCosts` to the runs: the fewest points
    off target (:func:`tolerance`) at :data:`FIT_SHARES` of the frames (those of the
    benchmark's overture counted :data:`FIT_WEIGHT` times), then the smallest mean error there
    (each capped at 100%, so that no one noisy run decides). Vectorised over the grid: the
    clock's arithmetic (:meth:`RenderClock.seconds_left`) written with the weights' sums as
    functions of the costs. The grid of the five others is searched with ``drain`` as
    ``ahead``, then ``drain`` with ``finish`` (the two the hold's end depends on), the rest
    held, and the grid once more with that ``drain``."""
    grid = np.array(
        list(itertools.product(GRID_BASE, GRID_REACH, GRID_REPEAT, GRID_FINISH, GRID_AHEAD))
    )
    base, mix, repeat, finish, ahead = grid.T
    pairs = np.array(list(itertools.product(GRID_FINISH, GRID_AHEAD)))
    by_key: dict[str, list[Run]] = {}
    for run in runs:
        by_key.setdefault(run.key, []).append(run)
    for key, group in by_key.items():
        fitting = [_fitting(run) for run in group]
        drain = ahead  # the clock's drain when none is given
        i = _best(fitting, base, mix, repeat, finish, ahead, drain)[0]
        b, m, r, a = (np.full(len(pairs), value[i]) for value in (base, mix, repeat, ahead))
        drain = pairs[_best(fitting, b, m, r, pairs[:, 0], a, pairs[:, 1])[0], 1]
        i, missed, counts, error = _best(fitting, base, mix, repeat, finish, ahead, drain)
        count = counts[True] + counts[False]
        print(
            f'    "{key}": FrameCosts(base={base[i]:.2f}, reach={mix[i]:.2f}, '
            f"repeat={repeat[i]:.2f}, finish={finish[i]:.1f}, ahead={ahead[i]:.2f}, "
            f"drain={drain:.2f}),  # off target: {missed[True][i]:.0f} of {counts[True]}, "
            f"others {missed[False][i]:.0f} of {counts[False]}; mean error "
            f"{error[i] / count:.0%}"
        )


def _fitting(run: Run) -> dict[str, Any]:
    """What the fit needs of a run that does not depend on the costs: its frames' kinds, the
    reports it weighs, where the clock measures the hold's repeats from at each report, and
    the frames it takes as in the encoder's hands (a report it did not take, none rising,
    keeps the frames handed over)."""
    kinds = frame_kinds(run)
    windows, handed = [], []
    clock = eta.RenderClock(run.total, 0.0, repeats_from=kinds["repeats_from"])
    for at, done, sent in run.marks:
        clock.sent(sent, at)
        clock.report(done, at)
        windows.append(clock.repeats_window())
        taken = clock.last_report
        handed.append((at, done, taken[2] if taken and taken[:2] == (at, done) else sent))
    return {
        "run": run,
        "cum": kinds["cum"],
        "marks": handed,
        "windows": windows,
        "points": [j for j in (index_at(run, s) for s in FIT_SHARES) if j is not None],
        "into_repeats": next(
            (j for j, (_, done, _) in enumerate(run.marks) if done > kinds["repeats_from"]), None
        ),
    }


def _best(
    fitting: list[dict[str, Any]], *costs: np.ndarray | float
) -> tuple[int, dict[bool, np.ndarray], dict[bool, int], np.ndarray]:
    """The grid row with the fewest points off target (the benchmark's overture's
    :data:`FIT_WEIGHT` times), then the smallest mean error; and :func:`_misses`."""
    missed, counts, error = _misses(fitting, *costs)
    off = FIT_WEIGHT * missed[True] + missed[False]
    return int(np.lexsort((error, off))[0]), missed, counts, error


def _misses(
    fitting: list[dict[str, Any]],
    base: np.ndarray,
    mix: np.ndarray,
    repeat: np.ndarray,
    finish: np.ndarray,
    ahead: np.ndarray,
    drain: np.ndarray | float,
) -> tuple[dict[bool, np.ndarray], dict[bool, int], np.ndarray]:
    """Per grid row: the points off target on the benchmark's overture and on the others,
    how many points each has, and the sum of the errors (each capped at 100%)."""
    missed = {True: np.zeros(len(base)), False: np.zeros(len(base))}
    counts = {True: 0, False: 0}
    error_sum = np.zeros(len(base))
    for one in fitting:
        run, cum, marks, windows = one["run"], one["cum"], one["marks"], one["windows"]

        def weight(n: int, cum: dict = cum) -> np.ndarray:  # frames 0..n-1, per grid row
            shown = mix * cum["reach"][n] + (1 - mix) * cum["cover"][n]
            return (
                repeat * cum["repeat"][n]
                + base * cum["lead"][n]
                + cum["whole"][n]
                + base * cum["skew"][n]
                + (1 - base) * shown
            )

        def work(mark: tuple[float, int, int], weight=weight) -> np.ndarray:
            _, done, sent = mark
            return weight(done) + ahead * (weight(max(sent, done)) - weight(done))

        total_weight = weight(run.total)
        since = run.first_sent or 0.0

        def rate_at(j: int, work=work, marks=marks, since=since) -> np.ndarray:
            at, first_at = marks[j][0], marks[0][0]
            done_work = work(marks[j]) - work(marks[0])
            with np.errstate(divide="ignore", invalid="ignore"):
                if at > first_at:
                    return np.where(done_work > 1e-6, (at - first_at) / done_work, np.inf)
                return (at - since) / np.maximum(work(marks[j]), 1e-6)

        into_repeats = one["into_repeats"]
        for j in one["points"]:
            at, done, _ = marks[j]
            left = rate_at(j) * (total_weight - work(marks[j]) + finish)
            window = windows[j]
            if window is not None and into_repeats is not None:
                # RenderClock._repeats_done at the window's start and now
                now = done + drain * (marks[j][2] - done)
                measured = now - (window[1] + drain * (window[2] - window[1]))
                to_go = np.where(measured > 1e-6, run.total - now, 0.0)
                measured = np.where(measured > 1e-6, measured, done - window[1])
                per_frame = (at - window[0]) / measured
                entered = rate_at(into_repeats - 1) if into_repeats else 0.0
                left = per_frame * to_go + entered * finish
            true = run.end - at
            error = np.abs(left - true)
            missed[run.config == DEFAULT] += error > tolerance(true)
            counts[run.config == DEFAULT] += 1
            error_sum += np.minimum(error / true, 1.0)
    return missed, counts, error_sum


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--configs", choices=("default", "all"), default="default")
    parser.add_argument("--formats", default=",".join(FORMATS))
    parser.add_argument("--save", type=Path, help="write the recorded reports to this file")
    parser.add_argument("--load", type=Path, help="read recorded reports instead of rendering")
    parser.add_argument("--fit", action="store_true", help="fit service.eta.COSTS to the runs")
    parser.add_argument(
        "--measure", action="store_true", help="service.eta.COSTS as a worker learns them"
    )
    parser.add_argument(
        "--repeat", type=int, default=eta.LEARNED_RENDERS, help="renders of each (median)"
    )
    args = parser.parse_args()
    keys = args.formats.split(",")
    configs = list(CONFIGS) if args.configs == "all" else [DEFAULT]
    if args.load:
        rendered = [Run(**row) for row in json.loads(args.load.read_text())]
        for run in rendered:  # recorded before the frames handed over were: as many as done
            run.marks = [(m[0], m[1], m[2] if len(m) > 2 else m[1]) for m in run.marks]
    else:
        rendered = []
        with tempfile.TemporaryDirectory() as folder:
            # the repeats outermost, so that a burst of load falls on one render of each
            for _ in range(args.repeat):
                for config in configs:
                    for key in keys:
                        rendered.append(record(config, key, Path(folder)))
                        print(
                            f"rendered {config}, {key}: {rendered[-1].end:.1f} s", file=sys.stderr
                        )
    if args.save:
        args.save.write_text(json.dumps([run.__dict__ for run in rendered]))
    runs = [r for r in rendered if r.key in keys and r.config in configs]
    if args.fit:
        fit(runs)
        return
    if args.measure:
        measure(runs)
        return
    # as a worker would have rendered them all, whichever are reported
    worker, alone = ours_as_a_worker(rendered), ours_as_a_worker(rendered, learning=False)
    for ours, what in (
        (alone, "with COSTS alone (each render as a worker's first of its format)"),
        (worker, "as one worker renders them in turn, learning (service.eta.LearnedCosts)"),
    ):
        print(f"\n== ours {what}")
        reports = [0.0, 0.0, 0.0, 0.0]
        worst, on_target, points = report_rows(runs, reports, ours)
        print(f"largest error at a quarter, half or three quarters: {worst:.0%}")
        print(
            f"on target (within {TARGET:.0%}, or {REPORT_PERIOD} s where that is more; '!' "
            f"marks the others): {on_target} of {points} points; from a quarter on, "
            f"{reports[0] / max(reports[1], 1e-9):.1%} of the {reports[1]:.0f} s, and "
            f"{reports[2]:.0f} of {reports[3]:.0f} steps of 2.5% (median of the renders)"
        )


if __name__ == "__main__":
    main()
