"""The sweeper: finds jobs nobody is working on and puts them back on the queue.

huey drops a task the moment a worker takes it, so a worker killed mid-job (SIGKILL, OOM,
a lost host) takes the task with it. Every ``sweep_seconds`` the sweeper asks the job table
(:meth:`JobStore.sweep`) for

- running jobs whose lease expired: back to queued and enqueued again, or failed
  (``worker-lost``) once they have used ``max_attempts`` (a job that crashes its worker every
  time ends failed instead of looping);
- queued jobs enqueued more than ``requeue_after_seconds`` ago: enqueued again (their task
  was lost with a queue storage, or never written).

Between sweeps, at most every :data:`REFILL_SECONDS`, it also looks whether the queue is
empty while the job table has queued jobs: their tasks were lost (a Redis restart or flush, a
queue storage replaced), and waiting ``requeue_after_seconds`` would leave every worker idle
meanwhile. It then enqueues the oldest queued jobs, as many as the consumer has workers
(:meth:`Sweeper.refill`), so an idle worker finds them within a second or two. A job whose
task is in fact on its way to a worker (dequeued, not yet claimed) gets a second task, which
costs a failed claim.

Every consumer process runs one, on every host: the store's conditional updates make two
sweeps at once harmless, and an extra task only costs a failed claim.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

from service.files import JobFiles
from service.queue import JobQueue
from service.ratelimit import purge_counters
from service.settings import Settings
from service.store import JobStore

logger = logging.getLogger("overture.sweeper")

# How often an idle consumer asks whether queued jobs lack a task: the pick-up time of jobs
# after their tasks were lost (two cheap reads: the queue's length, then, only when it is
# empty, the oldest queued ids of the table by its status index).
REFILL_SECONDS = 1.0
# Rate-limit counters of windows older than this are deleted (a window is a minute).
COUNTER_KEEP_SECONDS = 3600.0


@dataclass(frozen=True)
class SweepResult:
    """Job ids the sweep enqueued again and job ids it failed."""

    requeued: list[str] = field(default_factory=list)
    failed: list[str] = field(default_factory=list)


def expire_jobs(store: JobStore, settings: Settings) -> list[str]:
    """Retention: delete the files (inputs, video, thumbnails) of finished jobs past their
    ``expires_at`` and mark their rows expired (their outputs answer 410 from then on, as
    they already do once ``expires_at`` passed); delete the rows expired more than
    ``expired_row_seconds`` ago. Files first: a crash in between leaves a row that the next
    sweep deletes the (already gone) files of again. Returns the ids expired now."""
    ids = store.due_to_expire()
    for job_id in ids:
        JobFiles(settings.files_path, job_id).remove()
    store.mark_expired(ids)
    if ids:
        logger.info("retention: deleted the files of %d expired job(s)", len(ids))
    purged = store.purge_expired(settings.expired_row_seconds)
    if purged:
        logger.info("retention: deleted %d expired job row(s)", purged)
    purge_counters(store.engine, time.time() - COUNTER_KEEP_SECONDS)
    return ids


def sweep_once(store: JobStore, queue: JobQueue, settings: Settings) -> SweepResult:
    """One sweep: recover lost and stale jobs, enqueue what the store hands back, expire
    what is past its retention."""
    expire_jobs(store, settings)
    to_enqueue, failed = store.sweep(requeue_after_seconds=settings.requeue_after_seconds)
    for job_id in to_enqueue:
        queue.enqueue(job_id)
    if to_enqueue:
        logger.info("sweep re-enqueued %d job(s): %s", len(to_enqueue), ", ".join(to_enqueue))
    for job_id in failed:
        logger.warning("job %s failed: its worker was lost on every attempt", job_id)
    return SweepResult(requeued=list(to_enqueue), failed=list(failed))


def refill(store: JobStore, queue: JobQueue, workers: int) -> list[str]:
    """When the queue is empty, enqueue up to ``workers`` of the table's oldest queued jobs
    (their tasks were lost, or they would have one in the queue); returns their ids."""
    if queue.depth() > 0:
        return []
    ids = store.queued_ids(limit=workers)
    for job_id in ids:
        queue.enqueue(job_id)
    if ids:
        logger.info(
            "the queue was empty with %d queued job(s) in the table: enqueued %s",
            len(ids),
            ", ".join(ids),
        )
    return ids


def requeue_queued(store: JobStore, queue: JobQueue) -> int:
    """Enqueue every queued job of the table (a starting consumer does this, so a restart
    loses nothing even when the queue storage was lost). Returns how many."""
    ids = store.queued_ids()
    for job_id in ids:
        queue.enqueue(job_id)
    if ids:
        logger.info("enqueued %d queued job(s) found in the job table", len(ids))
    return len(ids)


class Sweeper:
    """Runs :func:`sweep_once` when :meth:`tick` is called and ``settings.sweep_seconds``
    have passed since the last sweep (the first tick sweeps at once), and :func:`refill`
    every :data:`REFILL_SECONDS` for ``workers`` (the consumer's worker count).

    huey's consumer ticks it from its main loop, the thread that also forks the workers:
    a sweep on another thread could hold one of SQLite's process-wide mutexes at the moment
    of a fork, and the forked worker would wait on it forever.
    """

    def __init__(
        self,
        settings: Settings,
        *,
        store: JobStore | None = None,
        queue: JobQueue | None = None,
        clock: Callable[[], float] = time.monotonic,
        workers: int | None = None,
    ) -> None:
        self.settings = settings
        self.store = store or JobStore.from_url(settings.resolved_database_url)
        self.queue = queue or JobQueue(settings)
        self.workers = workers or settings.worker_count
        self._clock = clock
        self._due = clock()
        self._refill_due = clock() + REFILL_SECONDS
        self._refill_failing = False

    def tick(self) -> SweepResult | None:
        """Sweep if it is time; returns the result, or None when not due (or it failed).
        Refills the queue in between when that is due."""
        now = self._clock()
        if now >= self._refill_due and now < self._due:
            self._refill_due = now + REFILL_SECONDS
            self._refill()
        if now < self._due:
            return None
        self._due = now + self.settings.sweep_seconds
        try:
            return sweep_once(self.store, self.queue, self.settings)
        except Exception:
            # The database or the queue is away for a moment: try again next round.
            logger.exception("sweep failed")
            return None

    def _refill(self) -> None:
        try:
            refill(self.store, self.queue, self.workers)
        except Exception:
            # The queue or the database is away: the sweep says so (once a round); here
            # once per outage, as this runs every second.
            if not self._refill_failing:
                logger.warning("queue refill failed", exc_info=True)
            self._refill_failing = True
        else:
            self._refill_failing = False

    def close(self) -> None:
        self.queue.close()
        self.store.close()
