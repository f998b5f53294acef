"""A running job's time left, estimated by its worker from the render's own clock.

Frames of an overture do not cost alike (measured with ``bench/eta.py``), so counting them
(the rate so far times the frames left) misjudges by about two:

- the encoder repeats the lead and hold frames itself (:class:`engine.media.Repeats`), at a
  share of a new frame's cost that depends on the codec (:attr:`FrameCosts.repeat`: H.264 and
  GIF encode a still almost for free, VP9, ProRes and WebP do not);
- over a flat background a skew frame near 90 degrees costs little: the picture reaches only
  the first columns (vertical skew: column ``n`` moves down by ``n tan(phi)``, eq. (2) of
  the paper, and leaves the frame once that is more than its height), and an encoder spends
  its time where the picture is (:func:`picture_reach`, :func:`picture_cover`,
  :attr:`FrameCosts.base`);
- the first frames also pay for the start (decoding the inputs, starting the encoder).

So each frame of the plan (:func:`engine.plan.frame_plan`) gets a weight
(:func:`frame_weights`), and :class:`RenderClock` takes the render's progress reports (the
encoder's own count: :attr:`engine.media.FrameWriter.on_encoded`) as they come, with the frames
handed to the encoder so far (``on_sent`` of :func:`engine.pipeline.render_overture`): the
encoder's count lags those by its queue and lookahead (from a few frames for ProRes to some
seventy for AV1), and a frame in that queue is already partly done
(:attr:`FrameCosts.ahead`). The time per unit of weight is measured from the first report on,
so the start is not taken for frame work (and while there is one report, from the first frame
handed over: decoding the inputs and starting the encoder are not frame work either); once
the hold's repeats run it is measured on them alone, over the latest half of them (an
encoder's keyframe in a long hold costs as much as many repeats), with the encoder's queue
full of them to the end (ffmpeg makes them as fast as the encoder takes them), those
:attr:`FrameCosts.drain` done. The time left is that rate times the weight still to go,
plus the close (:attr:`FrameCosts.finish`: the encoder's flush and the muxer's last pass).
The worker stores the end it expects (``eta_at``, :meth:`service.store.JobStore.heartbeat`),
and the API answers the seconds until then.

What the frames cost beside each other is the machine's: :data:`COSTS` are measured on one, and
once a worker process has rendered a format it takes that format's costs from what its own
renders measured (:class:`LearnedCosts`).
"""

from __future__ import annotations

import collections
import math
import statistics
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields, replace
from itertools import accumulate
from typing import Any

from engine.errors import EngineError
from engine.media.formats import OUTPUT_FORMATS
from engine.plan import frame_plan, repeated_ends
from engine.spec import OvertureSpec


@dataclass(frozen=True)
class FrameCosts:
    """What a format's frames cost, as shares of a new frame that shows the whole picture.

    ``base``: a skew frame the picture does not reach at all (the background alone); the
    rest grows with the picture in the frame, ``reach`` of it with the columns the picture
    reaches (:func:`picture_reach`) and the rest with the area it covers
    (:func:`picture_cover`); ``repeat``: a frame the encoder repeats (the lead's and hold's);
    ``finish``: the close after the last frame (flush, muxing), in frames; ``ahead``: the
    share of a frame's cost spent before the encoder counts it (converting it, looking ahead
    at it), so that a frame handed over and not yet counted is that far done; ``drain``: the
    same share for the hold's repeats in the encoder's queue once every new frame is handed
    over, which the end then drains that much faster (AV1's lookahead has done most of its
    work on them; x265's frame threads have not, and its last frames come as slowly as the
    rest: ``ahead`` there was the ETA 30% short in the hold's last two seconds).
    """

    base: float = 0.35
    reach: float = 0.5
    repeat: float = 0.3
    finish: float = 1.0
    ahead: float = 0.0
    drain: float = 0.0

    def skew(self, reach: float, cover: float) -> float:
        """A skew frame's weight, from the picture's reach and cover at its angle."""
        shown = self.reach * reach + (1 - self.reach) * cover
        return self.base + (1 - self.base) * shown


