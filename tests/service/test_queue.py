"""The queue: which huey class a URL picks, and a task that carries a job id only."""

from __future__ import annotations

import contextlib
import urllib.parse
import uuid
from collections.abc import Iterator
from pathlib import Path

import pytest
from huey import RedisHuey, SqliteHuey

from service.queue import TASK_NAME, JobQueue, make_huey
from service.settings import Settings


def test_default_queue_is_a_sqlite_file_in_the_data_folder(settings: Settings) -> None:
    huey = make_huey(settings)
    assert type(huey) is SqliteHuey
    assert Path(huey.storage.filename) == (settings.data_dir / "queue.db").resolve()
    assert huey.name == settings.queue_name


def test_redis_url_picks_redis_huey_without_connecting(tmp_path: Path) -> None:
    # Port 1 on loopback: nothing listens, and nothing must be dialled before first use.
    huey = make_huey(Settings(data_dir=tmp_path, queue_url="redis://127.0.0.1:1/3"))
    assert type(huey) is RedisHuey
    assert huey.storage.pool.connection_kwargs["db"] == 3


def test_unreachable_redis_fails_ping(tmp_path: Path) -> None:
    queue = JobQueue(Settings(data_dir=tmp_path, queue_url="redis://127.0.0.1:1/0"))
    with pytest.raises(Exception, match="(?i)connect"):
        queue.ping()


@pytest.mark.parametrize("url", ["amqp://127.0.0.1/", "sqlite://", "file:///tmp/q"])
def test_unknown_queue_url_is_refused_with_the_url(tmp_path: Path, url: str) -> None:
    with pytest.raises(ValueError, match=url.replace("/", ".")):
        make_huey(Settings(data_dir=tmp_path, queue_url=url))


def test_enqueue_counts_in_depth_and_ping_answers(job_queue: JobQueue) -> None:
    job_queue.ping()
    assert job_queue.depth() == 0
    job_queue.enqueue("a" * 32)
    job_queue.enqueue("b" * 32)
    assert job_queue.depth() == 2


def test_task_payload_is_the_job_id_and_reaches_another_process_handler(
    settings: Settings,
) -> None:
    """The API's queue (no handler) and a worker's (with one) are separate huey instances
    on the same storage, as in two processes: the task must match by name and carry only the
    id."""
    api_side = JobQueue(settings)
    seen: list[str] = []
    worker_side = JobQueue(settings, handler=seen.append)
    api_side.enqueue("0123456789abcdef0123456789abcdef")

    task = worker_side.huey.dequeue()
    assert task is not None
    assert task.name == TASK_NAME
    assert task.args == ("0123456789abcdef0123456789abcdef",)
    assert task.kwargs == {}
    worker_side.huey.execute(task)
    assert seen == ["0123456789abcdef0123456789abcdef"]
    assert worker_side.depth() == 0


def test_a_queue_without_handler_does_not_run_tasks(settings: Settings) -> None:
    queue = JobQueue(settings)
    queue.enqueue("c" * 32)
    task = queue.huey.dequeue()
    # huey records the error instead of raising; the job table is untouched either way.
    with pytest.raises(RuntimeError, match="c" * 32):
        task.execute()


def _server_url(kind: str) -> str:
    """The machine's Redis or PostgreSQL (as the scaled-out tests use them), or skip."""
    import os
    import socket

    port = 6379 if kind == "redis" else 5432
    try:
        socket.create_connection(("127.0.0.1", port), timeout=2).close()
    except OSError as exc:
        if os.environ.get("CI"):
            pytest.fail(f"{kind} is not reachable on 127.0.0.1:{port}: {exc}")
        pytest.skip(f"{kind} is not reachable on 127.0.0.1:{port}")
    if kind == "redis":
        return "redis://127.0.0.1:6379/0"
    import psycopg

    for user in ("root", "postgres"):
        url = f"postgresql://{user}@127.0.0.1:5432/test"
        try:
            psycopg.connect(url, connect_timeout=3).close()
            return url
        except psycopg.Error:
            continue
    if os.environ.get("CI"):
        pytest.fail("no PostgreSQL role can connect to the test database")
    pytest.skip("no PostgreSQL role can connect to the test database")


@contextlib.contextmanager
def _private_schema(url: str) -> Iterator[str]:
    """A schema of the test's own in the shared database (dropped after), as the URL to use."""
    import psycopg

    name = f"overture_queue_{uuid.uuid4().hex[:12]}"
    with psycopg.connect(url, autocommit=True) as conn:
        conn.execute(f'CREATE SCHEMA "{name}"')
    try:
        options = urllib.parse.quote(f"-csearch_path={name}")
        yield url.replace("postgresql://", "postgresql+psycopg://", 1) + f"?options={options}"
    finally:
        with psycopg.connect(url, autocommit=True) as conn:
            conn.execute(f'DROP SCHEMA "{name}" CASCADE')


@pytest.mark.scale
@pytest.mark.parametrize(("kind", "huey_class"), [("redis", "RedisHuey"), ("pg", "PostgresHuey")])
def test_scaled_out_queues_carry_job_ids_between_instances(
    tmp_path: Path, kind: str, huey_class: str
) -> None:
    with contextlib.ExitStack() as stack:
        url = _server_url(kind)
        if kind == "pg":  # huey's tables in a schema of this test's, not in public
            url = stack.enter_context(_private_schema(url))
        _carry_job_ids(Settings(data_dir=tmp_path, queue_url=url,
                                queue_name=f"t{uuid.uuid4().hex[:12]}"), huey_class)  # fmt: skip


def _carry_job_ids(settings: Settings, huey_class: str) -> None:
    api_side = JobQueue(settings)
    seen: list[str] = []
    worker_side = JobQueue(settings, handler=seen.append)
    try:
        assert type(api_side.huey).__name__ == huey_class
        api_side.ping()
        api_side.enqueue("d" * 32)
        api_side.enqueue("e" * 32)
        assert api_side.depth() == 2
        for _ in range(2):
            worker_side.huey.execute(worker_side.huey.dequeue())
        assert sorted(seen) == ["d" * 32, "e" * 32]
        assert api_side.depth() == 0
    finally:
        api_side.huey.flush()
        api_side.close()
        worker_side.close()
