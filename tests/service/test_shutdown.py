"""SIGTERM to ``overture worker`` / ``overture serve`` while a render is stuck ends every
process they started within ``OVERTURE_SHUTDOWN_SECONDS`` and gives the job back (queued,
attempt not counted) for another worker, without waiting for its lease to expire.

Two genuinely stuck renders, made from outside the worker (nothing of ours is mocked):

``encoder``
    the render's ffmpeg is stopped with SIGSTOP: it no longer reads its pipe, the writer
    blocks in ``write`` and the render waits on it (an encoder that hangs);
``render``
    the worker process itself is stopped: it cannot run the interrupt huey raises in it, as
    a render spinning in C code cannot.

The leases are long (60 s), so a job found queued again was released by the shutdown.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
from service_process import (
    OVERTURE,
    REPO,
    ServiceProcess,
    comm,
    descendants_of,
    is_running,
    start_time,
    wait_for,
)

from service.queue import JobQueue
from service.runner import WORKER_PROCESS_NAME
from service.settings import Settings
from service.store import JobStore

SHUTDOWN_SECONDS = 3.0
# Beyond the bound: the time for the kernel to reap what was killed, on a busy 2-core box.
MARGIN_SECONDS = 2.0
# Long enough to keep an honest render going while the test stops part of it; never finished.
STUCK_SPEC = {"frames": 1800, "hold": 0, "width": 1280, "height": 720}
# The bounds are the product's, measured with no other test running beside these.
pytestmark = pytest.mark.exclusive
ENV = {
    "OVERTURE_SHUTDOWN_SECONDS": str(SHUTDOWN_SECONDS),
    "OVERTURE_LEASE_SECONDS": "60",
    "OVERTURE_HEARTBEAT_SECONDS": "0.5",
    "OVERTURE_SWEEP_SECONDS": "0.5",
    "OVERTURE_WORKERS": "1",
}


def _ffmpeg_under(pid: int) -> list[int]:
    return [p for p in descendants_of(pid) if comm(p).startswith("ffmpeg")]


def _make_stuck(root: int, how: str) -> None:
    """Wait for the render's encoder under ``root``, then stop the encoder or the worker."""
    encoders = wait_for(lambda: _ffmpeg_under(root), timeout=60, what="the render's ffmpeg")
    if how == "encoder":
        os.kill(encoders[0], signal.SIGSTOP)
    else:
        workers = [p for p in descendants_of(root) if comm(p) == WORKER_PROCESS_NAME]
        assert len(workers) == 1
        os.kill(workers[0], signal.SIGSTOP)


def _stop_and_time(
    process: subprocess.Popen[bytes], root_snapshot: list[tuple[int, int | None]]
) -> float:
    """SIGTERM ``process``; the seconds until it and every process of the snapshot are gone."""
    started = time.monotonic()
    process.send_signal(signal.SIGTERM)
    timeout = SHUTDOWN_SECONDS + MARGIN_SECONDS

    def all_gone() -> bool:
        process.poll()
        return not [pid for pid, began in root_snapshot if is_running(pid, began)]

    try:
        wait_for(all_gone, timeout=timeout, interval=0.02, what="every process to end")
    finally:
        for pid, began in root_snapshot:  # never leave a stopped process behind
            if is_running(pid, began):
                os.kill(pid, signal.SIGKILL)
    return time.monotonic() - started


def _snapshot(pid: int) -> list[tuple[int, int | None]]:
    return [(p, start_time(p)) for p in [pid, *descendants_of(pid)]]


def _assert_released(store: JobStore, job_id: str) -> None:
    job = store.get(job_id)
    assert job is not None
    assert (job.status, job.attempts, job.lease_owner) == ("queued", 0, None), job


