"""The JobStore contract, run against every database it supports (SQLite and PostgreSQL).

As huey's storage tests run one contract against each backend: every test here takes
``job_store``, a migrated :class:`JobStore` on a temporary SQLite file or on a fresh PostgreSQL
schema (the ``postgres`` plugin's ``pg_schema``: skipped when PostgreSQL does not answer,
failed under ``CI``), and must pass on both. Time is the store's ``clock``, moved by hand, so
lease arithmetic is exact and nothing sleeps.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from service.migrate import upgrade
from service.store import (
    Idempotency,
    IdempotencyConflict,
    JobRecord,
    JobStore,
    Quota,
    QuotaExceeded,
    create_db_engine,
    decode_cursor,
)

LEASE = 30.0
SPEC = {"frames": 7, "hold": 3, "format": "mp4"}
INPUTS = {"foreground": "inputs/foreground.png", "background": None}


class Clock:
    """The store's clock: Unix seconds that move only when a test says so."""

    def __init__(self, now: float = 1_700_000_000.0) -> None:
        self.now = now

    def __call__(self) -> float:
        return self.now

    def advance(self, seconds: float) -> None:
        self.now += seconds


@pytest.fixture
def clock() -> Clock:
    return Clock()


@pytest.fixture(params=["sqlite", "postgresql"])
def job_store(request: pytest.FixtureRequest, tmp_path: Path, clock: Clock) -> Iterator[JobStore]:
    if request.param == "sqlite":
        url = f"sqlite:///{tmp_path / 'jobs.db'}"
    else:
        url = request.getfixturevalue("pg_schema").sqlalchemy_url()
    store = JobStore(create_db_engine(url), clock=clock)
    upgrade(store.engine)
    yield store
    store.close()


def create(store: JobStore, **options: Any) -> JobRecord:
    """A queued job of 10 frames, 3 attempts at most; asserts it was created."""
    options.setdefault("frames_total", 10)
    options.setdefault("max_attempts", 3)
    job, created = store.create(SPEC, INPUTS, **options)
    assert created
    return job


def status(store: JobStore, job_id: str) -> str:
    job = store.get(job_id)
    assert job is not None
    return job.status


# -- create, get, delete ----------------------------------------------------------------------


def test_create_stores_a_queued_job_that_get_reads_back(job_store: JobStore, clock: Clock) -> None:
    job = create(job_store, job_id="a" * 32)
    assert job == job_store.get("a" * 32)
    assert (job.status, job.attempts, job.max_attempts) == ("queued", 0, 3)
    assert (job.frames_done, job.frames_total) == (0, 10)
    assert (job.spec, job.inputs) == (SPEC, INPUTS)
    assert job.created_at == job.updated_at == job.enqueued_at == clock.now
    assert job.lease_owner is None and job.output is None and job.error is None
    assert not job.is_final
    assert job_store.get("b" * 32) is None


def test_delete_removes_a_finished_job_only(job_store: JobStore) -> None:
    job = create(job_store)
    assert not job_store.delete(job.id)
    assert job_store.cancel(job.id)
    assert job_store.delete(job.id)
    assert job_store.get(job.id) is None
    assert not job_store.delete(job.id)


def test_counts_by_status(job_store: JobStore) -> None:
    jobs = [create(job_store) for _ in range(3)]
    job_store.cancel(jobs[0].id)
    job_store.claim(jobs[1].id, "w1", LEASE)
    assert job_store.count_by_status() == {
        "queued": 1,
        "running": 1,
        "succeeded": 0,
        "failed": 0,
        "canceled": 1,
    }
    assert job_store.count_queued() == 1


# -- quotas and idempotency --------------------------------------------------------------------


def test_a_full_quota_refuses_the_job_and_counts_only_its_statuses(job_store: JobStore) -> None:
    quota = Quota("max_queued_jobs", 2)
    first = create(job_store, quotas=(quota,))
    create(job_store, quotas=(quota,))
    with pytest.raises(QuotaExceeded) as refused:
        job_store.create(SPEC, INPUTS, frames_total=10, max_attempts=3, quotas=(quota,))
    assert (refused.value.quota, refused.value.count) == (quota, 2)
    assert job_store.count_queued() == 2
    job_store.cancel(first.id)  # a canceled job is not queued: room for one more
    create(job_store, quotas=(quota,))


