"""What the job table guarantees under concurrency and faults, on SQLite and PostgreSQL.

- The queue limit holds with many concurrent submits to several API processes (issue 9,
  point 2: count-then-insert let 13 of 30 through a limit of 3).
- Idempotency keys: a fingerprint per key, expiry (point 5), at the store.
- A job that finished rendering while the database was unreachable still ends succeeded,
  rendered once (point 9): the fault is real (SQLite: another connection holds the write lock;
  PostgreSQL: a TCP proxy between the worker and the server is cut).
- After a Redis flush, an idle worker finds the queued jobs of the table within seconds,
  not after the requeue timer (point 11).

The figures the closing note quotes are printed (run with ``-s`` to see them).
"""

from __future__ import annotations

import json
import sqlite3
import threading
import time
from collections import Counter
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor
from datetime import datetime
from pathlib import Path
from typing import Any

import httpx
import pytest
import redis

from engine.spec import OvertureSpec
from service.files import JobFiles
from service.migrate import upgrade
from service.settings import Settings
from service.store import (
    Idempotency,
    IdempotencyConflict,
    JobStore,
    Quota,
    QuotaExceeded,
    create_db_engine,
)
from service.worker import JobRunner

from .conftest import (
    REDIS_HOST,
    REDIS_PORT,
    SMALL_SPEC,
    Cluster,
    PgSchema,
    get_job,
    png_bytes,
    submit,
    wait_for,
)
from .test_faults import TcpProxy

pytestmark = pytest.mark.scale

PROBLEMS = "https://overture.dev/problems/"


@pytest.fixture(params=["sqlite", "postgres"])
def db_kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture
def database_url(db_kind: str, request: pytest.FixtureRequest, tmp_path: Path) -> str:
    """A fresh job database: a SQLite file, or a PostgreSQL schema of the test's own."""
    if db_kind == "sqlite":
        return f"sqlite:///{tmp_path / 'jobs.db'}"
    schema: PgSchema = request.getfixturevalue("pg_schema")
    return schema.sqlalchemy_url()


def _store(url: str, **options: Any) -> JobStore:
    store = JobStore(create_db_engine(url), **options)
    upgrade(store.engine)
    return store


def _create(store: JobStore, **options: Any) -> tuple[Any, bool]:
    return store.create(
        {"frames": 4}, {"foreground": "inputs/fg.png"}, frames_total=6, max_attempts=3, **options
    )


# -- point 2: the queue limit under concurrency ----------------------------------------------


def test_concurrent_submits_to_two_api_processes_keep_the_queue_limit(
    db_kind: str, database_url: str, make_cluster: Callable[..., Cluster]
) -> None:
    # No worker: every accepted job stays queued, so exactly the limit may be accepted.
    cluster = make_cluster(OVERTURE_DATABASE_URL=database_url, OVERTURE_MAX_QUEUED_JOBS="3")
    apis = [cluster.api("api-a"), cluster.api("api-b")]
    image = png_bytes(24, 16)
    start = threading.Barrier(30)

    def post(index: int) -> httpx.Response:
        with httpx.Client(base_url=apis[index % 2].url, timeout=60) as client:
            files = {"foreground": ("fg.png", image, "image/png")}
            data = {"spec": json.dumps(SMALL_SPEC)}
            start.wait(timeout=30)
            return client.post("/v1/jobs", files=files, data=data)

    with ThreadPoolExecutor(max_workers=30) as pool:
        responses = list(pool.map(post, range(30)))
    counts = Counter(r.status_code for r in responses)
    print(f"\n[{db_kind}] 30 concurrent submits, limit 3, 2 API processes: {dict(counts)}")
    assert counts == {202: 3, 429: 27}, [r.text for r in responses if r.status_code != 429]
    for response in responses:
        if response.status_code == 429:
            assert response.headers["content-type"].startswith("application/problem+json")
            body = response.json()
            assert body["type"] == PROBLEMS + "queue-full"
            assert body["limit"] == "max_queued_jobs" and body["limit_value"] == 3
            assert "retry-after" in response.headers
    queued = httpx.get(f"{apis[0].url}/v1/jobs", params={"status": "queued"}).json()["items"]
    assert sorted(j["id"] for j in queued) == sorted(
        r.json()["id"] for r in responses if r.status_code == 202
    )


def test_a_quota_counts_only_its_statuses_and_a_full_one_creates_nothing(
    database_url: str,
) -> None:
    store = _store(database_url)
    try:
        quota = Quota(name="max_queued_jobs", limit=2)
        first, _ = _create(store, quotas=(quota,))
        _create(store, quotas=(quota,))
        with pytest.raises(QuotaExceeded) as refused:
            _create(store, quotas=(quota,))
        assert refused.value.count == 2 and refused.value.quota is quota
        assert store.count_queued() == 2
        # A job that leaves the counted statuses frees its place.
        assert store.cancel(first.id)
        _, created = _create(store, quotas=(quota,))
        assert created
    finally:
        store.close()