@pytest.mark.e2e
@pytest.mark.parametrize("how", ["encoder", "render"])
def test_sigterm_to_worker_with_a_stuck_render(
    tmp_path: Path, settings: Settings, store: JobStore, make_job, foreground: Path, how: str
) -> None:
    job = make_job(foreground, STUCK_SPEC)
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env.update(ENV, PYTHONUNBUFFERED="1", OVERTURE_DATA_DIR=str(settings.data_dir))
    log = tmp_path / "worker.log"
    with log.open("wb") as out:
        worker = subprocess.Popen(
            [*OVERTURE, "worker", "--no-migrate"], cwd=REPO, env=env,
            stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        queue = JobQueue(settings)
        queue.enqueue(job.id)
        queue.close()
        _make_stuck(worker.pid, how)
        elapsed = _stop_and_time(worker, _snapshot(worker.pid))
        print(f"worker, stuck {how}: every process gone {elapsed:.2f}s after SIGTERM")
        assert elapsed <= SHUTDOWN_SECONDS + MARGIN_SECONDS
        _assert_released(store, job.id)
        assert worker.wait(timeout=5) == 0
    except BaseException:
        print(log.read_text(errors="replace")[-6000:], file=sys.stderr)
        raise
    finally:
        if worker.poll() is None:
            worker.kill()
            worker.wait()


@pytest.mark.e2e
@pytest.mark.parametrize("how", ["encoder", "render"])
def test_sigterm_to_serve_with_a_stuck_render(start_service, foreground: Path, how: str) -> None:
    service: ServiceProcess = start_service(**ENV)
    job = service.submit(foreground.read_bytes(), STUCK_SPEC)
    _make_stuck(service.pid, how)
    assert service.popen is not None
    elapsed = _stop_and_time(service.popen, service.snapshot())
    print(f"serve, stuck {how}: every process gone {elapsed:.2f}s after SIGTERM")
    assert elapsed <= SHUTDOWN_SECONDS + MARGIN_SECONDS
    store = service.store()
    try:
        _assert_released(store, job["id"])
    finally:
        store.close()


@pytest.mark.e2e
def test_the_encoder_dies_with_a_killed_worker(
    tmp_path: Path, settings: Settings, store: JobStore, make_job, foreground: Path
) -> None:
    # A worker killed from outside (the out-of-memory killer, kill -9) runs no clean-up of
    # its own: its ffmpeg must not be re-parented to init and go on (PR_SET_PDEATHSIG).
    job = make_job(foreground, STUCK_SPEC)
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env.update(ENV, PYTHONUNBUFFERED="1", OVERTURE_DATA_DIR=str(settings.data_dir))
    worker = subprocess.Popen(
        [*OVERTURE, "worker", "--no-migrate"], cwd=REPO, env=env,
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    encoder, began = 0, None
    try:
        queue = JobQueue(settings)
        queue.enqueue(job.id)
        queue.close()
        encoder = wait_for(lambda: _ffmpeg_under(worker.pid), timeout=60, what="ffmpeg")[0]
        began = start_time(encoder)
        render = [p for p in descendants_of(worker.pid) if comm(p) == WORKER_PROCESS_NAME][0]
        # Stopped, it cannot see the end of its input and exit by itself: it stands for an
        # encoder busy with a huge frame (issue 9, point 1), which would go on for minutes.
        os.kill(encoder, signal.SIGSTOP)
        os.kill(render, signal.SIGKILL)
        wait_for(lambda: not is_running(encoder, began), timeout=5, what="ffmpeg to die")
    finally:
        if is_running(encoder, began):
            os.kill(encoder, signal.SIGKILL)
        worker.send_signal(signal.SIGTERM)
        worker.wait(timeout=30)


@pytest.mark.e2e
def test_sigterm_to_api_with_an_open_event_stream(
    tmp_path: Path, settings: Settings, store: JobStore, make_job, foreground: Path
) -> None:
    # An event stream of a queued job never ends by itself (no worker here): the API must
    # still be gone within the bound.
    import httpx
    from waiting import free_port

    job = make_job(foreground)
    port = free_port()
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env.update(ENV, PYTHONUNBUFFERED="1", OVERTURE_DATA_DIR=str(settings.data_dir))
    api = subprocess.Popen(
        [*OVERTURE, "api", "--port", str(port), "--no-migrate"], cwd=REPO, env=env,
        stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for(lambda: httpx.get(f"{url}/healthz").status_code == 200, timeout=60, what="api")
        with (
            httpx.Client(timeout=30) as client,
            client.stream("GET", f"{url}/v1/jobs/{job.id}/events") as stream,
        ):
            lines = stream.iter_lines()
            assert next(line for line in lines if line.startswith("event:")) == "event: status"
            elapsed = _stop_and_time(api, _snapshot(api.pid))
        print(f"api, open event stream: gone {elapsed:.2f}s after SIGTERM")
        # uvicorn re-raises the signal once it has shut down: killed by SIGTERM, cleanly.
        assert api.wait(timeout=5) in (0, -signal.SIGTERM)
    finally:
        if api.poll() is None:
            api.kill()
            api.wait()