def test_a_quota_where_counts_only_the_matching_rows(job_store: JobStore) -> None:
    narrow = Quota("max_patient_jobs", 1, where=(("max_attempts", 5),))
    create(job_store, max_attempts=3, quotas=(narrow,))
    create(job_store, max_attempts=5, quotas=(narrow,))
    with pytest.raises(QuotaExceeded):
        job_store.create(SPEC, INPUTS, frames_total=10, max_attempts=5, quotas=(narrow,))


def test_a_remembered_key_gives_the_first_job_back_even_past_a_quota(job_store: JobStore) -> None:
    key = Idempotency("movie1", "f" * 64, seconds=60)
    quota = Quota("max_queued_jobs", 1)
    first = create(job_store, idempotency=key, quotas=(quota,))
    again, created = job_store.create(
        SPEC, INPUTS, frames_total=10, max_attempts=3, idempotency=key, quotas=(quota,)
    )
    assert (again.id, created) == (first.id, False)
    assert job_store.get_by_idempotency_key(key) == first
    assert first.idempotency_key == "movie1" and first.idempotency_fingerprint == "f" * 64


def test_a_key_with_another_request_is_a_conflict(job_store: JobStore) -> None:
    first = create(job_store, idempotency=Idempotency("movie1", "f" * 64, seconds=60))
    other = Idempotency("movie1", "0" * 64, seconds=60)
    with pytest.raises(IdempotencyConflict) as conflict:
        job_store.create(SPEC, INPUTS, frames_total=10, max_attempts=3, idempotency=other)
    assert (conflict.value.key, conflict.value.job.id) == ("movie1", first.id)
    with pytest.raises(IdempotencyConflict):
        job_store.get_by_idempotency_key(other)
    assert job_store.count_queued() == 1


def test_an_expired_key_is_free_again_and_leaves_its_old_job(
    job_store: JobStore, clock: Clock
) -> None:
    key = Idempotency("movie1", "f" * 64, seconds=60)
    first = create(job_store, idempotency=key)
    clock.advance(60)
    assert job_store.get_by_idempotency_key(key) is None
    second = create(job_store, idempotency=Idempotency("movie1", "0" * 64, seconds=60))
    assert second.id != first.id
    assert second.idempotency_expires_at == clock.now + 60
    old = job_store.get(first.id)
    assert old is not None and old.idempotency_key is None
    with pytest.raises(IdempotencyConflict):  # the key now names the second request
        job_store.get_by_idempotency_key(key)


# -- the worker's side: claim, heartbeat, is_held, release, succeed, fail ---------------------


def test_claim_takes_a_queued_job_under_a_lease(job_store: JobStore, clock: Clock) -> None:
    job = create(job_store)
    claimed = job_store.claim(job.id, "w1", LEASE)
    assert claimed is not None
    assert (claimed.status, claimed.attempts, claimed.lease_owner) == ("running", 1, "w1")
    assert claimed.lease_expires_at == clock.now + LEASE
    assert claimed.started_at == claimed.attempt_started_at == clock.now
    assert job_store.claim(job.id, "w2", LEASE) is None  # the lease is live
    assert job_store.claim("0" * 32, "w1", LEASE) is None


def test_an_expired_lease_can_be_claimed_by_another_worker(
    job_store: JobStore, clock: Clock
) -> None:
    job = create(job_store)
    first = job_store.claim(job.id, "w1", LEASE)
    assert first is not None
    clock.advance(LEASE)
    assert job_store.claim(job.id, "w2", LEASE) is None  # expires_at < now, not <=
    clock.advance(0.5)
    second = job_store.claim(job.id, "w2", LEASE)
    assert second is not None
    assert (second.attempts, second.lease_owner) == (2, "w2")
    assert second.started_at == first.started_at  # the first attempt's start is kept
    assert second.attempt_started_at == clock.now
    assert not job_store.heartbeat(job.id, "w1", LEASE)  # the first worker lost it


