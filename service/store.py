"""The job table: the source of truth for every job, on SQLite or PostgreSQL.

huey deletes a task from its storage before running it and never acknowledges it, so a worker
killed mid-job loses the task. The guarantee lives here instead:

- a worker *claims* a job with one conditional UPDATE (queued, or running with an expired
  lease, becomes running with attempts + 1); a claim that changes no row means someone else
  has the job;
- while it renders, the worker renews its lease and writes progress (``heartbeat``); a
  heartbeat that changes no row means the job was canceled or taken over;
- ``succeed`` / ``fail`` only apply while the worker still holds the lease;
- the sweeper re-queues running jobs whose lease expired (or fails them after the attempt
  limit) and re-enqueues queued jobs nobody picked up.

Only this module speaks SQL about jobs. Times are stored as Unix seconds (float) so that lease
arithmetic is the same on both databases.
"""

from __future__ import annotations

import base64
import json
import time
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection, Engine

from service.deliveries import delete_of_jobs, record_event
from service.errors import WorkerLost

# Spelt once outside JobStore, whose ``list`` method would shadow the builtin in annotations.
JobIds = list[str]

STATUSES: tuple[str, ...] = ("queued", "running", "succeeded", "failed", "canceled")
FINAL_STATUSES: frozenset[str] = frozenset({"succeeded", "failed", "canceled"})

metadata = sa.MetaData()

jobs = sa.Table(
    "jobs",
    metadata,
    sa.Column("id", sa.String(32), primary_key=True),
    sa.Column("status", sa.String(16), nullable=False, index=True),
    sa.Column("spec", sa.Text, nullable=False),
    sa.Column("inputs", sa.Text, nullable=False),
    sa.Column("attempts", sa.Integer, nullable=False, default=0),
    sa.Column("max_attempts", sa.Integer, nullable=False),
    sa.Column("lease_owner", sa.String(128), nullable=True),
    sa.Column("lease_expires_at", sa.Float, nullable=True),
    sa.Column("frames_done", sa.Integer, nullable=False, default=0),
    sa.Column("frames_total", sa.Integer, nullable=False, default=0),
    sa.Column("error", sa.Text, nullable=True),
    sa.Column("output", sa.Text, nullable=True),
    sa.Column("idempotency_key", sa.String(256), nullable=True, unique=True),
    sa.Column("created_at", sa.Float, nullable=False, index=True),
    sa.Column("updated_at", sa.Float, nullable=False),
    sa.Column("enqueued_at", sa.Float, nullable=True),
    sa.Column("started_at", sa.Float, nullable=True),
    sa.Column("finished_at", sa.Float, nullable=True),
    sa.Column("render_seconds", sa.Float, nullable=True),
    sa.Column("attempt_started_at", sa.Float, nullable=True),  # migration 0002
    # migration 0003: what the keyed request was (sha256 hex) and when its key is forgotten.
    sa.Column("idempotency_fingerprint", sa.String(64), nullable=True),
    sa.Column("idempotency_expires_at", sa.Float, nullable=True),
    # migration 0004 (accounts): the API key that made the job, its webhook, its retention
    # (seconds after it finished), when its files expire and when they were deleted.
    sa.Column("owner", sa.String(32), nullable=True),
    sa.Column("webhook_url", sa.Text, nullable=True),
    sa.Column("retention_seconds", sa.Float, nullable=True),
    sa.Column("expires_at", sa.Float, nullable=True),
    sa.Column("expired_at", sa.Float, nullable=True),
    # migration 0005: when the running attempt should finish, by its worker's estimate.
    sa.Column("eta_at", sa.Float, nullable=True),
)

# A row stored before migration 0004 keeps its files this long after it finished.
DEFAULT_RETENTION_SECONDS = 7 * 86400.0


