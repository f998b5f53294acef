"""The REAL ``overture serve`` in a subprocess, and the processes under it read from /proc:
what the service tests' fixtures (``conftest.py``) hand out, and what a test that starts or
stops the service itself imports."""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import httpx
from waiting import free_port
from waiting import wait_for as _wait_for

from service.store import JobStore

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