def test_a_job_that_used_its_attempts_cannot_be_claimed(job_store: JobStore, clock: Clock) -> None:
    job = create(job_store, max_attempts=1)
    assert job_store.claim(job.id, "w1", LEASE) is not None
    clock.advance(LEASE + 1)
    assert job_store.claim(job.id, "w2", LEASE) is None


def test_heartbeat_renews_the_lease_and_records_progress(job_store: JobStore, clock: Clock) -> None:
    job = create(job_store)
    job_store.claim(job.id, "w1", LEASE)
    clock.advance(LEASE - 1)
    assert job_store.heartbeat(job.id, "w1", LEASE, frames_done=4, frames_total=12)
    renewed = job_store.get(job.id)
    assert renewed is not None
    assert renewed.lease_expires_at == clock.now + LEASE
    assert (renewed.frames_done, renewed.frames_total, renewed.updated_at) == (4, 12, clock.now)
    clock.advance(LEASE - 1)
    assert job_store.claim(job.id, "w2", LEASE) is None  # renewed: still w1's
    assert not job_store.heartbeat(job.id, "w2", LEASE)


def test_is_held_only_by_the_lease_owner(job_store: JobStore) -> None:
    job = create(job_store)
    assert not job_store.is_held(job.id, "w1")
    job_store.claim(job.id, "w1", LEASE)
    assert job_store.is_held(job.id, "w1")
    assert not job_store.is_held(job.id, "w2")
    job_store.cancel(job.id)
    assert not job_store.is_held(job.id, "w1")


def test_release_gives_the_job_back_without_counting_the_attempt(
    job_store: JobStore, clock: Clock
) -> None:
    job = create(job_store)
    job_store.claim(job.id, "w1", LEASE)
    job_store.heartbeat(job.id, "w1", LEASE, frames_done=5)
    assert not job_store.release(job.id, "w2")
    clock.advance(1)
    assert job_store.release(job.id, "w1")
    released = job_store.get(job.id)
    assert released is not None
    assert (released.status, released.attempts, released.frames_done) == ("queued", 0, 0)
    assert released.lease_owner is None and released.lease_expires_at is None
    assert released.enqueued_at == clock.now
    assert not job_store.release(job.id, "w1")
    assert job_store.claim(job.id, "w2", LEASE) is not None


def test_succeed_needs_the_lease_and_is_final(job_store: JobStore, clock: Clock) -> None:
    job = create(job_store)
    job_store.claim(job.id, "w1", LEASE)
    output = {"format": "mp4", "video": "overture.mp4", "frames": 10}
    assert not job_store.succeed(job.id, "w2", output, render_seconds=1.5)
    clock.advance(2)
    assert job_store.succeed(job.id, "w1", output, render_seconds=1.5)
    done = job_store.get(job.id)
    assert done is not None and done.is_final
    assert (done.status, done.output, done.render_seconds) == ("succeeded", output, 1.5)
    assert done.frames_done == done.frames_total == 10
    assert done.finished_at == clock.now and done.lease_owner is None
    assert not job_store.fail(job.id, "w1", {"type": "render-failed", "detail": "x"})
    assert not job_store.cancel(job.id)
    assert job_store.render_seconds_total() == (1.5, 1)


def test_fail_with_a_worker_needs_its_lease(job_store: JobStore, clock: Clock) -> None:
    job = create(job_store)
    job_store.claim(job.id, "w1", LEASE)
    error = {"type": "invalid-image", "detail": "the foreground is not an image"}
    assert not job_store.fail(job.id, "w2", error)
    assert job_store.fail(job.id, "w1", error)
    failed = job_store.get(job.id)
    assert failed is not None
    assert (failed.status, failed.error, failed.finished_at) == ("failed", error, clock.now)
    assert not job_store.fail(job.id, None, error)


def test_fail_without_a_worker_fails_a_queued_job(job_store: JobStore) -> None:
    job = create(job_store)
    assert job_store.fail(job.id, None, {"type": "internal-error", "detail": "x"})
    assert status(job_store, job.id) == "failed"


