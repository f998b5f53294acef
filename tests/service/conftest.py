"""Fixtures of the service tests: settings on a temporary data folder, a migrated job table,
jobs stored as the API stores them, and the REAL ``overture serve`` in a subprocess.

Reusable by any test under ``tests/service`` (or a conftest that imports these fixtures):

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
"""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import signal
import subprocess
import sys
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from waiting import free_port
from waiting import wait_for as _wait_for

from engine.spec import OvertureSpec
from service.files import JobFiles
from service.migrate import upgrade
from service.queue import JobQueue
from service.settings import Settings
from service.store import JobRecord, JobStore

REPO = Path(__file__).resolve().parents[2]
OVERTURE = [sys.executable, "-m", "service.cli"]

# Short enough that a killed worker's job is recovered within seconds, long enough that a
# busy 2-core machine does not expire a healthy worker's lease between two heartbeats.
FAST_RECOVERY = {
    "OVERTURE_LEASE_SECONDS": "3",
    "OVERTURE_HEARTBEAT_SECONDS": "0.5",
    "OVERTURE_SWEEP_SECONDS": "0.5",
    "OVERTURE_REQUEUE_AFTER_SECONDS": "5",
    "OVERTURE_MAX_ATTEMPTS": "3",
    "OVERTURE_WORKERS": "1",
}
FINAL = ("succeeded", "failed", "canceled")


def wait_for(
    condition: Callable[[], Any], *, timeout: float, interval: float = 0.05, what: str = ""
) -> Any:
    """:func:`waiting.wait_for`, where only HTTP and socket errors mean "not yet"."""
    return _wait_for(
        condition,
        timeout=timeout,
        interval=interval,
        what=what,
        retry_on=(httpx.HTTPError, OSError),
    )


# -- processes, read from /proc ---------------------------------------------------------------


def children_of(pid: int) -> list[int]:
    out: list[int] = []
    try:
        for task in Path(f"/proc/{pid}/task").iterdir():
            out.extend(int(p) for p in (task / "children").read_text().split())
    except (FileNotFoundError, ProcessLookupError):
        pass
    return out


def descendants_of(pid: int) -> list[int]:
    found: list[int] = []
    todo = children_of(pid)
    while todo:
        child = todo.pop()
        found.append(child)
        todo.extend(children_of(child))
    return found


def start_time(pid: int) -> int | None:
    """The process's start time in clock ticks (tells a pid apart from a reused one)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    return int(stat.rsplit(")", 1)[1].split()[19])


def is_running(pid: int, started: int | None) -> bool:
    """Alive and not a zombie, and the same process (same start time)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return False
    fields = stat.rsplit(")", 1)[1].split()
    return fields[0] != "Z" and int(fields[19]) == started