@dataclass(frozen=True)
class JobRecord:
    """One row of the job table, decoded."""

    id: str
    status: str
    spec: dict[str, Any]
    inputs: dict[str, Any]
    attempts: int
    max_attempts: int
    lease_owner: str | None
    lease_expires_at: float | None
    frames_done: int
    frames_total: int
    error: dict[str, Any] | None
    output: dict[str, Any] | None
    idempotency_key: str | None
    created_at: float
    updated_at: float
    enqueued_at: float | None
    started_at: float | None
    finished_at: float | None
    render_seconds: float | None
    attempt_started_at: float | None = None  # the current attempt's claim (started_at: the first)
    idempotency_fingerprint: str | None = None
    idempotency_expires_at: float | None = None
    owner: str | None = None
    webhook_url: str | None = None
    retention_seconds: float | None = None
    expires_at: float | None = None
    expired_at: float | None = None
    eta_at: float | None = None  # the running attempt's expected end (service.eta)

    @property
    def is_final(self) -> bool:
        return self.status in FINAL_STATUSES

    def is_expired(self, now: float) -> bool:
        """Whether its files are gone, or due to go (the sweeper deletes them soon)."""
        return self.expired_at is not None or (
            self.expires_at is not None and self.expires_at <= now
        )


@dataclass(frozen=True)
class Quota:
    """A cap on how many jobs may be in ``statuses`` when a new one is admitted.

    :meth:`JobStore.create` counts and inserts in one transaction serialised across every
    process sharing the table, so a quota holds under any concurrency. ``where`` narrows the
    count to some rows (column name, value), so that a later per-client quota is
    ``Quota("max_client_jobs", n, where=(("client", client_id),))`` once the table has the
    column; the queue limit counts every queued job.
    """

    name: str  # the setting it comes from, reported to the client as the problem's ``limit``
    limit: int
    statuses: tuple[str, ...] = ("queued",)
    where: tuple[tuple[str, Any], ...] = ()


class QuotaExceeded(Exception):
    """:meth:`JobStore.create` refused a job: ``quota`` already counts ``count`` jobs."""

    def __init__(self, quota: Quota, count: int) -> None:
        super().__init__(f"{quota.name}: {count} of {quota.limit}")
        self.quota = quota
        self.count = count


@dataclass(frozen=True)
class Idempotency:
    """A request's ``Idempotency-Key`` with its fingerprint (a sha256 hex digest of what was
    asked) and how long the key is remembered."""

    key: str
    fingerprint: str
    seconds: float


class IdempotencyConflict(Exception):
    """The key is remembered for another request (another fingerprint): IETF httpapi
    Idempotency-Key draft, 422."""

    def __init__(self, key: str, job: JobRecord) -> None:
        super().__init__(f"idempotency key {key!r} belongs to job {job.id}")
        self.key = key
        self.job = job


_GET_BY_ID = sa.select(jobs).where(jobs.c.id == sa.bindparam("job_id"))
_COLUMNS: tuple[str, ...] = tuple(c.name for c in jobs.columns)


def _decode(row: sa.Row[Any]) -> JobRecord:
    return _decode_mapping(dict(row._mapping))


def _decode_mapping(data: dict[str, Any]) -> JobRecord:
    for name in ("spec", "inputs"):
        data[name] = json.loads(data[name])
    for name in ("error", "output"):
        data[name] = json.loads(data[name]) if data[name] is not None else None
    return JobRecord(**data)


def _expired(job: JobRecord, now: float) -> bool:
    return job.idempotency_expires_at is not None and job.idempotency_expires_at <= now


def _record_webhook(conn: Connection, job_id: str, status: str, now: float) -> None:
    """The delivery row of a job that just reached ``status``, when it names a webhook."""
    row = conn.execute(
        sa.select(jobs.c.webhook_url, jobs.c.owner).where(jobs.c.id == job_id)
    ).first()
    if row is not None and row.webhook_url:
        record_event(
            conn, job_id=job_id, owner=row.owner, url=row.webhook_url, status=status, now=now
        )


def _encode_cursor(created_at: float, job_id: str) -> str:
    return base64.urlsafe_b64encode(f"{created_at!r}:{job_id}".encode()).decode().rstrip("=")


def decode_cursor(cursor: str) -> tuple[float, str]:
    """Parse a pagination cursor; raises ValueError for a malformed one."""
    try:
        padded = cursor + "=" * (-len(cursor) % 4)
        created, job_id = base64.urlsafe_b64decode(padded.encode()).decode().split(":", 1)
        return float(created), job_id
    except Exception as exc:  # any decoding failure means the client sent garbage
        raise ValueError(f"malformed cursor {cursor!r}") from exc