def test_cancel_stops_a_queued_or_running_job(job_store: JobStore, clock: Clock) -> None:
    queued, running = create(job_store), create(job_store)
    job_store.claim(running.id, "w1", LEASE)
    assert job_store.cancel(queued.id) and job_store.cancel(running.id)
    for job_id in (queued.id, running.id):
        canceled = job_store.get(job_id)
        assert canceled is not None
        assert (canceled.status, canceled.finished_at) == ("canceled", clock.now)
        assert canceled.lease_owner is None
    assert not job_store.heartbeat(running.id, "w1", LEASE)  # the worker notices
    assert not job_store.cancel(queued.id)
    assert job_store.claim(queued.id, "w1", LEASE) is None


# -- the sweeper's side -----------------------------------------------------------------------


def test_sweep_requeues_expired_leases_and_fails_exhausted_jobs(
    job_store: JobStore, clock: Clock
) -> None:
    retried, exhausted, live = (
        create(job_store),
        create(job_store, max_attempts=1),
        create(job_store),
    )
    for job in (retried, exhausted):
        job_store.claim(job.id, "lost", LEASE)
    clock.advance(LEASE / 2)
    job_store.claim(live.id, "w1", LEASE)
    clock.advance(LEASE / 2 + 1)  # the first two leases have expired, the third has not
    to_enqueue, failed = job_store.sweep(requeue_after_seconds=3600)
    assert (to_enqueue, failed) == ([retried.id], [exhausted.id])
    again = job_store.get(retried.id)
    assert again is not None
    assert (again.status, again.attempts, again.lease_owner) == ("queued", 1, None)
    assert again.enqueued_at == clock.now
    lost = job_store.get(exhausted.id)
    assert lost is not None and lost.error is not None
    assert (lost.status, lost.error["type"]) == ("failed", "worker-lost")
    assert status(job_store, live.id) == "running"
    assert job_store.sweep(requeue_after_seconds=3600) == ([], [])


def test_sweep_stamps_again_the_queued_jobs_nobody_picked_up(
    job_store: JobStore, clock: Clock
) -> None:
    stale = create(job_store)
    clock.advance(60)
    fresh = create(job_store)
    clock.advance(1)
    to_enqueue, failed = job_store.sweep(requeue_after_seconds=30)
    assert (to_enqueue, failed) == ([stale.id], [])
    stamped = job_store.get(stale.id)
    assert stamped is not None and stamped.enqueued_at == clock.now
    assert job_store.get(fresh.id) == fresh
    assert job_store.sweep(requeue_after_seconds=30) == ([], [])


def test_queued_ids_oldest_first(job_store: JobStore, clock: Clock) -> None:
    jobs = []
    for _ in range(4):
        jobs.append(create(job_store))
        clock.advance(1)
    job_store.claim(jobs[1].id, "w1", LEASE)
    assert job_store.queued_ids() == [jobs[0].id, jobs[2].id, jobs[3].id]
    assert job_store.queued_ids(limit=2) == [jobs[0].id, jobs[2].id]


# -- list and its cursor ----------------------------------------------------------------------


def test_list_pages_newest_first_with_a_cursor(job_store: JobStore, clock: Clock) -> None:
    ids = []
    for index in range(5):
        if index != 3:  # the 3rd and 4th share their created_at: the id orders them
            clock.advance(1)
        ids.append(create(job_store, job_id=f"{index:032x}").id)
    newest_first = list(reversed(ids))
    seen: list[str] = []
    cursor = None
    for expected in (2, 2, 1):
        page, cursor = job_store.list(limit=2, cursor=cursor)
        assert len(page) == expected
        seen.extend(job.id for job in page)
        if cursor is not None:
            assert decode_cursor(cursor) == (page[-1].created_at, page[-1].id)
    assert cursor is None
    assert seen == newest_first
    assert job_store.list(limit=5) == (job_store.list(limit=10)[0], None)


def test_list_by_status(job_store: JobStore) -> None:
    jobs = [create(job_store) for _ in range(3)]
    job_store.cancel(jobs[1].id)
    page, cursor = job_store.list(status="canceled")
    assert ([job.id for job in page], cursor) == ([jobs[1].id], None)
    assert job_store.list(status="succeeded") == ([], None)


def test_a_malformed_cursor_is_a_value_error(job_store: JobStore) -> None:
    with pytest.raises(ValueError, match="malformed cursor"):
        job_store.list(cursor="not a cursor")