def comm(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/comm").read_text().strip()
    except (FileNotFoundError, ProcessLookupError):
        return ""


# -- the real service ------------------------------------------------------------------------


class ServiceProcess:
    """``overture serve`` in a subprocess on a free loopback port (see the module docstring)."""

    def __init__(self, data_dir: Path, env: dict[str, str], log_dir: Path) -> None:
        self.data_dir = data_dir
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.env = {
            **{k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")},
            "PYTHONUNBUFFERED": "1",
            "OVERTURE_DATA_DIR": str(data_dir),
            **env,
        }
        self.log_dir = log_dir
        self.starts = 0
        self.popen: subprocess.Popen[bytes] | None = None
        self.client = httpx.Client(base_url=self.url, timeout=30)

    # process control

    @property
    def pid(self) -> int:
        assert self.popen is not None
        return self.popen.pid

    @property
    def log(self) -> Path:
        return self.log_dir / f"serve-{self.starts}.log"

    def start(self, timeout: float = 60) -> ServiceProcess:
        """Start ``overture serve`` (again, on the same data folder) and wait for /healthz."""
        assert self.popen is None or self.popen.poll() is not None, "already running"
        self.starts += 1
        with self.log.open("wb") as log:
            self.popen = subprocess.Popen(
                [*OVERTURE, "serve", "--port", str(self.port)],
                cwd=REPO,
                env=self.env,
                stdin=subprocess.DEVNULL,
                stdout=log,
                stderr=subprocess.STDOUT,
            )

        def healthy() -> bool:
            assert self.popen is not None
            if self.popen.poll() is not None:
                raise AssertionError(f"overture serve exited:\n{self.output()}")
            return httpx.get(f"{self.url}/healthz", timeout=2).status_code == 200

        wait_for(healthy, timeout=timeout, interval=0.1, what="overture serve's /healthz")
        # The workers are up when the consumer has forked them.
        wait_for(lambda: self.worker_pids(), timeout=timeout, what="the worker processes")
        return self

    def stop(self, timeout: float = 30) -> int:
        """SIGTERM the supervisor and wait; returns its exit status."""
        assert self.popen is not None
        if self.popen.poll() is None:
            self.popen.send_signal(signal.SIGTERM)
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.kill_all()
                raise AssertionError(f"overture serve ignored SIGTERM:\n{self.output()}") from None
        return int(self.popen.returncode)

    def kill_all(self) -> None:
        for pid in [*descendants_of(self.pid), self.pid]:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
        assert self.popen is not None
        self.popen.wait(timeout=30)

    def output(self) -> str:
        logs = sorted(self.log_dir.glob("serve-*.log"))
        return "\n".join(f"===== {p.name}\n{p.read_text(errors='replace')}" for p in logs)

    def descendants(self) -> list[int]:
        return descendants_of(self.pid)

    def snapshot(self) -> list[tuple[int, int | None]]:
        """``(pid, start time)`` of the supervisor and every process under it."""
        return [(pid, start_time(pid)) for pid in [self.pid, *self.descendants()]]

    @staticmethod
    def alive(snapshot: list[tuple[int, int | None]]) -> list[int]:
        """The processes of a :meth:`snapshot` still running (zombies and reused pids not)."""
        return [pid for pid, started in snapshot if is_running(pid, started)]

    def worker_pids(self) -> list[int]:
        """huey's job-running worker processes (named ``overture-worker``)."""
        from service.runner import WORKER_PROCESS_NAME

        return [p for p in self.descendants() if comm(p) == WORKER_PROCESS_NAME]

    # HTTP

    def submit(
        self,
        foreground: bytes,
        spec: dict[str, Any] | None = None,
        *,
        background: bytes | None = None,
        filename: str = "foreground.png",
    ) -> dict[str, Any]:
        """``POST /v1/jobs`` as a client does; asserts 202 and returns the Job."""
        files = {"foreground": (filename, foreground, "image/png")}
        if background is not None:
            files["background"] = ("background.png", background, "image/png")
        response = self.client.post("/v1/jobs", files=files, data={"spec": json.dumps(spec or {})})
        assert response.status_code == 202, response.text
        return response.json()

    def job(self, job_id: str) -> dict[str, Any]:
        response = self.client.get(f"/v1/jobs/{job_id}")
        assert response.status_code == 200, response.text
        return response.json()

    def wait_for_status(
        self, job_id: str, statuses: tuple[str, ...] = FINAL, timeout: float = 60
    ) -> dict[str, Any]:
        def reached() -> dict[str, Any] | None:
            job = self.job(job_id)
            return job if job["status"] in statuses else None

        return wait_for(reached, timeout=timeout, what=f"job {job_id} to reach {statuses}")

    def store(self) -> JobStore:
        """The job table, read directly (to see what the API does not show: lease owners)."""
        return JobStore.from_url(f"sqlite:///{(self.data_dir / 'overture.db').resolve()}")

    def close(self) -> None:
        if self.popen is not None and self.popen.poll() is None:
            with contextlib.suppress(AssertionError):  # it was killed; the log tells why
                self.stop()
        self.client.close()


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