# -- point 5: idempotency keys at the store --------------------------------------------------


def test_an_idempotency_key_keeps_its_fingerprint_until_it_expires(database_url: str) -> None:
    now = [1_000_000.0]
    store = _store(database_url, clock=lambda: now[0])
    try:
        key = Idempotency(key="order-1", fingerprint="a" * 64, seconds=60)
        first, created = _create(store, idempotency=key)
        assert created
        # Same key, same request: the first job, even when the queue is full.
        full = Quota(name="max_queued_jobs", limit=1)
        again, created = _create(store, idempotency=key, quotas=(full,))
        assert not created and again.id == first.id
        assert store.get_by_idempotency_key(key) == again
        other = Idempotency(key="order-1", fingerprint="b" * 64, seconds=60)
        with pytest.raises(IdempotencyConflict):
            _create(store, idempotency=other)
        with pytest.raises(IdempotencyConflict):
            store.get_by_idempotency_key(other)
        # After its lifetime the key is free, for any request; the old job keeps its row.
        now[0] += 60
        assert store.get_by_idempotency_key(other) is None
        second, created = _create(store, idempotency=other)
        assert created and second.id != first.id
        assert store.get_by_idempotency_key(other) == second
        old = store.get(first.id)
        assert old is not None and old.idempotency_key is None
    finally:
        store.close()


# -- point 9: the final state change survives a database blip -------------------------------


class _DatabaseFault:
    """Makes the job database refuse the worker, for real, until :meth:`lift`."""

    def __init__(self, kind: str, database_url: str, proxy: TcpProxy | None) -> None:
        self.kind = kind
        self.path = database_url.removeprefix("sqlite:///")
        self.proxy = proxy
        self._lock: sqlite3.Connection | None = None
        self.applied = False

    def apply(self) -> None:
        self.applied = True
        if self.proxy is not None:
            self.proxy.cut()  # connections dropped, new ones refused: the server is gone
        else:
            # Another process's exclusive transaction: every write waits, then fails with
            # "database is locked" (WAL readers go on, as they would).
            self._lock = sqlite3.connect(self.path, isolation_level=None)
            self._lock.execute("BEGIN EXCLUSIVE")

    def lift(self) -> None:
        if not self.applied:
            return
        self.applied = False
        if self.proxy is not None:
            self.proxy.restore()
        elif self._lock is not None:
            self._lock.execute("ROLLBACK")
            self._lock.close()
            self._lock = None


@pytest.fixture
def worker_database(
    db_kind: str, database_url: str, request: pytest.FixtureRequest
) -> Iterator[tuple[JobStore, _DatabaseFault]]:
    """The worker's own job store (SQLite: a short busy timeout, so a held lock fails a
    write in 0.2 s instead of 30; PostgreSQL: through a proxy the test can cut) and the fault
    that makes it unreachable."""
    proxy = None
    if db_kind == "sqlite":
        engine = create_db_engine(database_url, sqlite_busy_seconds=0.2)
    else:
        schema: PgSchema = request.getfixturevalue("pg_schema")
        proxy = TcpProxy((schema.host, schema.port))
        engine = create_db_engine(schema.sqlalchemy_url(port=proxy.port, application="-worker"))
    fault = _DatabaseFault(db_kind, database_url, proxy)
    store = JobStore(engine)
    yield store, fault
    fault.lift()
    store.close()
    if proxy is not None:
        proxy.cut()