def create_db_engine(url: str, *, sqlite_busy_seconds: float = 30.0) -> Engine:
    """An SQLAlchemy engine tuned for the job table's short transactions. On SQLite a
    statement waits up to ``sqlite_busy_seconds`` for another connection's write lock before
    it raises ``database is locked`` (OperationalError)."""
    if url.startswith("sqlite"):
        busy_ms = int(sqlite_busy_seconds * 1000)
        engine = sa.create_engine(
            # No pool_pre_ping: a SQLite file has no server to drop the connection, and the
            # extra SELECT 1 on every checkout is a tenth of GET /v1/jobs/{id}'s cost.
            url,
            connect_args={"check_same_thread": False, "timeout": sqlite_busy_seconds},
        )

        @sa.event.listens_for(engine, "connect")
        def _sqlite_pragmas(dbapi_connection: Any, _record: Any) -> None:
            # WAL lets the API read while a worker writes; busy_timeout waits out a writer.
            cursor = dbapi_connection.cursor()
            cursor.execute("PRAGMA journal_mode=WAL")
            cursor.execute("PRAGMA synchronous=NORMAL")
            cursor.execute(f"PRAGMA busy_timeout={busy_ms}")
            cursor.close()

        return engine
    return sa.create_engine(url, pool_pre_ping=True, pool_size=5, max_overflow=10)