#: Each format's costs (``format`` or ``format/codec`` for a codec that is not the format's
#: first) as a worker learns them (:class:`LearnedCosts`): the median of what ten renders of
#: the issue's job measured (``bench/eta.py --measure``, two recordings of five renders of
#: each) on the machine this project is most often on (2 AMD EPYC cores, HEVC's job in 21 to
#: 25 s); ``ahead`` and ``drain``, which a render does not measure, and zip's and frames'
#: ``repeat`` and ``finish`` (their holds are too fast to time) as ``bench/eta.py --fit``
#: fitted them before. Taken from one recording and scored on the other, a worker's first
#: render of a format was on target at 65 of 66 checkpoints and 653 of 660 steps of 2.5% from
#: a quarter on, against 61 and 613 with the costs ``--fit`` fitted before on a machine half
#: as fast (a grid fit to one recording of 2 renders generalised worse than these medians: on
#: a recording of the same machine that it was not fitted to it was on target less often than
#: costs fitted elsewhere). A worker takes them for its first render of a format only.
COSTS: dict[str, FrameCosts] = {
    "mp4": FrameCosts(base=0.35, reach=0.12, repeat=0.16, finish=4.2, ahead=0.75, drain=0.38),
    "webm": FrameCosts(base=0.25, reach=0.25, repeat=0.6, finish=1.84, ahead=0.12, drain=0.0),
    "gif": FrameCosts(base=0.25, reach=0.0, repeat=0.07, finish=0.66, ahead=0.12, drain=0.0),
    "avi": FrameCosts(base=0.2, reach=0.0, repeat=0.35, finish=5.88, ahead=0.75, drain=1.0),
    "zip": FrameCosts(base=0.25, reach=1.0, repeat=0.01, finish=2.0, ahead=0.25, drain=0.0),
    "frames": FrameCosts(base=0.25, reach=0.75, repeat=0.01, finish=1.5, ahead=0.62, drain=0.0),
    "mov": FrameCosts(base=0.7, reach=0.31, repeat=0.79, finish=1.15, ahead=0.12, drain=0.0),
    "apng": FrameCosts(base=0.05, reach=0.25, repeat=0.12, finish=0.67, ahead=0.12, drain=0.0),
    "webp": FrameCosts(base=0.05, reach=0.75, repeat=0.09, finish=1.36, ahead=0.12, drain=0.0),
    "mp4/hevc": FrameCosts(base=0.57, reach=0.25, repeat=0.37, finish=3.44, ahead=0.5, drain=0.0),
    "mp4/av1": FrameCosts(base=0.4, reach=0.31, repeat=0.27, finish=3.56, ahead=0.62, drain=0.38),
}
#: A format not measured yet.
DEFAULT_COSTS = FrameCosts()
#: The frame's width over its height when the job does not say (a 4:3 photograph).
DEFAULT_ASPECT = 4 / 3
#: The hold's repeats are measured on their own, over their latest reports that span at
#: least this many seconds (ten of ffmpeg's reports: its first ones after the last frame
#: still count frames it held, ProRes +30% over 0.3 s) and frames, and :data:`REPEATS_SHARE`
#: of the time since the first; until they do, the weights say what they cost.
MEASURED_REPEATS = (1.0, 8)
#: ... or, while they do not yet span that time, the latest :data:`REPEATS_SHARE` of them once
#: that holds this many reports: a writer that reports each frame (PNG, AVI) may make a whole
#: hold faster (ffmpeg's reports, ten a second, span the second first).
FIRST_MEASURE_REPORTS = 24
#: The share of the repeats' time so far that their rate is measured over: the latest half,
#: long enough to average out the encoder's unevenness over a long hold, and leaving out the
#: first repeats, made while the encoder still held new frames.
REPEATS_SHARE = 0.5

#: Less weight than this done is none (a rate over it would be rounding error).
_LEAST_WORK = 1e-6

_SPEC_FIELDS = frozenset(f.name for f in fields(OvertureSpec) if not f.name.startswith("_"))


def costs_of(spec: Mapping[str, Any]) -> FrameCosts:
    """The :data:`COSTS` of a job's format and codec (its stored spec mapping)."""
    fmt, codec = str(spec.get("format")), spec.get("codec")
    return COSTS.get(f"{fmt}/{codec}") or COSTS.get(fmt) or DEFAULT_COSTS


