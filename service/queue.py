"""The task queue: huey, chosen by the queue URL; the only module that knows which huey class.

``sqlite:///<path>`` (the embedded default, a file under the data folder) gives
:class:`huey.SqliteHuey`, ``redis://`` / ``rediss://`` :class:`huey.RedisHuey`, and
``postgresql://`` (also ``postgres://`` or SQLAlchemy's ``postgresql+psycopg://``)
:class:`huey.PostgresHuey` (huey's own PostgreSQL storage on psycopg 3, LISTEN/NOTIFY for
wake-ups).

A task carries a job id and nothing else. huey deletes a task when a worker takes it and never
acknowledges it, so the queue is only a doorbell: the job table (:mod:`service.store`) says
what is still to do, and a lost or duplicated task costs nothing (a duplicate's claim fails,
a lost one is re-enqueued by the sweeper).
"""

from __future__ import annotations

import urllib.parse
from collections.abc import Callable

from huey import Huey, PostgresHuey, RedisHuey, SqliteHuey

from service.settings import Settings

TASK_NAME = "run_job"


def make_huey(settings: Settings) -> Huey:
    """A huey instance for ``settings.resolved_queue_url`` (nothing is connected yet for
    Redis; SQLite and PostgreSQL create huey's tables if they are missing)."""
    url = settings.resolved_queue_url
    scheme = urllib.parse.urlsplit(url).scheme.lower()
    # Results are never read: the job table holds the outcome.
    common = {"name": settings.queue_name, "results": False, "utc": True}
    if scheme == "sqlite":
        path = url[len("sqlite:///") :] if url.startswith("sqlite:///") else ""
        if not path:
            raise ValueError(f"a SQLite queue URL needs a file: sqlite:///<path>, got {url!r}")
        # The busy timeout rides out a burst of enqueues from the API and every worker.
        return SqliteHuey(filename=path, timeout=30, **common)
    if scheme in ("redis", "rediss", "unix"):
        return RedisHuey(url=url, **common)
    if scheme in ("postgresql", "postgres") or scheme.startswith("postgresql+"):
        dsn = "postgresql" + url[len(scheme) :]  # psycopg wants libpq's scheme
        return _postgres_huey(dsn, common)
    raise ValueError(
        f"unsupported queue URL {url!r}: use sqlite:///<path>, redis://host:port/db "
        "or postgresql://user@host/db"
    )


def _postgres_huey(dsn: str, common: dict[str, object]) -> Huey:
    import psycopg

    for attempt in range(3):
        try:
            return PostgresHuey(dsn=dsn, **common)
        except (psycopg.errors.UniqueViolation, psycopg.errors.DuplicateObject):
            # Two processes starting together both ran huey's CREATE TABLE IF NOT EXISTS:
            # PostgreSQL lets one of them fail on its catalog; the tables exist now.
            if attempt == 2:
                raise
    raise AssertionError("unreachable")


class JobQueue:
    """The queue as the API and the workers see it: enqueue a job id, ping, depth.

    Parameters
    ----------
    settings : Settings
        Picks the huey class and its storage (``queue_url``, ``queue_name``).
    handler : callable(job_id), optional
        What a worker does with a task; only consumer processes pass one. The task is
        registered either way, so that every process serialises it under the same name.
    """

    def __init__(
        self, settings: Settings, *, handler: Callable[[str], object] | None = None
    ) -> None:
        self.settings = settings
        self.huey = make_huey(settings)
        self._handler = handler

        def run_job(job_id: str) -> None:
            if self._handler is None:
                raise RuntimeError(f"job {job_id} reached a queue without a worker handler")
            self._handler(job_id)

        # No huey retries: a failed attempt is the job table's business (max_attempts).
        self._task = self.huey.task(name=TASK_NAME, retries=0)(run_job)

    def enqueue(self, job_id: str) -> None:
        """Put a job id on the queue (any process may do this, as often as it likes)."""
        self._task(job_id)

    def ping(self) -> None:
        """Raise if the queue's storage cannot be reached."""
        storage = self.huey.storage
        ping = getattr(getattr(storage, "conn", None), "ping", None)
        if callable(ping) and isinstance(self.huey, RedisHuey):
            ping()
        else:
            storage.queue_size()

    def depth(self) -> int:
        """Tasks waiting in the queue (duplicates included, so an upper bound on jobs)."""
        return int(self.huey.pending_count())

    def close(self) -> None:
        """Drop this process's connection to the queue storage (reconnects on next use)."""
        close = getattr(self.huey.storage, "close", None)
        if callable(close):
            close()
