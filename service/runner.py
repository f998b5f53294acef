"""The service's processes: migrate, the API, the consumer, and ``serve`` which runs both.

Process model of ``overture serve``::

    overture serve                 supervisor: migrates, then starts and watches two children
    ├── overture api               uvicorn with service.api.app:create_app(settings)
    └── overture worker            huey's consumer (sweeps in its main loop; re-enqueues
        │                          the table's queued jobs when it starts)
        ├── huey Scheduler         (forked by huey; unused schedules, cheap)
        └── overture-worker x N    huey process workers running service.worker.JobRunner

Shutdown: SIGTERM or Ctrl-C (SIGINT) reaches the supervisor only (its children run in their
own process group, so a terminal's Ctrl-C does not hit them unordered); it sends SIGTERM to
both children and waits. uvicorn closes its listener and finishes open requests; huey's
consumer treats SIGTERM as "interrupt now": each worker's running job is released and
enqueued again (huey's SIGNAL_INTERRUPTED), then the workers exit. A child still alive after
:data:`SHUTDOWN_SECONDS`, or a second signal, gets SIGKILL. If one child dies on its own the
supervisor stops the other and exits 1, for systemd or the like to restart the whole.

Every child dies with its parent (Linux ``PR_SET_PDEATHSIG``): SIGTERM for the supervisor's
children, SIGKILL for huey's forked workers (a lease then covers the job), so no process
outlives a killed supervisor or consumer.
"""

from __future__ import annotations

import ctypes
import logging
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING

from huey.consumer import Consumer

from service.settings import Settings

if TYPE_CHECKING:
    from huey import Huey

    from service.sweeper import Sweeper

logger = logging.getLogger("overture.runner")

# How long the supervisor waits for its children after SIGTERM before it SIGKILLs them.
SHUTDOWN_SECONDS = 20.0
# Longest pause of an idle worker between two polls of a SQLite queue (Redis and PostgreSQL
# block on the server instead): the pick-up latency of a job on an idle service.
POLL_MAX_SECONDS = 0.5
# uvicorn stops waiting for open connections (event streams) after this on shutdown.
API_GRACEFUL_SECONDS = 3
APP_FACTORY = "service.api.app:create_app"
WORKER_PROCESS_NAME = "overture-worker"  # /proc/<pid>/comm of huey's job-running children
PROJECT_ROOT = Path(__file__).resolve().parent.parent

_PR_SET_NAME = 15
_PR_SET_PDEATHSIG = 1


def configure_logging(level: int = logging.INFO) -> None:
    logging.basicConfig(
        level=level,
        format="%(asctime)s %(process)d %(name)s %(levelname)s %(message)s",
        stream=sys.stderr,
    )
    # Alembic announces each of its plugins at INFO on every start.
    logging.getLogger("alembic").setLevel(logging.WARNING)


# -- Linux process helpers -------------------------------------------------------------------


def _libc() -> ctypes.CDLL | None:
    try:
        return ctypes.CDLL(None, use_errno=True)
    except OSError:
        return None


_LIBC = _libc()  # loaded before any fork: a child must not dlopen between fork and exec


def die_with_parent(signum: int) -> None:
    """Ask Linux to send ``signum`` to this process when its parent exits."""
    parent = os.getppid()
    if _LIBC is not None and hasattr(_LIBC, "prctl"):
        _LIBC.prctl(_PR_SET_PDEATHSIG, signum, 0, 0, 0)
    if os.getppid() != parent:  # the parent died before the request was in place
        os._exit(1)


def set_process_name(name: str) -> None:
    """Set ``/proc/self/comm`` (what ``ps -o comm`` and ``top`` show; 15 bytes at most)."""
    if _LIBC is not None and hasattr(_LIBC, "prctl"):
        _LIBC.prctl(_PR_SET_NAME, ctypes.c_char_p(name.encode()[:15]), 0, 0, 0)


# -- migrate ---------------------------------------------------------------------------------


def migrate_database(settings: Settings) -> str | None:
    """Create the data folders and bring the job table to the latest schema; returns the
    revision now in place."""
    from service.migrate import current_revision, upgrade
    from service.store import create_db_engine

    settings.ensure_dirs()
    engine = create_db_engine(settings.resolved_database_url)
    try:
        upgrade(engine)
        return current_revision(engine)
    finally:
        engine.dispose()