def picture_reach(angle: float, axis: str, aspect: float) -> float:
    """The share of the frame's columns (vertical skew) or rows (horizontal) that the skewed
    picture still reaches at ``angle`` degrees: column ``n`` of ``N`` moves down by
    ``n tan(angle)`` (eq. (2)), out of a frame ``M = N / aspect`` high once that is over
    ``M``, so the columns up to ``M / tan(angle)`` show some of it."""
    tan = math.tan(math.radians(angle))
    along = aspect if axis == "vertical" else 1 / aspect  # the skewed side over the other
    if tan * along <= 1:
        return 1.0
    return 1 / (tan * along)


def picture_cover(angle: float, axis: str, aspect: float) -> float:
    """The share of the frame the skewed picture covers at ``angle`` degrees: the mean over
    the columns ``x = n / N`` of ``max(0, 1 - x aspect tan(angle))`` (eq. (2), as in
    :func:`picture_reach`)."""
    tan = math.tan(math.radians(angle))
    along = aspect if axis == "vertical" else 1 / aspect
    slope = max(tan, 0.0) * along
    return 1 - slope / 2 if slope <= 1 else 1 / (2 * slope)


def _steps(spec: Mapping[str, Any], images: int) -> list[OvertureSpec]:
    """The overtures of a job's steps (its stored spec mapping, of ``images`` images)."""
    overture = OvertureSpec.from_mapping({k: v for k, v in spec.items() if k in _SPEC_FIELDS})
    return overture.step_specs(images)


@dataclass(frozen=True)
class FrameParts:
    """Each frame of a job by what its cost depends on, in showing order: ``kinds``
    ``repeat`` (the encoder repeats it: the lead's and hold's), ``lead`` (the background
    alone), ``whole`` (a new frame that shows the whole picture, or is made over an image) or
    ``skew``, whose picture's ``reach`` and ``cover`` (0 for the others) are those at its
    angle (:func:`picture_reach`, :func:`picture_cover`)."""

    kinds: tuple[str, ...]
    reach: tuple[float, ...]
    cover: tuple[float, ...]

    def weights(self, costs: FrameCosts) -> tuple[float, ...]:
        """Each frame's weight with a format's ``costs``."""
        fixed = {"repeat": costs.repeat, "lead": costs.base, "whole": 1.0}
        return tuple(
            fixed[kind] if kind in fixed else costs.skew(reach, cover)
            for kind, reach, cover in zip(self.kinds, self.reach, self.cover, strict=True)
        )


def frame_parts(
    spec: Mapping[str, Any],
    *,
    images: int = 1,
    aspect: float = DEFAULT_ASPECT,
    background: bool = False,
) -> FrameParts:
    """The :class:`FrameParts` of a job (its stored spec mapping): a sequence of ``images``
    is its steps' plans one after the other; ``background``: the frames are made over a
    background image, whose every pixel costs like the picture's."""
    steps = _steps(spec, images)
    first, last = repeated_ends(steps[0])[0], repeated_ends(steps[-1])[1]
    kinds: list[str] = []
    reach: list[float] = []
    cover: list[float] = []
    for k, step in enumerate(steps):
        # Over an image (the background, or the sequence's last picture) no frame is flat.
        over_image = background or k > 0
        for frame in frame_plan(step):
            angle = frame.angle or 0.0
            skew = not over_image and frame.kind not in ("hold", "lead")
            kinds.append(
                "skew" if skew else "whole" if frame.kind != "lead" or over_image else "lead"
            )
            reach.append(picture_reach(angle, step.axis, aspect) if skew else 0.0)
            cover.append(picture_cover(angle, step.axis, aspect) if skew else 0.0)
    total = len(kinds)
    for k in range(total):
        if 1 <= k <= first or k >= total - last:
            kinds[k] = "repeat"
    return FrameParts(tuple(kinds), tuple(reach), tuple(cover))


def frame_weights(
    spec: Mapping[str, Any],
    *,
    images: int = 1,
    aspect: float = DEFAULT_ASPECT,
    background: bool = False,
    costs: FrameCosts | None = None,
) -> tuple[float, ...]:
    """The cost of each frame of a job (its stored spec mapping), in showing order
    (:func:`frame_parts`, weighed with ``costs``: the format's, :func:`costs_of`, when
    None)."""
    parts = frame_parts(spec, images=images, aspect=aspect, background=background)
    return parts.weights(costs_of(spec) if costs is None else costs)


