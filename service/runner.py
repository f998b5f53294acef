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
enqueued again (huey's SIGNAL_INTERRUPTED), then the workers exit. If one child dies on its
own the supervisor stops the other and exits 1, for systemd or the like to restart the whole.

Bounded: SIGTERM to ``serve``, ``api`` or ``worker`` ends every process it started within
``OVERTURE_SHUTDOWN_SECONDS`` (:attr:`Settings.shutdown_seconds`), whatever a render does. A
render stuck in C code, or blocked writing to an encoder that no longer reads, never sees the
interrupt, so:

- the consumer gives its workers :func:`worker_grace_seconds` (the setting less
  :data:`KILL_RESERVE_SECONDS`), then SIGKILLs each worker still alive with everything under
  it (ffmpeg), and releases the jobs those workers held (found by the lease owner,
  ``host:pid:nonce``): queued again at once, the attempt not counted, enqueued for the next
  worker, instead of waiting for the lease to expire;
- the supervisor, at the setting, SIGKILLs whatever of its children's trees is left and
  releases their jobs the same way;
- ``overture worker`` and ``overture api`` also arm a watchdog when the signal comes: if the
  process is still there at the setting (its own main loop stuck), it kills its tree and exits.

Every child dies with its parent (Linux ``PR_SET_PDEATHSIG``): SIGTERM for the supervisor's
children, SIGKILL for huey's forked workers (a lease then covers the job) and for the ffmpeg a
render starts (:mod:`engine.media`), so no process outlives a killed supervisor or consumer.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib
import logging
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from types import FrameType
from typing import TYPE_CHECKING, Any

from huey.consumer import Consumer

from service.settings import Settings

if TYPE_CHECKING:
    from huey import Huey

    from service.queue import JobQueue
    from service.store import JobStore
    from service.sweeper import Sweeper

logger = logging.getLogger("overture.runner")

# Of Settings.shutdown_seconds, what the consumer keeps for killing its stuck workers and
# releasing their jobs (before the supervisor's own deadline): the workers get the rest.
KILL_RESERVE_SECONDS = 1.5
# Longest pause of an idle worker between two polls of a SQLite queue (Redis and PostgreSQL
# block on the server instead): the pick-up latency of a job on an idle service. At 0.5 s a
# job waited 0.25 s on average (measured median 0.43 s under load, bench/accounts.py); a poll
# is one indexed read of a local file, so ten a second per idle worker cost nothing.
POLL_MAX_SECONDS = 0.1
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


# Looked up before any fork: a child must not dlopen or dlsym between fork and exec.
_PRCTL = getattr(_libc(), "prctl", None)


def _prctl(option: int, argument: int | ctypes.c_char_p) -> None:
    """Linux's ``prctl(option, argument)``; nothing where the C library has none."""
    if _PRCTL is not None:
        _PRCTL(option, argument, 0, 0, 0)


def die_with_parent(signum: int, *, parent: int | None = None) -> None:
    """Ask Linux to send ``signum`` to this process when its parent exits; exit at once if
    the parent (``parent``, by default the one now) is already gone."""
    parent = os.getppid() if parent is None else parent
    _prctl(_PR_SET_PDEATHSIG, signum)
    if os.getppid() != parent:  # the parent died before the request was in place
        os._exit(1)


def descendants(pid: int) -> list[int]:
    """Every process under ``pid`` (read from ``/proc``; empty once it is gone)."""
    found: list[int] = []
    todo = [pid]
    while todo:
        parent = todo.pop()
        try:
            tasks = list(Path(f"/proc/{parent}/task").iterdir())
        except OSError:
            continue
        for task in tasks:
            try:
                children = [int(c) for c in (task / "children").read_text().split()]
            except OSError:
                continue
            found.extend(children)
            todo.extend(children)
    return found


def kill_tree(pid: int) -> list[int]:
    """SIGKILL ``pid`` and everything under it; returns the pids signalled.

    The tree is read first, the children killed before the parent, so that none is
    re-parented to init between the read and the kill."""
    pids = [*reversed(descendants(pid)), pid]
    for target in pids:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.kill(target, signal.SIGKILL)
    return pids


def release_jobs_of(
    settings: Settings,
    pids: Sequence[int],
    *,
    store: JobStore | None = None,
    queue: JobQueue | None = None,
) -> list[str]:
    """Give back the running jobs whose lease owner is one of ``pids`` on this host (they were
    SIGKILLed mid-render by a shutdown): queued again without counting the attempt, and
    enqueued, so another worker takes each at once. Returns their ids. Never raises: the
    lease expiry remains the fallback. ``store`` / ``queue``: open ones to use (else made
    here and closed)."""
    from service.queue import JobQueue
    from service.store import JobStore

    prefixes = tuple(f"{socket.gethostname()}:{pid}:" for pid in pids)
    released: list[str] = []
    if not prefixes:
        return released
    job_store = store
    job_queue = queue
    try:
        if job_store is None:
            job_store = JobStore.from_url(settings.resolved_database_url)
        cursor = None
        while True:
            page, cursor = job_store.list(status="running", limit=200, cursor=cursor)
            for job in page:
                owner = job.lease_owner
                if owner and owner.startswith(prefixes) and job_store.release(job.id, owner):
                    released.append(job.id)
            if cursor is None:
                break
        if released:
            if job_queue is None:
                job_queue = JobQueue(settings)
            for job_id in released:
                job_queue.enqueue(job_id)  # else the sweeper's requeue timer finds it
            logger.warning(
                "released %d job(s) of killed worker(s) %s: %s",
                len(released),
                ", ".join(map(str, pids)),
                ", ".join(released),
            )
    except Exception:
        logger.exception("could not release the jobs of killed workers %s", list(pids))
    finally:
        if store is None and job_store is not None:
            job_store.close()
        if queue is None and job_queue is not None:
            job_queue.close()
    return released


def arm_watchdog(seconds: float, what: str) -> None:
    """In ``seconds``, if this process still runs, kill everything under it and exit 1: the
    bound on a shutdown even when the process's own main loop is stuck. Once per process."""
    global _WATCHDOG
    if _WATCHDOG is not None:
        return

    def fire() -> None:
        logger.error("%s did not stop within %.1fs: killing it", what, seconds)
        for child in children_now():
            kill_tree(child)
        os._exit(1)

    _WATCHDOG = threading.Timer(seconds, fire)
    _WATCHDOG.daemon = True
    _WATCHDOG.start()


def children_now() -> list[int]:
    """This process's direct children."""
    me = os.getpid()
    return [pid for pid in descendants(me) if _parent_of(pid) == me]


def _parent_of(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    return int(stat.rsplit(")", 1)[1].split()[1])


_WATCHDOG: threading.Timer | None = None


def set_process_name(name: str) -> None:
    """Set ``/proc/self/comm`` (what ``ps -o comm`` and ``top`` show; 15 bytes at most)."""
    _prctl(_PR_SET_NAME, ctypes.c_char_p(name.encode()[:15]))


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
        # Within the shutdown bound, with room for the lifespan's shutdown after it.
        "timeout_graceful_shutdown": max(
            1, int(min(API_GRACEFUL_SECONDS, settings.shutdown_seconds / 2))
        ),
    }
    if processes > 1:
        uvicorn.run(APP_FACTORY, factory=True, workers=processes, **options)  # type: ignore[arg-type]
        return 0
    from service.api.app import create_app

    config = uvicorn.Config(create_app(settings), **options)  # type: ignore[arg-type]
    _bounded_server(config, settings.shutdown_seconds).run()
    return 0


def _bounded_server(config: Any, shutdown_seconds: float) -> Any:
    """A uvicorn server bounded by ``shutdown_seconds`` (uvicorn is imported only here: the
    consumer and the command line have no use for it)."""
    import uvicorn

    class BoundedServer(uvicorn.Server):
        """uvicorn's server, with :func:`arm_watchdog` at the first SIGTERM / SIGINT: an
        open request or a lifespan hook that never ends cannot hold the shutdown forever."""

        def __init__(self, config: uvicorn.Config, shutdown_seconds: float) -> None:
            super().__init__(config)
            self.shutdown_seconds = shutdown_seconds

        def handle_exit(self, sig: int, frame: FrameType | None) -> None:
            arm_watchdog(self.shutdown_seconds, "the API")
            super().handle_exit(sig, frame)

    return BoundedServer(config, shutdown_seconds)


# -- the consumer ----------------------------------------------------------------------------


def _forked_by_huey() -> None:
    # huey's scheduler and workers are forked from the consumer: they die with it.
    die_with_parent(signal.SIGKILL)


def _worker_started() -> None:
    from service.settings import get_settings
    from service.worker import limit_memory, warm_up

    set_process_name(WORKER_PROCESS_NAME)
    # Before the warm-up, which so proves that a small render fits in the limit. The setting
    # is read from this process's environment (OVERTURE_WORKER_MEMORY_BYTES), like the rest.
    try:
        limit = limit_memory(get_settings().worker_memory_bytes)
    except (OSError, ValueError):
        logger.exception("could not apply the worker memory limit")
    else:
        if limit is not None:
            logger.info("worker %d: address space limited to %d bytes", os.getpid(), limit)
    started = time.monotonic()
    try:
        warm_up()
        if get_settings().storage_kind == "s3":
            # boto3 and botocore take most of a second to import: not on the first job.
            importlib.import_module("service.storage.s3")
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


def worker_grace_seconds(shutdown_seconds: float) -> float:
    """How long the consumer lets interrupted workers stop by themselves before it kills
    them: the shutdown bound less :data:`KILL_RESERVE_SECONDS` (at least half of it)."""
    return max(shutdown_seconds - KILL_RESERVE_SECONDS, shutdown_seconds / 2)


class _SweepingConsumer(Consumer):
    """huey's consumer, ticking the sweeper from its main loop (see :class:`Sweeper` for why
    not from a thread of its own), with a bounded stop: workers that do not exit within
    :func:`worker_grace_seconds` are SIGKILLed with their children and their jobs released."""

    def __init__(
        self, huey: Huey, *, sweeper: Sweeper, settings: Settings, **options: object
    ) -> None:
        super().__init__(huey, **options)
        self.sweeper = sweeper
        # The sweeper refills an empty queue with as many queued jobs as there are workers.
        sweeper.workers = int(self.workers)
        self.settings = settings

    def loop(self, health_check_ts: float | None = None) -> float | None:
        self.sweeper.tick()
        return super().loop(health_check_ts)

    def _handle_signal(self, signum: int, frame: FrameType | None) -> None:
        if signum in (signal.SIGTERM, signal.SIGINT):
            # Whatever happens to the main loop, the process ends within the bound.
            arm_watchdog(self.settings.shutdown_seconds, "the consumer")
        super()._handle_signal(signum, frame)

    def stop(self, graceful: bool = False) -> None:
        deadline = time.monotonic() + worker_grace_seconds(self.settings.shutdown_seconds)
        super().stop(graceful=graceful)  # SIGTERM: interrupt now; SIGINT: join, then interrupt
        self._kill_stragglers(deadline)

    def _kill_stragglers(self, deadline: float) -> None:
        """Wait for the workers and the scheduler until ``deadline``; SIGKILL the rest with
        everything under them, and release the jobs the killed workers held."""
        procs = [proc for _, proc in self.worker_threads] + [self.scheduler]
        for proc in procs:
            proc.join(max(deadline - time.monotonic(), 0))
        stuck = [proc for proc in procs if proc.is_alive()]
        if not stuck:
            return
        killed: list[int] = []
        for proc in stuck:
            logger.warning("worker %d did not stop in time (a stuck render): killing it", proc.pid)
            killed.extend(kill_tree(proc.pid))
        for proc in stuck:
            proc.join()
        release_jobs_of(self.settings, killed, store=self.sweeper.store, queue=self.sweeper.queue)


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
    from service.webhooks import WebhookSender
    from service.worker import JobRunner

    settings.ensure_dirs()
    if migrate:
        migrate_database(settings)
    count = workers or settings.worker_count
    runner = JobRunner(settings)
    queue = JobQueue(settings, handler=runner.run)
    queue.huey.signal(SIGNAL_INTERRUPTED)(runner.on_interrupted)
    queue.huey.on_startup("overture-worker-name")(_worker_started)
    queue.huey.on_startup("overture-interrupt-latch")(runner.latch_interrupts)

    sweeper = Sweeper(settings)
    requeue_queued(sweeper.store, sweeper.queue)
    # The host's webhook deliveries (threads; every database call is guarded against the
    # consumer's forks, see service.webhooks).
    webhooks = WebhookSender(settings)
    webhooks.start()
    # What huey.create_consumer(workers=count, worker_type="process", ...) builds, plus
    # the sweeper tick.
    consumer = _SweepingConsumer(
        queue.huey,
        sweeper=sweeper,
        settings=settings,
        # SIGINT (huey's graceful stop) lets running jobs finish this long, then interrupts.
        shutdown_timeout=worker_grace_seconds(settings.shutdown_seconds),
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
        webhooks.close()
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
        # Runs in the child between fork and exec; the parent's pid is taken before the fork,
        # so that a parent gone before the fork returned is seen too.
        die_with_parent(signal.SIGTERM, parent=parent)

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
        _stop_children(list(children.values()), signals, settings)
        for signum, handler in previous.items():
            signal.signal(signum, handler)
    logger.info("overture stopped")
    return status


def _stop_children(
    children: list[subprocess.Popen[bytes]], signals: list[int], settings: Settings
) -> None:
    """SIGTERM every child and wait; at ``settings.shutdown_seconds`` (or at another Ctrl-C)
    SIGKILL what is left of each child's tree and release the jobs its workers held."""
    seen = signals.count(signal.SIGINT)
    for proc in children:
        if proc.poll() is None:
            proc.send_signal(signal.SIGTERM)
    deadline = time.monotonic() + settings.shutdown_seconds
    while any(proc.poll() is None for proc in children):
        if time.monotonic() > deadline or signals.count(signal.SIGINT) > seen:
            logger.warning("children did not stop in time: killing them")
            killed: list[int] = []
            for proc in children:
                if proc.poll() is None:
                    killed.extend(kill_tree(proc.pid))
            for proc in children:
                proc.wait()
            release_jobs_of(settings, killed)
            break
        time.sleep(0.05)
    # A child that exited by itself may have left processes behind (its own killed
    # workers' encoders are covered by PR_SET_PDEATHSIG; this is for anything else in its
    # process group, which is the child's pid).
    for proc in children:
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(proc.pid, signal.SIGKILL)