# -- the API ---------------------------------------------------------------------------------


def run_api(
    settings: Settings,
    *,
    host: str | None = None,
    port: int | None = None,
    migrate: bool = True,
    processes: int = 1,
) -> int:
    """Serve the HTTP API with uvicorn until SIGTERM / SIGINT (uvicorn's own handling).

    ``processes`` > 1 runs that many uvicorn worker processes on one socket (each builds
    its app with ``create_app()`` from the same ``OVERTURE_*`` environment).
    """
    import uvicorn

    settings.ensure_dirs()
    if migrate:
        migrate_database(settings)
    if host:
        # The app's Host guard defaults on Settings.host (loopback names only when bound to
        # loopback), so it must be the address listened on; the environment carries it to the
        # factory of processes > 1.
        settings = settings.model_copy(update={"host": host})
        os.environ["OVERTURE_HOST"] = host
    options: dict[str, object] = {
        "host": host or settings.host,
        "port": port or settings.port,
        "log_level": "info",
        # One log line per request costs more than the request on a small machine.
        "access_log": False,
        "timeout_graceful_shutdown": API_GRACEFUL_SECONDS,
    }
    if processes > 1:
        uvicorn.run(APP_FACTORY, factory=True, workers=processes, **options)  # type: ignore[arg-type]
        return 0
    from service.api.app import create_app

    uvicorn.Server(uvicorn.Config(create_app(settings), **options)).run()  # type: ignore[arg-type]
    return 0


# -- the consumer ----------------------------------------------------------------------------


def _forked_by_huey() -> None:
    # huey's scheduler and workers are forked from the consumer: they die with it.
    die_with_parent(signal.SIGKILL)


def _worker_started() -> None:
    from service.worker import warm_up

    set_process_name(WORKER_PROCESS_NAME)
    started = time.monotonic()
    try:
        warm_up()
    except Exception:
        # A job would meet the same problem and fail with its reason; nothing to stop for.
        logger.exception("engine warm-up failed")
    else:
        from engine.kernels import kernel_build

        build = kernel_build()
        logger.info(
            "worker %d ready (engine warmed up in %.1fs, %s kernels)",
            os.getpid(),
            time.monotonic() - started,
            build,
        )
        if build != "aot":
            logger.warning(
                "the kernels' ahead-of-time build is missing or older than their sources, so "
                "numba's JIT runs them: run `python -m engine.build_kernels` (the set-up does)"
            )


class _SweepingConsumer(Consumer):
    """huey's consumer, ticking the sweeper from its main loop (see :class:`Sweeper` for why
    not from a thread of its own)."""

    def __init__(self, huey: Huey, *, sweeper: Sweeper, **options: object) -> None:
        super().__init__(huey, **options)
        self.sweeper = sweeper

    def loop(self, health_check_ts: float | None = None) -> float | None:
        self.sweeper.tick()
        return super().loop(health_check_ts)


def run_worker(settings: Settings, *, workers: int | None = None, migrate: bool = True) -> int:
    """Run huey's consumer with process workers until SIGTERM (jobs released at once) or
    SIGINT (huey's graceful stop: running jobs finish first; a second SIGINT interrupts).

    Before consuming, every queued job of the table is enqueued again; the consumer's main
    loop sweeps lost and stale jobs every ``settings.sweep_seconds``.
    """
    from huey.constants import WORKER_PROCESS
    from huey.signals import SIGNAL_INTERRUPTED

    from service.queue import JobQueue
    from service.sweeper import Sweeper, requeue_queued
    from service.worker import JobRunner

    settings.ensure_dirs()
    if migrate:
        migrate_database(settings)
    count = workers or settings.worker_count
    runner = JobRunner(settings)
    queue = JobQueue(settings, handler=runner.run)
    queue.huey.signal(SIGNAL_INTERRUPTED)(runner.on_interrupted)
    queue.huey.on_startup("overture-worker-name")(_worker_started)

    sweeper = Sweeper(settings)
    requeue_queued(sweeper.store, sweeper.queue)
    # What huey.create_consumer(workers=count, worker_type="process", ...) builds, plus
    # the sweeper tick.
    consumer = _SweepingConsumer(
        queue.huey,
        sweeper=sweeper,
        workers=count,
        worker_type=WORKER_PROCESS,
        periodic=False,
        initial_delay=0.05,
        backoff=1.15,
        max_delay=POLL_MAX_SECONDS,
        check_worker_health=True,
        health_check_interval=1,
    )
    os.register_at_fork(after_in_child=_forked_by_huey)
    logger.info("consumer %d: %d process worker(s) on %s", os.getpid(), count, _queue_kind(queue))
    try:
        consumer.run()
    finally:
        sweeper.close()
    return 0


