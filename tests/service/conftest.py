"""Fixtures of the service tests: settings on a temporary data folder, a migrated job table,
jobs stored as the API stores them, and the REAL ``overture serve`` in a subprocess.

Every test under ``tests/service`` gets these fixtures by name (never import a conftest: plain
helpers live in ``service_process`` and ``api_helpers``, imported by name, see
``[tool.pytest.ini_options]``):

``running_service``
    A :class:`ServiceProcess`: ``overture serve --port <free port>`` started as a subprocess
    with ``OVERTURE_DATA_DIR`` on a temporary folder, one worker process and short
    lease / heartbeat / sweep settings (:data:`FAST_RECOVERY`). It is ready when the fixture
    returns (``/healthz`` polled, no sleeps); at teardown it gets SIGTERM (SIGKILL if it does
    not stop) and its log is printed when the test failed. Use ``running_service.url``,
    ``.client`` (an ``httpx.Client`` on the base URL), ``.submit(...)``, ``.job(id)``,
    ``.wait_for_status(id, ...)``, ``.descendants()``, ``.worker_pids()``, ``.stop()``,
    ``.start()`` (again on the same data folder) and ``.store()`` (the job table, read
    directly).

``shared_service``
    The same, module-scoped: one service for every test of a module that only submits jobs
    and reads them back.

``start_service(**env)``
    A factory for a service with other settings (``OVERTURE_*`` variables); every one started
    is stopped at teardown.

``settings``, ``store``, ``job_queue``, ``make_job``
    For tests that run parts in-process: ``Settings`` on ``tmp_path / "data"``, the migrated
    :class:`JobStore`, the :class:`JobQueue` (SqliteHuey file in the data folder) and
    ``make_job(foreground_path, spec=..., background=...)`` which stores the inputs and the
    row exactly as ``POST /v1/jobs`` does.

``client``, ``client_with(**settings)``
    In-process API tests: a ``TestClient`` of ``create_app`` on a temporary data folder with
    its lifespan running (``client.settings`` is its Settings), or a factory of them with
    other settings; all are closed at teardown.
"""

from __future__ import annotations

import os
import shutil
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from api_helpers import api_client, make_settings
from fastapi.testclient import TestClient
from service_process import FAST_RECOVERY, ServiceProcess, wait_for

from engine.spec import OvertureSpec
from service.files import JobFiles
from service.migrate import upgrade
from service.queue import JobQueue
from service.settings import Settings
from service.store import JobRecord, JobStore


@pytest.fixture
def start_service(
    tmp_path: Path, request: pytest.FixtureRequest
) -> Iterator[Callable[..., ServiceProcess]]:
    """``start_service(**env)`` -> a started :class:`ServiceProcess` (``FAST_RECOVERY``
    settings, updated by ``env``); all are stopped at teardown."""
    started: list[ServiceProcess] = []

    def start(**env: str) -> ServiceProcess:
        index = len(started)
        data_dir = tmp_path / f"service-{index}"
        log_dir = tmp_path / f"service-{index}-logs"
        log_dir.mkdir(parents=True)
        service = ServiceProcess(data_dir, {**FAST_RECOVERY, **env}, log_dir)
        started.append(service)
        return service.start()

    yield start
    failed = getattr(request.node, "rep_call", None)
    for service in started:
        service.close()
        if failed is not None and failed.failed:
            print(service.output()[-8000:], file=sys.stderr)


@pytest.fixture
def running_service(start_service: Callable[..., ServiceProcess]) -> ServiceProcess:
    """The real ``overture serve`` on a free port, ready (see the module docstring)."""
    return start_service()


@pytest.fixture(scope="module")
def shared_service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceProcess]:
    """One ``overture serve`` for the tests of a module that only submit jobs and read them
    back (saves a start per test); tests that stop, kill or restart use ``running_service``."""
    root = tmp_path_factory.mktemp("shared-service")
    (root / "logs").mkdir()
    service = ServiceProcess(root / "data", dict(FAST_RECOVERY), root / "logs")
    try:
        yield service.start()
    finally:
        service.close()


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    # Lets fixtures see whether the test failed, to print the service's log only then.
    outcome = yield
    report = outcome.get_result()
    setattr(item, f"rep_{report.when}", report)


# -- in-process parts ------------------------------------------------------------------------


@pytest.fixture
def settings(tmp_path: Path) -> Settings:
    data = tmp_path / "data"
    result = Settings(
        data_dir=data,
        lease_seconds=3,
        heartbeat_seconds=0.2,
        sweep_seconds=0.5,
        requeue_after_seconds=5,
        max_attempts=3,
        workers=1,
    )
    result.ensure_dirs()
    return result


@pytest.fixture
def store(settings: Settings) -> Iterator[JobStore]:
    job_store = JobStore.from_url(settings.resolved_database_url)
    upgrade(job_store.engine)
    yield job_store
    job_store.close()


@pytest.fixture
def job_queue(settings: Settings) -> Iterator[JobQueue]:
    queue = JobQueue(settings)
    yield queue
    queue.close()


MakeJob = Callable[..., JobRecord]


@pytest.fixture(name="wait_for")
def wait_for_fixture() -> Callable[..., Any]:
    """:func:`wait_for` for the test modules (poll a condition with a deadline)."""
    return wait_for


@pytest.fixture
def make_job(settings: Settings, store: JobStore) -> MakeJob:
    """``make_job(foreground, spec=None, background=None, max_attempts=None)`` stores the
    input files under the job folder and inserts the queued row, as ``POST /v1/jobs`` does:
    the stored spec is ``OvertureSpec.to_mapping()`` plus ``format`` and
    ``thumbnail_width``."""

    def make(
        foreground: Path,
        spec: dict[str, Any] | None = None,
        *,
        background: Path | None = None,
        max_attempts: int | None = None,
    ) -> JobRecord:
        wanted = dict(spec or {})
        fmt = wanted.pop("format", "mp4")
        thumbnail_width = wanted.pop("thumbnail_width", 160)
        engine_spec = OvertureSpec.from_mapping(wanted)
        stored = {**engine_spec.to_mapping(), "format": fmt, "thumbnail_width": thumbnail_width}
        job_id = os.urandom(16).hex()
        files = JobFiles(settings.files_path, job_id)
        inputs: dict[str, str | None] = {"foreground": None, "background": None}
        for role, source in (("foreground", foreground), ("background", background)):
            if source is None:
                continue
            target = files.input_path(role, source.suffix)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copyfile(source, target)
            inputs[role] = str(target.relative_to(files.folder))
        job, created = store.create(
            stored,
            inputs,
            frames_total=engine_spec.total_frames,
            max_attempts=max_attempts or settings.max_attempts,
            job_id=job_id,
        )
        assert created
        return job

    return make


# -- in-process API ----------------------------------------------------------------------------


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with api_client(make_settings(tmp_path)) as c:
        yield c


@pytest.fixture
def client_with(tmp_path: Path) -> Iterator[Callable[..., TestClient]]:
    """``client_with(**settings)``: a client of an app with those settings."""
    stack: list[Any] = []

    def make(**overrides: Any) -> TestClient:
        manager = api_client(make_settings(tmp_path / f"app{len(stack)}", **overrides))
        stack.append(manager)
        return manager.__enter__()

    yield make
    for manager in reversed(stack):
        manager.__exit__(None, None, None)