class RenderClock:
    """The time left of one render, from its progress reports.

    ``weights``: :func:`frame_weights` (None: every frame alike); ``started``: when the
    attempt began, on the clock the reports use (``time.monotonic``); ``finish``: the close,
    in frames (:attr:`FrameCosts.finish`); ``repeats_from``: the first frame of the end's
    repeats (the hold the encoder makes after the last frame is sent); ``ahead``: how far
    done a frame handed to the encoder and not yet counted is (:attr:`FrameCosts.ahead`).
    """

    def __init__(
        self,
        frames_total: int,
        started: float,
        *,
        weights: tuple[float, ...] | None = None,
        finish: float = DEFAULT_COSTS.finish,
        repeats_from: int | None = None,
        ahead: float = DEFAULT_COSTS.ahead,
        drain: float | None = None,
        parts: FrameParts | None = None,
    ) -> None:
        if weights is None or len(weights) != frames_total:
            weights = (1.0,) * frames_total
            parts = None
        #: What the frames' weights were made of (:class:`LearnedCosts` fits them again).
        self.parts = parts
        self.frames_total = frames_total
        self.started = started
        self.finish = finish
        self.ahead = ahead
        self.drain = ahead if drain is None else drain
        self.repeats_from = frames_total if repeats_from is None else repeats_from
        self._done = (0.0, *accumulate(weights))  # _done[n]: the weight of frames 0..n-1
        # Each report: (time, frames the encoder counts, frames handed to it by then).
        self._first: tuple[float, int, int] | None = None
        self._last: tuple[float, int, int] | None = None
        self._in_repeats: collections.deque[tuple[float, int, int]] | None = None
        self._before_repeats: list[tuple[float, int, int]] = []
        self._frame_rate = 0.0
        self._sent = 0
        self._first_sent_at: float | None = None
        self._queue = 0  # the encoder's queue while frames are still being handed over

    @classmethod
    def for_job(
        cls,
        spec: Mapping[str, Any],
        frames_total: int,
        started: float,
        *,
        images: int = 1,
        aspect: float = DEFAULT_ASPECT,
        background: bool = False,
        costs: FrameCosts | None = None,
    ) -> RenderClock:
        """The clock of a job's render (its stored spec mapping) with its format's costs
        (:func:`costs_of` when ``costs`` is None); frames counted alike when the spec's plan
        is not the one rendered (another shape: no weights)."""
        costs = costs_of(spec) if costs is None else costs
        parts: FrameParts | None = None
        try:
            parts = frame_parts(spec, images=images, aspect=aspect, background=background)
            weights: tuple[float, ...] | None = parts.weights(costs)
            # the last step's hold, which the encoder repeats after the last frame sent
            repeats_from = frames_total - repeated_ends(_steps(spec, images)[-1])[1]
        except (EngineError, ValueError, TypeError):
            weights, repeats_from = None, None
        if weights is None or len(weights) != frames_total:
            repeats_from = None
        return cls(
            frames_total,
            started,
            weights=weights,
            finish=costs.finish,
            repeats_from=repeats_from,
            ahead=costs.ahead,
            drain=costs.drain,
            parts=parts,
        )

    def sent(self, frames_sent: int, at: float) -> None:
        """``frames_sent`` of the frames are handed to the encoder at time ``at``."""
        if self._first_sent_at is None and frames_sent > 0:
            self._first_sent_at = at
        self._sent = max(self._sent, min(frames_sent, self.frames_total))

    def report(self, frames_done: int, at: float) -> None:
        """``frames_done`` of the frames are finished at time ``at`` (reports come in order)."""
        if frames_done <= 0 or (self._last is not None and frames_done <= self._last[1]):
            return
        done = min(frames_done, self.frames_total)
        if self._sent < self.repeats_from:  # new frames still being handed over
            self._queue = max(self._sent - done, 0)
        point = (at, done, self._handed(done))
        if self._first is None:
            self._first = point
        if self._in_repeats is not None:
            self._in_repeats.append(point)
        elif done <= self.repeats_from:
            self._before_repeats.append(point)
        else:
            self._frame_rate = self._rate() or 0.0  # of the frames sent, for the finish
            # The repeats are measured from the report after their first: the time up to
            # that one is the turn from new frames to the hold's (an encoder's count still
            # holds some of its queue's new frames; a writer stalls once, AVI's 0.14 s).
            self._in_repeats = collections.deque(maxlen=4096)
        self._last = point

    def _handed(self, done: int) -> int:
        """The frames in the encoder's hands when it counts ``done``: those handed over, and
        once every new frame is, as many more of the end's repeats as its queue held before
        (ffmpeg makes them, ``tpad``, as fast as the encoder takes them: AV1's lookahead is
        some seventy frames of the hold, already partly encoded when it counts the first)."""
        if self._sent < self.repeats_from:
            return max(self._sent, done)
        return max(self._sent, min(done + self._queue, self.frames_total))

    @property
    def last_report(self) -> tuple[float, int, int] | None:
        """The last report: ``(time, frames counted, frames in the encoder's hands)``."""
        return self._last

    def _work(self, point: tuple[float, int, int]) -> float:
        """The weight done at a report: the frames counted, and :attr:`ahead` of those
        handed over and not counted yet."""
        _, done, sent = point
        return self._done[done] + self.ahead * (self._done[sent] - self._done[done])

    def _rate(self) -> float | None:
        """Seconds per unit of weight, from the first report to the last (from the first
        frame handed over while there is one report: the start is not frame work)."""
        if self._last is None or self._first is None:
            return None
        at, first_at = self._last[0], self._first[0]
        work_done = self._work(self._last) - self._work(self._first)
        if work_done > _LEAST_WORK and at > first_at:
            return (at - first_at) / work_done
        since = self.started if self._first_sent_at is None else self._first_sent_at
        if self._work(self._last) > _LEAST_WORK and at > since:
            return (at - since) / self._work(self._last)
        return None

    def seconds_left(self) -> float | None:
        """Seconds from the last report to the end; None before the first."""
        rate = self._rate()
        if rate is None or self._last is None:
            return None
        left = rate * (self._done[-1] - self._work(self._last) + self.finish)
        window = self.repeats_window()
        if window is not None:
            to_go = self.frames_total - self._repeats_done(self._last)
            measured = self._repeats_done(self._last) - self._repeats_done(window)
            if measured <= _LEAST_WORK:  # all in the encoder's hands, and that far done
                measured, to_go = self._last[1] - window[1], 0.0
            per_frame = (self._last[0] - window[0]) / measured
            left = per_frame * to_go + self._frame_rate * self.finish
        return max(left, 0.0)

    def _repeats_done(self, point: tuple[float, int, int]) -> float:
        """The hold's repeats done at a report, in frames: those counted, and :attr:`drain`
        of those in the encoder's hands (:meth:`_handed`); their rate is measured on these,
        so that the queue's last frames, counted faster once no new frame comes to look
        ahead at (AV1), are not taken for a faster encoder."""
        _, done, handed = point
        return done + self.drain * (handed - done)

    def repeats_window(self) -> tuple[float, int, int] | None:
        """The report of the hold's repeats (:attr:`last_report`'s form) that the time left is
        measured from (:data:`MEASURED_REPEATS`, :data:`REPEATS_SHARE`,
        :data:`FIRST_MEASURE_REPORTS`); None while they do not span enough to measure by."""
        if not self._in_repeats or self._last is None:
            return None
        at, done, _ = self._last
        seconds, frames = MEASURED_REPEATS
        seconds = max(seconds, REPEATS_SHARE * (at - self._in_repeats[0][0]))
        for point in reversed(self._in_repeats):
            if at - point[0] >= seconds and done - point[1] >= frames:
                return point
        # Not a second of them yet: their latest share, once that holds enough reports (the
        # first come in a burst where a writer drains its queue: AVI's first twenty; and
        # an encoder's count comes in lumps, AV1's of 30 to 60 frames of a hold).
        seconds = REPEATS_SHARE * (at - self._in_repeats[0][0])
        for later, point in enumerate(reversed(self._in_repeats)):
            if at - point[0] >= seconds:
                return point if later >= FIRST_MEASURE_REPORTS else None
        return None

    def measured_end(self, ended_at: float) -> tuple[float, float, float] | None:
        """What the render's end took, once it ended at ``ended_at``: the seconds a repeat of
        the hold (over all of them the clock measured), the seconds of the close (after the
        last report, less the repeats still to go then) and the new frames' seconds a unit of
        weight (as the clock measured them when the repeats began). None without a hold of
        :data:`MEASURED_REPEATS`."""
        if not self._in_repeats or self._last is None or self._frame_rate <= 0:
            return None
        first, last = self._in_repeats[0], self._last
        frames = self._repeats_done(last) - self._repeats_done(first)
        seconds, least_frames = MEASURED_REPEATS
        if frames < least_frames or last[0] - first[0] < seconds / 2:
            return None
        per_frame = (last[0] - first[0]) / frames
        close = ended_at - last[0] - per_frame * (self.frames_total - self._repeats_done(last))
        return per_frame, max(close, 0.0), self._frame_rate

    @property
    def new_frame_reports(self) -> list[tuple[float, int, int]]:
        """The reports (:attr:`last_report`'s form) before the hold's repeats began."""
        return list(self._before_repeats)

    def ends_at(self) -> float | None:
        """When the render should end, on the reports' clock; None before the first report."""
        left = self.seconds_left()
        if left is None or self._last is None:
            return None
        return self._last[0] + left