class JobStore:
    """All reads and writes of the job table."""

    def __init__(self, engine: Engine, *, clock: Any = time.time) -> None:
        self.engine = engine
        self._clock = clock

    @property
    def reads_inline(self) -> bool:
        """Whether an async caller should run :meth:`get` inline rather than in a thread.

        True for SQLite: one indexed row from a local WAL file takes ~0.1 ms and never waits
        for a writer, and handing it to a thread costs more than that (measured: a quarter of
        GET /v1/jobs/{id}'s throughput under load, from the GIL hand-offs). A networked
        database can take a round trip or a pool wait, which must not block the event loop.
        """
        return self.embedded

    @property
    def embedded(self) -> bool:
        """Whether the job table is a local SQLite file: no server, and nobody else to bring
        its schema up to date, so the API does that itself as it starts."""
        return self.engine.dialect.name == "sqlite"

    @classmethod
    def from_url(cls, url: str) -> JobStore:
        return cls(create_db_engine(url))

    def close(self) -> None:
        self.engine.dispose()

    @contextmanager
    def _begin(self) -> Iterator[Connection]:
        with self.engine.begin() as conn:
            yield conn

    def ping(self) -> None:
        """Raise if the database cannot be reached."""
        with self.engine.connect() as conn:
            conn.execute(sa.text("SELECT 1"))

    # -- the API's side ---------------------------------------------------------------------

    def create(
        self,
        spec: dict[str, Any],
        inputs: dict[str, Any],
        *,
        frames_total: int,
        max_attempts: int,
        idempotency: Idempotency | None = None,
        quotas: tuple[Quota, ...] = (),
        job_id: str | None = None,
        owner: str | None = None,
        webhook_url: str | None = None,
        retention_seconds: float | None = None,
    ) -> tuple[JobRecord, bool]:
        """Insert a queued job. Returns ``(job, created)``.

        In one transaction that every process's ``create`` waits its turn for (see
        :meth:`_admission`): a remembered ``idempotency`` key with the same fingerprint gives
        its first job back with ``created=False`` (before the quotas, so that a retry is
        answered even when the queue is full), another fingerprint raises
        :class:`IdempotencyConflict`; an expired key is taken from its old job; then each
        quota is counted and :class:`QuotaExceeded` raised when one is full; then the row is
        inserted. Counting and inserting under one lock is what makes the limits hold with
        any number of API processes (count-then-insert in two transactions let 13 of 30
        concurrent submits through a limit of 3).
        """
        now = self._clock()
        row = {
            "id": job_id or uuid.uuid4().hex,
            "status": "queued",
            "spec": json.dumps(spec, sort_keys=True),
            "inputs": json.dumps(inputs, sort_keys=True),
            "attempts": 0,
            "max_attempts": max_attempts,
            "frames_done": 0,
            "frames_total": frames_total,
            "created_at": now,
            "updated_at": now,
            "enqueued_at": now,
            "owner": owner,
            "webhook_url": webhook_url,
            "retention_seconds": retention_seconds,
        }
        if idempotency is not None:
            row["idempotency_key"] = idempotency.key
            row["idempotency_fingerprint"] = idempotency.fingerprint
            row["idempotency_expires_at"] = now + idempotency.seconds
        with self._admission() as conn:
            if idempotency is not None:
                existing = self._remembered(conn, idempotency, now)
                if existing is not None:
                    return existing, False
            for quota in quotas:
                count = self._count(conn, quota)
                if count >= quota.limit:
                    raise QuotaExceeded(quota, count)
            conn.execute(jobs.insert().values(**row))
            created = conn.execute(_GET_BY_ID, {"job_id": row["id"]}).one()
        return _decode(created), True

    @contextmanager
    def _admission(self) -> Iterator[Connection]:
        """A transaction that holds the table's admission lock from its first statement: one
        ``create`` at a time across every process, so that what it counts stays true until
        it commits. PostgreSQL: a transaction-scoped advisory lock, one per schema (tests and
        deployments sharing a database do not wait for each other). SQLite: ``BEGIN
        IMMEDIATE`` takes the write lock before the first read (WAL readers go on)."""
        if self.engine.dialect.name == "sqlite":
            with self.engine.connect() as conn:
                # pysqlite would open its own transaction only at the INSERT, after the count:
                # the explicit BEGIN IMMEDIATE puts the count under the write lock too.
                conn.exec_driver_sql("BEGIN IMMEDIATE")
                try:
                    yield conn
                except BaseException:
                    conn.rollback()
                    raise
                conn.commit()
            return
        with self._begin() as conn:
            if self.engine.dialect.name == "postgresql":
                conn.execute(
                    sa.text("SELECT pg_advisory_xact_lock(hashtext(current_schema() || :name))"),
                    {"name": ".jobs.admission"},
                )
            yield conn

    def _remembered(
        self, conn: Connection, idempotency: Idempotency, now: float
    ) -> JobRecord | None:
        """The job a live key names (same fingerprint), None when the key is free; an expired
        key is released from its old job so that the unique index lets the new one have it."""
        row = conn.execute(sa.select(jobs).where(jobs.c.idempotency_key == idempotency.key)).first()
        if row is None:
            return None
        job = _decode(row)
        if _expired(job, now):
            conn.execute(
                jobs.update()
                .where(jobs.c.id == job.id)
                .values(
                    idempotency_key=None,
                    idempotency_fingerprint=None,
                    idempotency_expires_at=None,
                )
            )
            return None
        if job.idempotency_fingerprint not in (None, idempotency.fingerprint):
            raise IdempotencyConflict(idempotency.key, job)
        return job

    @staticmethod
    def _count(conn: Connection, quota: Quota) -> int:
        query = sa.select(sa.func.count()).where(jobs.c.status.in_(quota.statuses))
        for column, value in quota.where:
            query = query.where(jobs.c[column] == value)
        return int(conn.execute(query).scalar_one())

    def get(self, job_id: str) -> JobRecord | None:
        # GET /v1/jobs/{id} runs this on every request. The select is compiled once for the
        # dialect and run on a pooled DBAPI cursor: SQLAlchemy's per-execution work costs
        # more than the indexed read itself (measured ~2.5x on SQLite). The columns are plain
        # strings and numbers, so no result processing is skipped.
        sql, positional = self._get_sql()
        params: Any = (job_id,) if positional else {"job_id": job_id}
        dbapi_error = self.engine.dialect.loaded_dbapi.Error
        try:
            conn = self.engine.raw_connection()
            try:
                cursor = conn.cursor()
                try:
                    cursor.execute(sql, params)
                    row = cursor.fetchone()
                finally:
                    cursor.close()
            finally:
                conn.close()  # back to the pool, which rolls the read transaction back
        except dbapi_error as exc:
            # The same exception SQLAlchemy raises from execute() (OperationalError, ...).
            raise sa.exc.DBAPIError.instance(sql, params, exc, dbapi_error) from exc
        return _decode_mapping(dict(zip(_COLUMNS, row, strict=True))) if row else None

    def _get_sql(self) -> tuple[str, bool]:
        compiled = getattr(self, "_get_compiled", None)
        if compiled is None:
            statement = _GET_BY_ID.compile(dialect=self.engine.dialect)
            compiled = self._get_compiled = (str(statement), bool(statement.positional))
        return compiled

    def get_by_idempotency_key(self, idempotency: Idempotency) -> JobRecord | None:
        """The job a live key was first used for, when this request is the same one (a cheap
        read before the upload is stored); None for a key not (or no longer) remembered;
        :class:`IdempotencyConflict` for a key remembered with another fingerprint. A job
        stored before migration 0003 has no fingerprint and matches any request."""
        query = sa.select(jobs).where(jobs.c.idempotency_key == idempotency.key)
        with self.engine.connect() as conn:
            row = conn.execute(query).first()
        if row is None:
            return None
        job = _decode(row)
        if _expired(job, self._clock()):
            return None
        if job.idempotency_fingerprint not in (None, idempotency.fingerprint):
            raise IdempotencyConflict(idempotency.key, job)
        return job

    def list(
        self,
        *,
        status: str | None = None,
        limit: int = 20,
        cursor: str | None = None,
        owner: str | None = None,
    ) -> tuple[list[JobRecord], str | None]:
        """Jobs newest first, ``limit`` at a time; returns the page and the next cursor.
        ``owner``: only that API key's jobs (None: everybody's)."""
        query = sa.select(jobs).order_by(jobs.c.created_at.desc(), jobs.c.id.desc())
        if owner is not None:
            query = query.where(jobs.c.owner == owner)
        if status is not None:
            query = query.where(jobs.c.status == status)
        if cursor is not None:
            created, job_id = decode_cursor(cursor)
            query = query.where(
                sa.or_(
                    jobs.c.created_at < created,
                    sa.and_(jobs.c.created_at == created, jobs.c.id < job_id),
                )
            )
        with self.engine.connect() as conn:
            rows = conn.execute(query.limit(limit + 1)).all()
        page = [_decode(r) for r in rows[:limit]]
        next_cursor = (
            _encode_cursor(page[-1].created_at, page[-1].id) if len(rows) > limit else None
        )
        return page, next_cursor

    def count_by_status(self) -> dict[str, int]:
        query = sa.select(jobs.c.status, sa.func.count()).group_by(jobs.c.status)
        with self.engine.connect() as conn:
            counts = {status: int(n) for status, n in conn.execute(query)}
        return {status: counts.get(status, 0) for status in STATUSES}

    def count_queued(self) -> int:
        query = sa.select(sa.func.count()).where(jobs.c.status == "queued")
        with self.engine.connect() as conn:
            return int(conn.execute(query).scalar_one())

    def oldest_queued_age(self) -> float | None:
        """Seconds since the oldest queued job was submitted (None: none queued), by the
        status index (for /metrics: what an autoscaler on queue depth also watches)."""
        query = sa.select(sa.func.min(jobs.c.created_at)).where(jobs.c.status == "queued")
        with self.engine.connect() as conn:
            oldest = conn.execute(query).scalar_one()
        return None if oldest is None else max(0.0, self._clock() - float(oldest))

    def render_seconds_total(self) -> tuple[float, int]:
        """Sum and count of render times of succeeded jobs (for /metrics)."""
        query = sa.select(
            sa.func.coalesce(sa.func.sum(jobs.c.render_seconds), 0.0),
            sa.func.count(jobs.c.render_seconds),
        )
        with self.engine.connect() as conn:
            total, count = conn.execute(query).one()
        return float(total), int(count)

    def _update(self, *where: Any, **values: Any) -> bool:
        """One conditional UPDATE; True when it changed the row (the condition held)."""
        with self._begin() as conn:
            result = conn.execute(jobs.update().where(*where).values(**values))
        return result.rowcount == 1

    @staticmethod
    def _held_by(job_id: str, worker: str) -> tuple[Any, ...]:
        """The job is running under ``worker``'s lease."""
        return (jobs.c.id == job_id, jobs.c.status == "running", jobs.c.lease_owner == worker)

    def _finish(self, job_id: str, status: str, *where: Any, **values: Any) -> bool:
        """A final transition: one conditional UPDATE to ``status`` that also starts the
        retention clock, and, in the same transaction, the webhook's delivery row."""
        now = values["finished_at"]
        retention = sa.func.coalesce(jobs.c.retention_seconds, DEFAULT_RETENTION_SECONDS)
        with self._begin() as conn:
            result = conn.execute(
                jobs.update()
                .where(jobs.c.id == job_id, *where)
                .values(status=status, expires_at=now + retention, **values)
            )
            if result.rowcount != 1:
                return False
            _record_webhook(conn, job_id, status, now)
        return True

    def cancel(self, job_id: str) -> bool:
        """Queued or running becomes canceled; the worker notices at its next heartbeat."""
        now = self._clock()
        return self._finish(
            job_id,
            "canceled",
            jobs.c.status.in_(("queued", "running")),
            lease_owner=None,
            lease_expires_at=None,
            finished_at=now,
            updated_at=now,
        )

    def delete(self, job_id: str) -> bool:
        """Delete a finished job's row and its webhook deliveries (its files are the
        caller's)."""
        with self._begin() as conn:
            result = conn.execute(
                jobs.delete().where(jobs.c.id == job_id, jobs.c.status.in_(FINAL_STATUSES))
            )
            if result.rowcount == 1:
                delete_of_jobs(conn, [job_id])
        return result.rowcount == 1

    # -- retention --------------------------------------------------------------------------

    def due_to_expire(self, limit: int = 100) -> JobIds:
        """Finished jobs whose files are past ``expires_at`` and not yet deleted."""
        now = self._clock()
        query = (
            sa.select(jobs.c.id)
            .where(jobs.c.expires_at <= now, jobs.c.expired_at.is_(None))
            .order_by(jobs.c.expires_at)
            .limit(limit)
        )
        with self.engine.connect() as conn:
            return list(conn.execute(query).scalars())

    def mark_expired(self, job_ids: JobIds) -> None:
        """Record that these jobs' files are deleted (their rows stay, answering 410)."""
        if not job_ids:
            return
        now = self._clock()
        with self._begin() as conn:
            conn.execute(
                jobs.update()
                .where(jobs.c.id.in_(job_ids), jobs.c.expired_at.is_(None))
                .values(expired_at=now, updated_at=now)
            )

    def purge_expired(self, keep_seconds: float) -> int:
        """Delete the rows of jobs expired more than ``keep_seconds`` ago; how many."""
        before = self._clock() - keep_seconds
        with self._begin() as conn:
            # expires_at <= expired_at: its index narrows the scan to rows long expired.
            query = sa.select(jobs.c.id).where(
                jobs.c.expires_at < before, jobs.c.expired_at < before
            )
            ids = list(conn.execute(query).scalars())
            if ids:
                conn.execute(jobs.delete().where(jobs.c.id.in_(ids)))
                delete_of_jobs(conn, ids)
        return len(ids)

    # -- the worker's side ------------------------------------------------------------------

    def claim(self, job_id: str, worker: str, lease_seconds: float) -> JobRecord | None:
        """Take the job: queued (or running with an expired lease) becomes running, attempts
        + 1. Returns the claimed job, or None if it is not claimable (someone else has it,
        it is finished, or it has used up its attempts)."""
        now = self._clock()
        claimed = self._update(
            jobs.c.id == job_id,
            jobs.c.attempts < jobs.c.max_attempts,
            sa.or_(
                jobs.c.status == "queued",
                sa.and_(jobs.c.status == "running", jobs.c.lease_expires_at < now),
            ),
            status="running",
            attempts=jobs.c.attempts + 1,
            lease_owner=worker,
            lease_expires_at=now + lease_seconds,
            started_at=sa.func.coalesce(jobs.c.started_at, now),
            attempt_started_at=now,
            frames_done=0,
            eta_at=None,
            updated_at=now,
        )
        return self.get(job_id) if claimed else None

    def heartbeat(
        self,
        job_id: str,
        worker: str,
        lease_seconds: float,
        *,
        frames_done: int | None = None,
        frames_total: int | None = None,
        eta_at: float | None = None,
    ) -> bool:
        """Renew the lease and record progress (and ``eta_at``, when the render should end).
        False means the job is no longer ours (canceled, or its lease expired and another
        worker took it)."""
        now = self._clock()
        values: dict[str, Any] = {"lease_expires_at": now + lease_seconds, "updated_at": now}
        if frames_done is not None:
            values["frames_done"] = frames_done
        if frames_total is not None:
            values["frames_total"] = frames_total
        if eta_at is not None:
            values["eta_at"] = eta_at
        return self._update(*self._held_by(job_id, worker), **values)

    def is_held(self, job_id: str, worker: str) -> bool:
        """Whether ``worker`` still holds the job's lease: a read cheap enough to ask between
        two frames, so that a cancel stops the render at once."""
        query = sa.select(jobs.c.id).where(*self._held_by(job_id, worker))
        with self.engine.connect() as conn:
            return conn.execute(query).first() is not None

    def succeed(
        self, job_id: str, worker: str, output: dict[str, Any], *, render_seconds: float
    ) -> bool:
        now = self._clock()
        return self._finish(
            job_id,
            "succeeded",
            *self._held_by(job_id, worker),
            output=json.dumps(output, sort_keys=True),
            frames_done=jobs.c.frames_total,
            lease_owner=None,
            lease_expires_at=None,
            finished_at=now,
            updated_at=now,
            render_seconds=render_seconds,
            error=None,
        )

    def fail(self, job_id: str, worker: str | None, error: dict[str, Any]) -> bool:
        """Mark the job failed with a reason; with ``worker`` only while it holds the lease."""
        now = self._clock()
        condition: list[Any] = [jobs.c.status.in_(("queued", "running"))]
        if worker is not None:
            condition.append(jobs.c.lease_owner == worker)
        return self._finish(
            job_id,
            "failed",
            *condition,
            error=json.dumps(error, sort_keys=True),
            lease_owner=None,
            lease_expires_at=None,
            finished_at=now,
            updated_at=now,
        )

    def release(self, job_id: str, worker: str) -> bool:
        """Give a running job back to the queue without counting the attempt (a graceful
        shutdown interrupted it; the job did nothing wrong)."""
        now = self._clock()
        return self._update(
            *self._held_by(job_id, worker),
            status="queued",
            attempts=jobs.c.attempts - 1,
            lease_owner=None,
            lease_expires_at=None,
            frames_done=0,
            enqueued_at=now,
            updated_at=now,
        )

    # -- the sweeper's side -----------------------------------------------------------------

    def sweep(self, *, requeue_after_seconds: float) -> tuple[JobIds, JobIds]:
        """Recover jobs nobody is working on.

        Running jobs whose lease expired go back to queued, or to failed when they have used
        all their attempts (a job that kills its worker every time must not loop). Queued jobs
        enqueued longer than ``requeue_after_seconds`` ago are stamped again. Returns
        ``(to_enqueue, failed)`` job ids; the caller enqueues the first list.
        """
        now = self._clock()
        to_enqueue: list[str] = []
        failed: list[str] = []
        with self._begin() as conn:
            expired = conn.execute(
                sa.select(jobs.c.id, jobs.c.attempts, jobs.c.max_attempts).where(
                    jobs.c.status == "running", jobs.c.lease_expires_at < now
                )
            ).all()
            for job_id, attempts, max_attempts in expired:
                lost = [
                    jobs.c.id == job_id,
                    jobs.c.status == "running",
                    jobs.c.lease_expires_at < now,
                ]
                if attempts >= max_attempts:
                    error = WorkerLost(
                        f"the worker stopped answering during each of {attempts} attempts (it "
                        "crashed or was killed)"
                    ).job_error()
                    retention = sa.func.coalesce(
                        jobs.c.retention_seconds, DEFAULT_RETENTION_SECONDS
                    )
                    done = conn.execute(
                        jobs.update()
                        .where(*lost)
                        .values(
                            status="failed",
                            error=json.dumps(error),
                            lease_owner=None,
                            lease_expires_at=None,
                            finished_at=now,
                            updated_at=now,
                            expires_at=now + retention,
                        )
                    )
                    if done.rowcount == 1:
                        failed.append(job_id)
                        _record_webhook(conn, job_id, "failed", now)
                else:
                    done = conn.execute(
                        jobs.update()
                        .where(*lost)
                        .values(
                            status="queued",
                            lease_owner=None,
                            lease_expires_at=None,
                            frames_done=0,
                            enqueued_at=now,
                            updated_at=now,
                        )
                    )
                    if done.rowcount == 1:
                        to_enqueue.append(job_id)
            stale = (
                conn.execute(
                    sa.select(jobs.c.id).where(
                        jobs.c.status == "queued",
                        jobs.c.enqueued_at < now - requeue_after_seconds,
                    )
                )
                .scalars()
                .all()
            )
            if stale:
                conn.execute(
                    jobs.update()
                    .where(jobs.c.id.in_(stale), jobs.c.status == "queued")
                    .values(enqueued_at=now, updated_at=now)
                )
                to_enqueue.extend(stale)
        return to_enqueue, failed

    def queued_ids(self, limit: int | None = None) -> JobIds:
        """Every queued job (or the ``limit`` oldest), oldest first (re-enqueued when a
        service starts, or when the queue is found empty)."""
        query = sa.select(jobs.c.id).where(jobs.c.status == "queued").order_by(jobs.c.created_at)
        if limit is not None:
            query = query.limit(limit)
        with self.engine.connect() as conn:
            return list(conn.execute(query).scalars())
