"""What a worker process does with one job id: claim, render with a heartbeat, publish, finish.

The job table carries the delivery guarantee (huey forgets a task once a worker takes it):

1. **Claim** with the store's conditional update. No row changed means another worker has
   the job, or it is finished or canceled: return quietly.
2. **Render** through :func:`engine.pipeline.render_overture` into an attempt folder under
   :attr:`JobFiles.work_dir`, while a heartbeat thread renews the lease and writes progress.
   ``should_stop`` asks the table (cheaply, at most every :data:`STOP_CHECK_SECONDS`) whether
   the lease is still ours, so a cancel stops the render within a frame or two.
3. **Publish** by handing every output to the storage (:mod:`service.storage`: renamed into
   the files folder, or uploaded to the bucket with its Content-Type and Content-Disposition),
   then mark the job succeeded with its ``output``; the API never sees ``succeeded`` before
   every object exists whole.

With objects in a bucket (``Settings.storage_url`` ``s3://...``) an attempt works in the
process's own scratch folder (``Settings.scratch_dir``): the inputs are copied there first,
and nothing is shared with other hosts but the bucket.

A render that raises ends the job failed with ``{"type", "detail"}``
(:func:`service.errors.job_error`: the slug and a sentence for the user); it never stays
running.
A worker interrupted by SIGTERM (huey raises KeyboardInterrupt in the task and sends
``SIGNAL_INTERRUPTED``) gives the job back with :meth:`JobStore.release` and enqueues it
again at once (an interrupt Python dropped is raised again by the render's stop check:
:class:`InterruptLatch`); a worker killed outright is recovered by the sweeper when its lease
expires.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import logging
import os
import resource
import shutil
import signal
import socket
import threading
import time
import uuid
from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING, Any

import sqlalchemy as sa

from engine.errors import EngineError, RenderCanceled
from engine.media.formats import poster_format
from service.errors import job_error
from service.eta import DEFAULT_ASPECT, LearnedCosts, RenderClock
from service.files import JobFiles, job_key, job_prefix
from service.jobspec import JobRequest
from service.media_types import content_disposition, media_type_of, video_filename
from service.queue import JobQueue
from service.settings import Settings
from service.storage import Storage, open_storage
from service.store import JobRecord, JobStore
from service.webvtt import VTT_NAME, track_of

if TYPE_CHECKING:
    from engine.pipeline import RenderResult
    from engine.spec import OvertureSpec

logger = logging.getLogger("overture.worker")

# How often should_stop may ask the table whether the job is still ours: a cancel is seen
# within this (a frame or two), while a frame of a few milliseconds does not pay a query each.
STOP_CHECK_SECONDS = 0.05
# Progress is written at least this often while it changes (the lease at heartbeat_seconds).
PROGRESS_SECONDS = 0.5
# The final state change (succeed / fail) is retried when the database does not answer, with
# a pause doubling from the first to the longest, for as long as the lease lasts: a render
# that finished during a database blip must not be thrown away (or, worse, failed).
FINAL_RETRY_FIRST_SECONDS = 0.05
FINAL_RETRY_MAX_SECONDS = 1.0
# What "the database does not answer" raises: unreachable, dropped connection, a lock held
# too long, a pool with no connection to give. Other errors are bugs and are not retried.
TRANSIENT_DB_ERRORS: tuple[type[Exception], ...] = (
    sa.exc.OperationalError,
    sa.exc.InterfaceError,
    sa.exc.TimeoutError,
)


# An attempt's copies of the inputs, under its folder (never published).
INPUTS = "inputs"
# Uploads of one job's outputs at once, to a bucket.
UPLOAD_THREADS = 8


def worker_name() -> str:
    """A lease owner unique to one attempt: host and pid (to find the process) and a nonce."""
    return f"{socket.gethostname()}:{os.getpid()}:{uuid.uuid4().hex[:8]}"


# glibc's mallopt(M_ARENA_MAX, n): each thread's malloc arena reserves 64 MiB of address
# space; under an address-space limit two arenas leave the limit to the data.
_M_ARENA_MAX = -8


def limit_memory(limit: int | None) -> int | None:
    """Cap this process's address space at ``limit`` bytes (``RLIMIT_AS``, soft limit; the hard
    limit is left as it is) and return the soft limit now in force. None: no change.

    Called by each worker process as it starts (:func:`service.runner._worker_started`, with
    ``Settings.worker_memory_bytes``). The limit passes to every ffmpeg the worker starts
    (resource limits are inherited through fork and exec), each of which gets the same cap on
    its own address space. A render that would pass it fails with ``MemoryError`` (Python's,
    or ffmpeg's "Cannot allocate memory": ``resources-exhausted``, see :func:`job_error`):
    that job fails, the worker and the host go on.
    """
    if limit is None:
        return None
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    if hard != resource.RLIM_INFINITY:
        limit = min(limit, hard)
    with contextlib.suppress(OSError, AttributeError):  # not glibc: arenas as they are
        ctypes.CDLL(None).mallopt(_M_ARENA_MAX, 2)
    # The same for ffmpeg (x264's threads): it reads the variable at start.
    os.environ.setdefault("MALLOC_ARENA_MAX", "2")
    resource.setrlimit(resource.RLIMIT_AS, (limit, hard))
    return resource.getrlimit(resource.RLIMIT_AS)[0]


def warm_up() -> None:
    """Render a tiny overture so that the engine's compiled kernels are loaded before the
    first job (a worker process would otherwise pay it on the first job it takes)."""
    import tempfile

    import numpy as np

    from engine.media import encode_still
    from engine.pipeline import render_overture
    from engine.spec import OvertureSpec

    image = encode_still(np.full((8, 8, 3), 128, np.uint8), "jpeg")
    with tempfile.TemporaryDirectory(prefix="overture-warm-up-") as folder:
        render_overture(image, Path(folder) / "frames", OvertureSpec(frames=2, hold=1))


def frame_aspect(spec: OvertureSpec, foreground: Path, background: Path | None) -> float:
    """The frames' width over their height (:func:`engine.fit.output_size`), from the
    images' headers (read alone: the render reads the files whole itself);
    :data:`service.eta.DEFAULT_ASPECT` when one can't be read (the render then says why)."""
    from engine.fit import output_size
    from engine.media import peek_image

    def header(path: Path) -> tuple[int, int]:
        with path.open("rb") as file:
            info = peek_image(file)
        return info.width, info.height

    try:
        fg = header(foreground)
        bg_size = None if background is None else header(background)
        width, height = output_size(fg, bg_size, spec)
    except (EngineError, OSError, ValueError):
        return DEFAULT_ASPECT
    return width / height if height > 0 else DEFAULT_ASPECT


class Heartbeat(threading.Thread):
    """Renews the lease and writes progress while the render runs in the main thread.

    Writes when progress changed (at most every :data:`PROGRESS_SECONDS`) and at least every
    ``heartbeat_seconds``. A heartbeat that changes no row sets :attr:`lost`: the job was
    canceled or another worker took it over.
    """

    def __init__(self, store: JobStore, job_id: str, owner: str, settings: Settings) -> None:
        super().__init__(name=f"heartbeat-{job_id[:8]}", daemon=True)
        self.store = store
        self.job_id = job_id
        self.owner = owner
        self.lease_seconds = settings.lease_seconds
        self.heartbeat_seconds = settings.heartbeat_seconds
        self.frames_done = 0
        self.frames_total: int | None = None
        # The render's clock (set before it starts), which gives the ETA written with progress.
        self.clock: RenderClock | None = None
        self.lost = threading.Event()
        self._stopped = threading.Event()
        # When the lease was last renewed (the claim just made it): it holds until then +
        # lease_seconds, the time the final state change may take retrying.
        self.renewed = time.monotonic()

    def lease_left(self) -> float:
        """Seconds until the lease expires, as far as this worker knows."""
        return self.renewed + self.lease_seconds - time.monotonic()

    def progress(self, frames_done: int, frames_total: int) -> None:
        # Two attribute stores: the thread reads them as a pair at its next beat.
        self.frames_total = frames_total
        self.frames_done = frames_done
        if self.clock is not None:
            self.clock.report(frames_done, time.monotonic())

    def sent(self, frames_sent: int) -> None:
        """The render handed ``frames_sent`` frames to the encoder (its count lags those)."""
        if self.clock is not None:
            self.clock.sent(frames_sent, time.monotonic())

    def eta_at(self) -> float | None:
        """When the render should end, by :attr:`clock`, on the store's clock (wall time)."""
        ends = self.clock.ends_at() if self.clock is not None else None
        return None if ends is None else time.time() + (ends - time.monotonic())

    def run(self) -> None:
        written: tuple[int, int | None] = (0, None)
        last = time.monotonic()
        interval = min(self.heartbeat_seconds, PROGRESS_SECONDS)
        while not self._stopped.wait(interval):
            snapshot = (self.frames_done, self.frames_total)
            if snapshot == written and time.monotonic() - last < self.heartbeat_seconds:
                continue
            try:
                held = self.store.heartbeat(
                    self.job_id,
                    self.owner,
                    self.lease_seconds,
                    frames_done=snapshot[0],
                    frames_total=snapshot[1],
                    eta_at=self.eta_at(),
                )
            except Exception:
                # The lease has slack for a missed beat or two; the next one retries.
                logger.exception("heartbeat of job %s failed", self.job_id)
                continue
            written, last = snapshot, time.monotonic()
            if held:
                self.renewed = last
            else:
                self.lost.set()
                return

    def stop(self) -> None:
        self._stopped.set()
        if self.is_alive() and threading.current_thread() is not self:
            self.join()


class JobRunner:
    """Runs jobs in one worker process (the huey task handler).

    The store and the queue are made on first use in the process that runs jobs, so a
    runner built in the consumer before it forks shares no connection with its workers.
    """

    def __init__(
        self, settings: Settings, *, store: JobStore | None = None, queue: JobQueue | None = None
    ) -> None:
        self.settings = settings
        self._store = store
        self._queue = queue
        self._storage: Storage | None = None
        self._pid = os.getpid()
        # job id -> lease owner of the attempt running here (read by on_interrupted).
        self.running: dict[str, str] = {}
        self.interrupt = InterruptLatch()
        self._costs: LearnedCosts | None = None

    # -- resources, per process -------------------------------------------------------------

    def _fresh(self) -> None:
        if os.getpid() != self._pid:
            self._pid = os.getpid()
            self._store = None
            self._queue = None
            self._storage = None
            self._costs = None
            self.running = {}

    @property
    def store(self) -> JobStore:
        self._fresh()
        if self._store is None:
            self._store = JobStore.from_url(self.settings.resolved_database_url)
        return self._store

    @property
    def queue(self) -> JobQueue:
        self._fresh()
        if self._queue is None:
            self._queue = JobQueue(self.settings)
        return self._queue

    @property
    def storage(self) -> Storage:
        self._fresh()
        if self._storage is None:
            self._storage = open_storage(self.settings)
        return self._storage

    @property
    def costs(self) -> LearnedCosts:
        """What this host's renders measured of each format's costs (for the ETA): read from
        :data:`LEARNED_COSTS` in the scratch folder at the first job, written after each."""
        self._fresh()
        if self._costs is None:
            self._costs = read_learned_costs(self.settings.scratch_path / LEARNED_COSTS)
        return self._costs

    # -- one job ----------------------------------------------------------------------------

    def run(self, job_id: str) -> str:
        """Run one job; returns what happened: ``succeeded``, ``failed``, ``canceled``,
        ``lost`` (another worker took over), ``skipped`` (not claimable here) or
        ``unrecorded`` (the database did not answer the final state change within the lease:
        the sweeper gives the job another attempt)."""
        owner = worker_name()
        store = self.store
        self.running[job_id] = owner
        self.interrupt.arm()
        interrupted = False
        try:
            job = store.claim(job_id, owner, self.settings.lease_seconds)
            if job is None:
                logger.debug("job %s is not claimable (taken, finished or canceled)", job_id)
                return "skipped"
            logger.info("job %s: attempt %d by %s", job_id, job.attempts, owner)
            return self._attempt(job, owner)
        except KeyboardInterrupt:
            # on_interrupted (huey's SIGNAL_INTERRUPTED) still needs the owner to release.
            interrupted = True
            raise
        finally:
            if not interrupted:
                self.running.pop(job_id, None)

    def _attempt(self, job: JobRecord, owner: str) -> str:
        from engine.pipeline import render_overture

        files = JobFiles(self.settings.files_path, job.id)
        storage = self.storage
        # Local files: the attempt beside the job's folder, so publishing is a rename. Objects:
        # this process's own scratch folder.
        work_dir = (
            self.settings.scratch_path / "jobs" / job.id if storage.remote else files.work_dir
        )
        attempt = work_dir / f"attempt-{job.attempts}-{owner.rsplit(':', 1)[-1]}"
        heartbeat = Heartbeat(self.store, job.id, owner, self.settings)
        stop = _StopCheck(self.store, job.id, owner, heartbeat, self.interrupt)
        started = time.monotonic()
        published = False
        heartbeat.start()
        try:
            # Leftovers of an attempt whose worker was killed: nobody else holds this job now.
            shutil.rmtree(work_dir, ignore_errors=True)
            attempt.mkdir(parents=True)
            request = JobRequest.from_mapping(job.spec)

            def local(name: str) -> Path:
                # The input as a local file: the files folder's own, or a copy in scratch.
                return storage.fetch(job_key(job.id, name), attempt / INPUTS / Path(name).name)

            video = attempt / files.video_path(request.output.format).name
            # A sequence's later images follow the first, in the order they were sent.
            foregrounds = [
                local(name) for name in (job.inputs["foreground"], *job.inputs.get("sequence", ()))
            ]
            background = local(job.inputs["background"]) if job.inputs.get("background") else None
            clock = heartbeat.clock = RenderClock.for_job(
                job.spec,
                job.frames_total,
                started,
                images=len(foregrounds),
                aspect=frame_aspect(request.spec, foregrounds[0], background),
                background=background is not None,
                costs=self.costs.costs_of(job.spec),
            )
            result = render_overture(
                foregrounds,
                video,
                request.spec,
                request.output,
                background=background,
                thumbnails=attempt / files.thumbnails_dir.name,
                poster=attempt / files.poster_path(poster_format(request.spec.transparent)).name,
                on_progress=heartbeat.progress,
                on_sent=heartbeat.sent,
                should_stop=stop,
                max_image_pixels=self.settings.max_image_pixels,
            )
            self._learn_costs(job, clock)
            output = self._publish(job.id, attempt, result, job.inputs.get("foreground_name"))
            published = True
            render_seconds = time.monotonic() - started
            done = self._record(
                job.id,
                heartbeat,
                "success",
                lambda: self.store.succeed(job.id, owner, output, render_seconds=render_seconds),
            )
            if done is None:
                return "unrecorded"
            if done:
                logger.info("job %s succeeded in %.2fs", job.id, render_seconds)
                return "succeeded"
            return self._stopped(job.id)
        except RenderCanceled:
            return self._stopped(job.id)
        except Exception as exc:
            if published:
                # The outputs are in place: such a job is never marked failed. Whatever went
                # wrong after publishing (the database away for the whole lease) leaves it to
                # the lease: the sweeper gives it another attempt.
                logger.exception("job %s: rendered, but its state could not be read", job.id)
                return "unrecorded"
            error = job_error(exc)
            if error["type"] == "storage-full":
                logger.warning("job %s failed: the disk is full (%s)", job.id, exc)
            elif isinstance(exc, EngineError):
                logger.info("job %s failed: %s", job.id, exc)
            else:
                logger.exception("job %s failed unexpectedly", job.id)
            # The partial files go before the failure is written: on a full disk they are
            # the room a job table on the same disk (SQLite) needs to record it. A failure
            # recorded is final: the job is not retried (a full disk would fail it again).
            shutil.rmtree(attempt, ignore_errors=True)
            done = self._record(
                job.id, heartbeat, "failure", lambda: self.store.fail(job.id, owner, error)
            )
            return "unrecorded" if done is None else "failed"
        finally:
            heartbeat.stop()
            shutil.rmtree(attempt, ignore_errors=True)
            _remove_if_empty(work_dir)

    def _learn_costs(self, job: JobRecord, clock: RenderClock) -> None:
        """Keep what the finished render measured of its format's costs (for the next ETA);
        a measure that fails is logged, never the job's failure."""
        try:
            if self.costs.learn(job.spec, clock, time.monotonic()):
                write_learned_costs(self.settings.scratch_path / LEARNED_COSTS, self.costs)
        except OSError as exc:  # a full disk: the job goes on to be published or fail as such
            logger.warning("job %s: the learned ETA costs could not be kept: %s", job.id, exc)
        except Exception:
            logger.exception("job %s: its render's costs could not be measured", job.id)

    def _record(
        self, job_id: str, heartbeat: Heartbeat, what: str, write: Callable[[], bool]
    ) -> bool | None:
        """Run the final state change ``write`` (the store's succeed or fail), retrying with
        backoff while the database does not answer and the lease lasts (the heartbeat goes on
        renewing it meanwhile when it can). Returns what ``write`` returned (False: the job is
        no longer ours), or None when the lease ran out first: the job stays running under it
        and the sweeper takes it back when it expires."""
        pause = FINAL_RETRY_FIRST_SECONDS
        tries = 0
        while True:
            tries += 1
            try:
                done = write()
            except TRANSIENT_DB_ERRORS as exc:
                if heartbeat.lease_left() <= pause:
                    logger.error(
                        "job %s: could not record its %s within the lease (%d tries): %s",
                        job_id,
                        what,
                        tries,
                        exc,
                    )
                    return None
                logger.warning(
                    "job %s: could not record its %s (%s); retrying in %.2fs",
                    job_id,
                    what,
                    type(exc).__name__,
                    pause,
                )
                time.sleep(pause)  # a back-off between tries, not a synchronisation
                pause = min(pause * 2, FINAL_RETRY_MAX_SECONDS)
                continue
            if tries > 1:
                logger.info("job %s: %s recorded after %d tries", job_id, what, tries)
            return done

    def _publish(
        self, job_id: str, attempt: Path, result: RenderResult, foreground_name: str | None
    ) -> dict[str, Any]:
        """Hand the attempt's outputs to the storage under the job's keys; return the job's
        ``output``: the render's :meth:`~engine.pipeline.RenderResult.to_mapping` (its paths
        relative to the job folder, as they are now stored) and the video's size in bytes.

        Every file the render wrote goes, whatever it is (video, thumbnails, sprite, poster),
        each with the Content-Type of its name; the video with ``attachment`` and its download
        name. With objects, the sprite's WebVTT track is stored too (the API redirects to it
        like to the other files). Uploads run a few at a time: a job has a thumbnail a
        frame."""
        output = result.to_mapping(relative_to=attempt)
        size = Path(result.output).stat().st_size
        storage = self.storage
        if storage.remote:
            track = track_of(job_id, output)
            if track is not None:
                (attempt / VTT_NAME).write_text(track, encoding="utf-8")
        video_name = output["video"]
        outputs = sorted(
            path
            for path in attempt.rglob("*")
            if path.is_file() and path.relative_to(attempt).parts[0] != INPUTS
        )

        def put(path: Path) -> None:
            name = path.relative_to(attempt).as_posix()
            disposition = (
                content_disposition(
                    "attachment", video_filename(job_id, output["format"], foreground_name)
                )
                if name == video_name
                else "inline"
            )
            storage.put_file(
                job_key(job_id, name),
                path,
                content_type=media_type_of(name, output["format"] if name == video_name else None),
                disposition=disposition,
                move=True,
            )

        if storage.remote:
            with ThreadPoolExecutor(UPLOAD_THREADS, thread_name_prefix="upload") as pool:
                list(pool.map(put, outputs))
        else:
            for path in outputs:
                put(path)
        return {**output, "bytes": size}

    def _stopped(self, job_id: str) -> str:
        """The lease is no longer ours: canceled, or taken over after it expired."""
        job = self.store.get(job_id)
        if job is not None and job.status == "canceled":
            # A canceled job never runs again: every object of it goes (the API removed the
            # inputs already; what this attempt published meanwhile goes now).
            logger.info("job %s canceled; its files are removed", job_id)
            try:
                self.storage.delete_prefix(job_prefix(job_id))
            except Exception:
                logger.exception("could not remove the objects of canceled job %s", job_id)
            return "canceled"
        logger.warning("job %s: lease lost to another worker; stopping this attempt", job_id)
        return "lost"

    # -- huey hooks -------------------------------------------------------------------------

    def latch_interrupts(self) -> None:
        """A worker process's startup hook (after huey set its SIGTERM handler): see
        :class:`InterruptLatch`."""
        self.interrupt.install()

    def on_interrupted(self, signal: str, task: Any) -> None:
        """huey's ``SIGNAL_INTERRUPTED`` (the worker got SIGTERM mid-task): give the job back
        without counting the attempt and enqueue it again, so another worker starts it now."""
        job_id = task.args[0] if getattr(task, "args", None) else None
        owner = self.running.pop(job_id, None) if job_id else None
        if job_id is None or owner is None:
            return
        try:
            if self.store.release(job_id, owner):
                self.queue.enqueue(job_id)
                logger.info("job %s released and re-enqueued (worker shutting down)", job_id)
        except Exception:
            # The sweeper re-queues it when the lease expires.
            logger.exception("could not release job %s", job_id)


#: The file in the scratch folder (never shared between hosts) that keeps what the host's
#: renders measured of the formats' costs (:class:`service.eta.LearnedCosts`) between runs.
LEARNED_COSTS = "eta-costs.json"


def read_learned_costs(path: Path) -> LearnedCosts:
    """The costs learned by earlier worker processes of this host; none (the fitted ones)
    when the file is missing or unreadable."""
    try:
        return LearnedCosts.from_mapping(json.loads(path.read_text(encoding="utf-8")))
    except FileNotFoundError:
        return LearnedCosts()
    except (OSError, ValueError) as exc:
        logger.warning("ignoring the learned ETA costs in %s: %s", path, exc)
        return LearnedCosts()


def write_learned_costs(path: Path, costs: LearnedCosts) -> None:
    """Replace the file of learned costs at once (another worker process of the host may be
    reading it, or writing its own: the last one written is kept)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(f".{path.name}.{os.getpid()}")
    try:
        partial.write_text(json.dumps(costs.to_mapping()), encoding="utf-8")
        os.replace(partial, path)
    finally:
        partial.unlink(missing_ok=True)


class InterruptLatch:
    """Keeps huey's interrupt of the running job until the render sees it.

    huey's SIGTERM handler in a worker process raises KeyboardInterrupt in the running task.
    Python drops an exception raised where nothing can catch it: in an at-fork hook (the
    encoder is started with a ``preexec_fn``, so logging's hook runs in this process as it
    forks) or in a ``__del__``. The render then went on to its end while the consumer waited,
    and was killed at the shutdown's bound. :meth:`install` wraps huey's handler to note the
    signal; the render's stop check (:class:`_StopCheck`) raises it again. :meth:`arm` forgets
    a signal from before the job (huey's handler raises nothing between tasks either).
    """

    def __init__(self) -> None:
        self.requested = False

    def install(self) -> None:
        """Note every SIGTERM, then run the handler there was (huey's)."""
        previous = signal.getsignal(signal.SIGTERM)

        def on_sigterm(signum: int, frame: Any) -> None:
            self.requested = True
            if callable(previous):
                previous(signum, frame)

        signal.signal(signal.SIGTERM, on_sigterm)

    def arm(self) -> None:
        """A job starts: only a signal from now on interrupts it."""
        self.requested = False

    def raise_if_requested(self) -> None:
        """Raise the interrupt again if a SIGTERM came since :meth:`arm`."""
        if self.requested:
            raise KeyboardInterrupt


class _StopCheck:
    """``should_stop`` for the render: the heartbeat's verdict, or a cheap read of the lease
    at most every :data:`STOP_CHECK_SECONDS`; an interrupt Python dropped is raised again
    (:class:`InterruptLatch`)."""

    def __init__(
        self,
        store: JobStore,
        job_id: str,
        owner: str,
        heartbeat: Heartbeat,
        interrupt: InterruptLatch,
    ) -> None:
        self.store = store
        self.job_id = job_id
        self.owner = owner
        self.heartbeat = heartbeat
        self.interrupt = interrupt
        self._checked = time.monotonic()

    def __call__(self) -> bool:
        self.interrupt.raise_if_requested()
        if self.heartbeat.lost.is_set():
            return True
        now = time.monotonic()
        if now - self._checked < STOP_CHECK_SECONDS:
            return False
        self._checked = now
        try:
            return not self.store.is_held(self.job_id, self.owner)
        except Exception:
            logger.exception("lease check of job %s failed", self.job_id)
            return False


def _remove_if_empty(folder: Path) -> None:
    with contextlib.suppress(OSError):  # not empty: another attempt's, or already gone
        folder.rmdir()