#: How many of a format's latest renders :class:`LearnedCosts` takes the median of (on a
#: shared machine a burst of load slows one render: one render's measure alone was worse
#: than none; see ``bench/eta.py``). Five renders of each format of the issue's job, one
#: worker learning in turn from :data:`COSTS` taken from another recording: the renders'
#: median on target at a quarter, half and three quarters of the frames for every format,
#: and at every step of 2.5% from a quarter on (660 of 660, two recordings).
LEARNED_RENDERS = 5
#: The ``base`` and ``reach`` that :func:`fit_new_frames` tries.
FIT_BASES = tuple(k / 20 for k in range(1, 21))
FIT_REACHES = tuple(k / 8 for k in range(9))
#: The costs :class:`LearnedCosts` measures (``ahead`` and ``drain`` stay as fitted).
LEARNED = ("base", "reach", "repeat", "finish")
#: Fewer reports of new frames than this, or spanning fewer seconds, fit nothing: in a
#: render shorter than that the start and the encoder's queue outweigh the frames' costs.
FIT_LEAST = (10, 5.0)


def cost_key(spec: Mapping[str, Any]) -> str:
    """What a job's renders are learned by (its stored spec mapping): the format, as
    :data:`COSTS` names it with a codec that is not the format's first (``mp4/hevc``, not
    ``mp4/h264``), and the encoder's preset when one is asked for (``mp4@veryslow``)."""
    fmt, codec, preset = str(spec.get("format")), spec.get("codec"), spec.get("preset")
    kind = OUTPUT_FORMATS.get(fmt)
    key = f"{fmt}/{codec}" if codec and (kind is None or codec != kind.codecs[0]) else fmt
    return f"{key}@{preset}" if preset else key