def _queue_kind(queue: object) -> str:
    return type(getattr(queue, "huey", queue)).__name__


# -- serve: the supervisor -------------------------------------------------------------------


def child_command(args: Sequence[str]) -> list[str]:
    """The command line of an ``overture`` child process (this interpreter, this code)."""
    return [sys.executable, "-m", "service.cli", *args]


def _child_env() -> dict[str, str]:
    env = dict(os.environ)
    # The children import the same code as this process, installed or not.
    path = env.get("PYTHONPATH")
    env["PYTHONPATH"] = str(PROJECT_ROOT) + (os.pathsep + path if path else "")
    env.setdefault("PYTHONUNBUFFERED", "1")
    return env


def _spawn(args: Sequence[str]) -> subprocess.Popen[bytes]:
    parent = os.getpid()

    def setup() -> None:
        # Runs in the child between fork and exec.
        if _LIBC is not None and hasattr(_LIBC, "prctl"):
            _LIBC.prctl(_PR_SET_PDEATHSIG, signal.SIGTERM, 0, 0, 0)
        if os.getppid() != parent:
            os._exit(1)

    return subprocess.Popen(
        child_command(args),
        env=_child_env(),
        stdin=subprocess.DEVNULL,
        process_group=0,
        preexec_fn=setup,
    )


def serve(
    settings: Settings,
    *,
    host: str | None = None,
    port: int | None = None,
    workers: int | None = None,
    api_processes: int = 1,
) -> int:
    """Migrate, then run the API and the consumer as child processes until a signal.

    Returns 0 after a requested shutdown, 1 if a child exited on its own.
    """
    host = host or settings.host
    port = port or settings.port
    count = workers or settings.worker_count
    migrate_database(settings)

    signals: list[int] = []
    wake = threading.Event()

    def on_signal(signum: int, _frame: FrameType | None) -> None:
        signals.append(signum)
        wake.set()

    previous = {s: signal.signal(s, on_signal) for s in (signal.SIGTERM, signal.SIGINT)}
    children: dict[str, subprocess.Popen[bytes]] = {}
    status = 0
    try:
        children["api"] = _spawn(
            ["api", "--host", host, "--port", str(port), "--no-migrate"]
            + ["--processes", str(api_processes)]
        )
        children["worker"] = _spawn(["worker", "--workers", str(count), "--no-migrate"])
        logger.info(
            "overture serving on http://%s:%d: supervisor %d, api %d, worker %d (%d processes)",
            host,
            port,
            os.getpid(),
            children["api"].pid,
            children["worker"].pid,
            count,
        )
        while not signals:
            exited = [name for name, proc in children.items() if proc.poll() is not None]
            if exited:
                for name in exited:
                    logger.error("%s exited with %s", name, children[name].returncode)
                status = 1
                break
            wake.wait(0.5)
        if signals:
            logger.info("received %s: shutting down", signal.Signals(signals[0]).name)
    finally:
        _stop_children(list(children.values()), signals)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    logger.info("overture stopped")
    return status


def _stop_children(children: list[subprocess.Popen[bytes]], signals: list[int]) -> None:
    """SIGTERM every child, wait; SIGKILL after SHUTDOWN_SECONDS or at another Ctrl-C."""
    seen = signals.count(signal.SIGINT)
    for proc in children:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + SHUTDOWN_SECONDS
    while any(proc.poll() is None for proc in children):
        if time.monotonic() > deadline or signals.count(signal.SIGINT) > seen:
            logger.warning("children did not stop in time: killing them")
            for proc in children:
                if proc.poll() is None:
                    proc.kill()
            for proc in children:
                proc.wait()
            break
        time.sleep(0.05)