def test_a_job_finished_while_the_database_is_unreachable_ends_succeeded_rendered_once(
    database_url: str,
    worker_database: tuple[JobStore, _DatabaseFault],
    tmp_path: Path,
    warm_kernels: None,
) -> None:
    settings = Settings(
        data_dir=tmp_path / "data",
        database_url=database_url,
        lease_seconds=20,
        heartbeat_seconds=0.2,
        max_attempts=3,
    )
    settings.ensure_dirs()
    api_store = _store(database_url)  # the API's view: it stays reachable
    worker_store, fault = worker_database
    spec = OvertureSpec.from_mapping({"frames": 100, "hold": 1, "fps": 12})
    job_id = "f" * 32
    files = JobFiles(settings.files_path, job_id)
    foreground = files.input_path("foreground", ".png")
    foreground.parent.mkdir(parents=True)
    foreground.write_bytes(png_bytes(160, 120))
    api_store.create(
        {**spec.to_mapping(), "format": "gif", "thumbnail_width": 16},
        {"foreground": foreground.relative_to(files.folder).as_posix(), "background": None},
        frames_total=spec.total_frames,
        max_attempts=3,
        job_id=job_id,
    )
    runner = JobRunner(settings, store=worker_store)
    outcome: list[object] = []

    def work() -> None:
        try:
            outcome.append(runner.run(job_id))
        except BaseException as exc:  # what the test reports, instead of a silent thread
            outcome.append(exc)

    thread = threading.Thread(target=work)
    thread.start()
    try:
        wait_for(
            lambda: (api_store.get(job_id) or None) and api_store.get(job_id).status == "running",
            timeout=30,
            what="the worker to claim the job",
        )
        fault.apply()
        video = files.video_path("gif")
        assert not video.exists(), "the render ended before the fault: make it longer"
        wait_for(video.exists, timeout=60, interval=0.02, what="the video to be published")
        # The success is due now and the database refuses it: leave it so for a second
        # (five SQLite busy timeouts; a cut PostgreSQL refuses at once), then bring it back.
        assert thread.is_alive()
        time.sleep(1.0)  # the fault's duration, not a synchronisation
        fault.lift()
    finally:
        thread.join(timeout=60)
        fault.lift()
    assert outcome == ["succeeded"], outcome
    job = api_store.get(job_id)
    assert job is not None
    assert job.status == "succeeded", job.error
    assert job.attempts == 1  # rendered once
    assert job.output is not None and job.output["frames"] == spec.total_frames
    assert video.exists() and video.stat().st_size == job.output["bytes"]
    api_store.close()


# -- point 11: an idle worker finds queued jobs after a Redis flush --------------------------


def _seconds(iso: str) -> float:
    return datetime.fromisoformat(iso.replace("Z", "+00:00")).timestamp()


@pytest.mark.exclusive  # the 5 s bound is the worker's, with no other test running beside it
def test_after_a_redis_flush_an_idle_worker_starts_the_queued_jobs_within_seconds(
    pg_schema: PgSchema,
    queue_name: str,
    redis_client: redis.Redis,
    make_cluster: Callable[..., Cluster],
) -> None:
    cluster = make_cluster(
        OVERTURE_DATABASE_URL=pg_schema.sqlalchemy_url(),
        OVERTURE_QUEUE_URL=f"redis://{REDIS_HOST}:{REDIS_PORT}/0",
        OVERTURE_QUEUE_NAME=queue_name,
        # The timer that recovered such jobs before: far longer than the 5 s allowed.
        OVERTURE_REQUEUE_AFTER_SECONDS="60",
    )
    api = cluster.api()
    cluster.worker(workers=1)
    image = png_bytes(160, 120)
    # A long job keeps the only worker busy while the others wait in the queue.
    busy = submit(api.url, image=image, spec={**SMALL_SPEC, "frames": 150})
    wait_for(
        lambda: get_job(api.url, busy["id"])["status"] == "running",
        timeout=90,
        what="the long job to start",
    )
    waiting = [submit(api.url, image=image)["id"] for _ in range(2)]
    # What a Redis flush does to this queue: every key huey wrote under its name is gone.
    keys = list(redis_client.scan_iter(match=f"*{queue_name}*", count=1000))
    assert keys, "the queue's keys were not found"
    redis_client.delete(*keys)
    flushed = time.time()
    assert get_job(api.url, busy["id"])["status"] == "running"

    def started(job_id: str) -> dict[str, Any] | None:
        job = get_job(api.url, job_id)
        return job if job["started_at"] is not None else None

    first = wait_for(lambda: started(waiting[0]), timeout=40, what="the first queued job")
    done = wait_for(
        lambda: (job := get_job(api.url, busy["id"]))["finished_at"] and job,
        timeout=30,
        what="the long job's end",
    )
    free_to_start = _seconds(first["started_at"]) - _seconds(done["finished_at"])
    flush_to_start = _seconds(first["started_at"]) - flushed
    print(
        f"\nRedis flush -> first queued job started: {flush_to_start:.2f} s "
        f"(worker free -> start: {free_to_start:.2f} s; the long job ran "
        f"{_seconds(done['finished_at']) - flushed:.2f} s after the flush)"
    )
    assert free_to_start < 5
    second = wait_for(lambda: started(waiting[1]), timeout=30, what="the second queued job")
    assert second["started_at"] is not None
    for job_id in [busy["id"], *waiting]:
        final = wait_for(
            lambda job_id=job_id: get_job(api.url, job_id)["status"] == "succeeded",
            timeout=60,
            what=f"job {job_id} to succeed",
        )
        assert final