def fit_new_frames(
    parts: FrameParts, reports: Sequence[tuple[float, int, int]], costs: FrameCosts
) -> tuple[float, float, float] | None:
    """The ``base`` and ``reach`` (of :data:`FIT_BASES`, :data:`FIT_REACHES`) with which a
    finished render's reports of new frames (``(time, frames counted, frames handed over)``)
    lie nearest a straight line in the work done (least squares, the start its intercept),
    and that line's seconds a unit of weight; the rest of ``costs`` as they are. None when
    the reports are too few (:data:`FIT_LEAST`) or no skew frame shows a flat background
    (over an image every new frame weighs alike)."""
    import numpy as np  # here only: the API process never needs it for the ETA

    least_reports, least_seconds = FIT_LEAST
    if len(reports) < least_reports or reports[-1][0] - reports[0][0] < least_seconds:
        return None
    kinds = np.array(parts.kinds)
    skew = kinds == "skew"
    if not skew.any():
        return None
    base, mix = (a.ravel()[:, None] for a in np.meshgrid(FIT_BASES, FIT_REACHES))
    shown = mix * np.array(parts.reach) + (1 - mix) * np.array(parts.cover)
    weights = (
        costs.repeat * (kinds == "repeat")
        + base * (kinds == "lead")
        + (kinds == "whole")
        + skew * (base + (1 - base) * shown)
    )
    done_by = np.concatenate([np.zeros((len(weights), 1)), np.cumsum(weights, axis=1)], axis=1)
    times, counted, handed = (np.array(column) for column in zip(*reports, strict=True))
    work = done_by[:, counted] + costs.ahead * (done_by[:, handed] - done_by[:, counted])
    times = times - times.mean()
    work = work - work.mean(axis=1, keepdims=True)
    along = (work * times).sum(axis=1)
    spread = (work * work).sum(axis=1)
    residual = (times * times).sum() - along**2 / np.maximum(spread, 1e-12)
    best = int(np.argmin(residual))
    if spread[best] <= 1e-12 or along[best] <= 0:
        return None
    return float(base[best, 0]), float(mix[best, 0]), float(along[best] / spread[best])


