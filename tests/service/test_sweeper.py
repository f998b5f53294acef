"""The sweeper against a real SQLite job table and SqliteHuey queue: expired leases come
back, a job that kills its worker every time ends failed, stale queued jobs are enqueued."""

from __future__ import annotations

import time
from typing import Any

from service.queue import JobQueue
from service.settings import Settings
from service.store import JobStore
from service.sweeper import Sweeper, requeue_queued, sweep_once
from service.worker import JobRunner


def _expire(store: JobStore, job_id: str, owner: str, wait_for: Any) -> None:
    """Claim the job with a lease that is already over (a worker that died at once)."""
    assert store.claim(job_id, owner, lease_seconds=0.001) is not None
    wait_for(
        lambda: (store.get(job_id).lease_expires_at or 0) < time.time(),
        timeout=5,
        what="the lease to expire",
    )


def _queued_ids(queue: JobQueue) -> list[str]:
    ids = []
    while (task := queue.huey.dequeue()) is not None:
        ids.append(task.args[0])
    return ids


def test_expired_lease_is_requeued_and_enqueued(
    store: JobStore,
    job_queue: JobQueue,
    settings: Settings,
    make_job: Any,
    make_image: Any,
    wait_for: Any,
) -> None:
    job = make_job(make_image("fg.png", 32, 24), {"frames": 2, "hold": 0})
    _expire(store, job.id, "dead:1:a", wait_for)

    result = sweep_once(store, job_queue, settings)

    assert (result.requeued, result.failed) == ([job.id], [])
    requeued = store.get(job.id)
    assert requeued is not None
    assert (requeued.status, requeued.lease_owner, requeued.attempts) == ("queued", None, 1)
    assert _queued_ids(job_queue) == [job.id]
    # A worker picks it up again: the second attempt runs it to the end.
    runner = JobRunner(settings, store=store, queue=job_queue)
    assert runner.run(job.id) == "succeeded"
    assert store.get(job.id).attempts == 2


def test_a_live_lease_is_left_alone(
    store: JobStore, job_queue: JobQueue, settings: Settings, make_job: Any, make_image: Any
) -> None:
    job = make_job(make_image("fg.png", 32, 24), {"frames": 2, "hold": 0})
    assert store.claim(job.id, "alive:1:a", lease_seconds=60) is not None

    assert sweep_once(store, job_queue, settings).requeued == []
    assert store.get(job.id).status == "running"
    assert job_queue.depth() == 0


def test_a_job_that_kills_its_worker_every_time_ends_failed(
    store: JobStore,
    job_queue: JobQueue,
    settings: Settings,
    make_job: Any,
    make_image: Any,
    wait_for: Any,
) -> None:
    job = make_job(make_image("fg.png", 32, 24), {"frames": 2, "hold": 0}, max_attempts=3)
    outcomes = []
    for attempt in range(1, 4):
        _expire(store, job.id, f"dead:{attempt}:a", wait_for)
        result = sweep_once(store, job_queue, settings)
        outcomes.append((result.requeued, result.failed))

    assert outcomes == [([job.id], []), ([job.id], []), ([], [job.id])]
    failed = store.get(job.id)
    assert failed is not None
    assert (failed.status, failed.attempts) == ("failed", 3)
    assert failed.error is not None and failed.error["type"] == "worker-lost"
    assert "3 attempts" in failed.error["detail"]
    # Nothing can claim it any more, and further sweeps leave it failed.
    assert store.claim(job.id, "late:1:a", lease_seconds=60) is None
    assert sweep_once(store, job_queue, settings).requeued == []
    assert store.get(job.id).status == "failed"


def test_stale_queued_job_is_enqueued_again_and_a_fresh_one_is_not(
    store: JobStore,
    job_queue: JobQueue,
    settings: Settings,
    make_job: Any,
    make_image: Any,
    wait_for: Any,
) -> None:
    image = make_image("fg.png", 32, 24)
    stale = make_job(image, {"frames": 2, "hold": 0})
    quick = settings.model_copy(update={"requeue_after_seconds": 1.0})
    wait_for(
        lambda: time.time() - store.get(stale.id).enqueued_at > 1.0,
        timeout=5,
        what="the job to go stale",
    )
    fresh = make_job(image, {"frames": 2, "hold": 0})

    result = sweep_once(store, job_queue, quick)

    assert result.requeued == [stale.id]
    assert _queued_ids(job_queue) == [stale.id]
    assert store.get(stale.id).status == "queued"
    # Stamped again: the next sweep waits another requeue_after_seconds.
    assert stale.id not in sweep_once(store, job_queue, quick).requeued
    assert store.get(fresh.id).status == "queued"


def test_requeue_queued_enqueues_every_queued_job_of_the_table(
    store: JobStore, job_queue: JobQueue, make_job: Any, make_image: Any
) -> None:
    image = make_image("fg.png", 32, 24)
    queued = [make_job(image, {"frames": 2, "hold": 0}).id for _ in range(3)]
    running = make_job(image, {"frames": 2, "hold": 0})
    assert store.claim(running.id, "alive:1:a", lease_seconds=60) is not None
    canceled = make_job(image, {"frames": 2, "hold": 0})
    assert store.cancel(canceled.id)

    assert requeue_queued(store, job_queue) == 3
    assert _queued_ids(job_queue) == queued


def test_sweeper_ticks_sweep_at_once_then_every_sweep_seconds(
    store: JobStore,
    job_queue: JobQueue,
    settings: Settings,
    make_job: Any,
    make_image: Any,
    wait_for: Any,
) -> None:
    job = make_job(make_image("fg.png", 32, 24), {"frames": 2, "hold": 0})
    sweeper = Sweeper(settings.model_copy(update={"sweep_seconds": 0.3}))
    try:
        assert sweeper.tick() is not None  # the first tick sweeps
        assert sweeper.tick() is None  # not due yet
        _expire(store, job.id, "dead:1:a", wait_for)
        result = wait_for(sweeper.tick, timeout=10, what="the next sweep")
    finally:
        sweeper.close()
    assert result.requeued == [job.id]
    assert store.get(job.id).status == "queued"
    assert _queued_ids(job_queue) == [job.id]


def test_an_empty_queue_is_refilled_with_the_oldest_queued_jobs_up_to_the_workers(
    store: JobStore,
    job_queue: JobQueue,
    settings: Settings,
    make_job: Any,
    make_image: Any,
    wait_for: Any,
) -> None:
    # Queued jobs without a task (make_job enqueues none): what a Redis flush leaves.
    image = make_image("fg.png", 32, 24)
    jobs = [make_job(image, {"frames": 2, "hold": 0}).id for _ in range(3)]
    slow = settings.model_copy(update={"sweep_seconds": 60, "requeue_after_seconds": 60})
    clock = [0.0]
    sweeper = Sweeper(slow, store=store, queue=job_queue, workers=2, clock=lambda: clock[0])
    sweeper.tick()  # the first sweep (nothing is stale yet)
    assert job_queue.depth() == 0
    clock[0] += 1.0  # a refill is due every REFILL_SECONDS
    assert sweeper.tick() is None
    # As many tasks as workers, oldest first; the queue is not empty any more, so the next
    # refill adds nothing until those are taken.
    assert job_queue.depth() == 2
    clock[0] += 1.0
    sweeper.tick()
    assert _queued_ids(job_queue) == jobs[:2]
    clock[0] += 1.0
    sweeper.tick()
    assert _queued_ids(job_queue) == jobs[:2]  # still queued in the table: a claim decides