class LearnedCosts:
    """The costs of each format as this worker's own renders measure them.

    What a format's frames cost beside each other depends on the machine: :data:`COSTS`
    belong to the one they were measured on (WebP's ``base`` was 0.15 on a machine half as
    fast as the one it is 0.05 on, and there its ETA at a quarter of the frames was 26%
    short), and it drifts with the load. So each finished render is measured
    (:meth:`learn`): its new frames' ``base`` and ``reach`` (:func:`fit_new_frames`), and its
    hold's ``repeat`` and close's ``finish`` in units of that fit's seconds a unit of weight
    (:meth:`RenderClock.measured_end`). A format's next render takes the median of its latest
    :data:`LEARNED_RENDERS` of each; ``ahead`` and ``drain`` (the encoder's queue) stay as
    fitted. A format not rendered yet takes :data:`COSTS`. One per worker process, kept by the
    worker in its host's scratch folder between runs (:meth:`to_mapping`, :meth:`from_mapping`).
    """

    def __init__(self, keep: int = LEARNED_RENDERS) -> None:
        self._keep = keep
        self._seen: dict[str, dict[str, collections.deque[float]]] = {}

    def to_mapping(self) -> dict[str, dict[str, list[float]]]:
        """What was learned, as JSON can hold it: ``{key: {cost: [latest values]}}``."""
        return {
            key: {name: list(kept) for name, kept in seen.items()}
            for key, seen in self._seen.items()
        }

    @classmethod
    def from_mapping(cls, data: object, keep: int = LEARNED_RENDERS) -> LearnedCosts:
        """The :meth:`to_mapping` of an earlier process; what is not a finite, non-negative
        value of a cost of :data:`LEARNED` is left out."""
        learned = cls(keep)
        for key, seen in data.items() if isinstance(data, dict) else ():
            for name, values in seen.items() if isinstance(seen, dict) else ():
                kept = [
                    float(v)
                    for v in (values if isinstance(values, list) else ())
                    if isinstance(v, int | float)
                    and not isinstance(v, bool)
                    and math.isfinite(v)
                    and v >= 0
                ]
                if name in LEARNED and kept:
                    learned._seen.setdefault(str(key), {})[name] = collections.deque(
                        kept[-keep:], maxlen=keep
                    )
        return learned

    def costs_of(self, spec: Mapping[str, Any]) -> FrameCosts:
        """The costs for a job's next render (its stored spec mapping)."""
        fitted = costs_of(spec)
        seen = self._seen.get(cost_key(spec))
        if not seen:
            return fitted
        return replace(fitted, **{name: statistics.median(kept) for name, kept in seen.items()})

    def learn(self, spec: Mapping[str, Any], clock: RenderClock, ended_at: float) -> bool:
        """Keep what a finished render measured (its job's spec mapping, its clock, when it
        ended on the clock's time); whether it measured anything."""
        costs = self.costs_of(spec)
        learned: dict[str, float] = {}
        shape = None
        if clock.parts is not None:
            shape = fit_new_frames(clock.parts, clock.new_frame_reports, costs)
        if shape is not None:
            learned["base"], learned["reach"] = shape[0], shape[1]
        end = clock.measured_end(ended_at)
        if end is not None:
            per_repeat, close, rate = end
            rate = shape[2] if shape is not None else rate
            learned["repeat"], learned["finish"] = per_repeat / rate, close / rate
        if learned:
            kept = self._seen.setdefault(cost_key(spec), {})
            for name, value in learned.items():
                kept.setdefault(name, collections.deque(maxlen=self._keep)).append(value)
        return bool(learned)
