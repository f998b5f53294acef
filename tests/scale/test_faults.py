"""Faults of a scaled-out deployment, each made for real: killed workers, a restarted Redis, a
dropped PostgreSQL connection, and a job that kills its worker every time.

Every fault is caused from outside the processes (signals, resource limits, servers stopped,
a TCP proxy cut), never by a switch in our own code.
"""

from __future__ import annotations

import contextlib
import io
import os
import re
import resource
import shutil
import socket
import subprocess
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import imageio_ffmpeg
import numpy as np
import pytest
import redis
from PIL import Image

from .conftest import (
    REDIS_HOST,
    REDIS_PORT,
    SMALL_SPEC,
    Cluster,
    PgSchema,
    Proc,
    free_port,
    get_job,
    png_bytes,
    stored_outputs,
    submit,
    wait_for,
)

pytestmark = pytest.mark.scale

FINAL = ("succeeded", "failed", "canceled")
# A job of a few seconds on this machine: long enough to be caught running.
LONG_SPEC = {"frames": 240, "hold": 0, "fps": 24, "format": "mp4", "thumbnail_width": 16}
LONG_IMAGE = (640, 480)


def picture(width: int, height: int) -> bytes:
    """A large picture made quickly (stripes compress well, so the upload stays small)."""
    pixels = np.zeros((height, width, 3), np.uint8)
    pixels[:, ::7, 0] = 255
    pixels[::5, :, 1] = 200
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


def final(api_url: str, job_id: str) -> dict[str, Any] | None:
    job = get_job(api_url, job_id)
    return job if job["status"] in FINAL else None


def wait_final(api_url: str, job_id: str, timeout: float = 120) -> dict[str, Any]:
    return wait_for(
        lambda: final(api_url, job_id), timeout=timeout, interval=0.2, what=f"job {job_id}"
    )


def video_frames(api_url: str, job_id: str, tmp_path: Path) -> int:
    """Download the video through the API and count its frames with ffmpeg."""
    response = httpx.get(f"{api_url}/v1/jobs/{job_id}/video", timeout=30, follow_redirects=True)
    assert response.status_code == 200, response.text
    path = tmp_path / f"{job_id}.mp4"
    path.write_bytes(response.content)
    frames, _seconds = imageio_ffmpeg.count_frames_and_secs(str(path))
    return int(frames)


def owner_host(cluster: Cluster, lease_owner: str) -> Proc:
    """The worker host whose process holds a lease (``host:pid:nonce``)."""
    pid = int(lease_owner.split(":")[1])
    group = os.getpgid(pid)
    (proc,) = [p for p in cluster.procs if p.popen.pid == group]
    return proc


def running_row(pg_schema: PgSchema, job_id: str) -> dict[str, Any] | None:
    (row,) = [r for r in pg_schema.jobs() if r["id"] == job_id]
    return row if row["status"] == "running" and row["frames_done"] > 0 else None


# -- workers killed --------------------------------------------------------------------------


@pytest.fixture
def redis_env(pg_schema: PgSchema, queue_name: str) -> dict[str, str]:
    return {
        "OVERTURE_DATABASE_URL": pg_schema.sqlalchemy_url(),
        "OVERTURE_QUEUE_URL": f"redis://{REDIS_HOST}:{REDIS_PORT}/0",
        "OVERTURE_QUEUE_NAME": queue_name,
    }


def test_worker_killed_mid_job_is_redone_by_another_worker(
    redis_env: dict[str, str],
    storage_env: dict[str, str],
    pg_schema: PgSchema,
    make_cluster: Any,
    tmp_path: Path,
) -> None:
    """On the shared folder and on a bucket with nothing else shared (the survivor fetches
    the inputs into its own scratch folder and uploads the outputs)."""
    cluster = make_cluster(**redis_env, **storage_env)
    cluster.migrate()
    api = cluster.api(migrate=False)
    workers = [cluster.worker(f"worker-{n}", migrate=False) for n in (1, 2)]
    job = submit(api.url, image=picture(*LONG_IMAGE), spec=LONG_SPEC)

    row = wait_for(lambda: running_row(pg_schema, job["id"]), timeout=60, what="a render")
    victim = owner_host(cluster, row["lease_owner"])
    victim.kill()
    (survivor,) = [w for w in workers if w is not victim]

    done = wait_final(api.url, job["id"])
    assert done["status"] == "succeeded", done["error"]
    assert done["attempts"] == 2
    assert done["output"]["frames"] == LONG_SPEC["frames"]
    assert video_frames(api.url, job["id"], tmp_path) == LONG_SPEC["frames"]
    # The survivor's own record (logged just after the row changed: wait for the line).
    wait_for(
        lambda: f"job {job['id']} succeeded" in survivor.output(),
        timeout=30,
        what="the survivor's log",
    )
    assert f"job {job['id']} succeeded" not in victim.output()


def test_all_workers_killed_and_restarted_lose_nothing(
    redis_env: dict[str, str], pg_schema: PgSchema, make_cluster: Any, tmp_path: Path
) -> None:
    # On the shared folder only: on a bucket this is the test above's recovery again (inputs
    # fetched anew, outputs uploaded anew), which passed once with a storage_env parameter
    # here (issue 12) and is left out to keep the suite's time.
    cluster = make_cluster(**redis_env)
    cluster.migrate()
    api = cluster.api(migrate=False)
    first = [cluster.worker(f"worker-{n}", migrate=False) for n in (1, 2)]
    spec = {**LONG_SPEC, "frames": 60}
    ids = [submit(api.url, image=picture(320, 240), spec=spec)["id"] for _ in range(4)]

    def some_running() -> list[str]:
        return [r["id"] for r in pg_schema.jobs() if r["status"] == "running"]

    wait_for(some_running, timeout=60, what="a job to be running")
    for proc in first:
        proc.kill()
    interrupted = some_running()  # their leases are now held by dead processes
    statuses = {r["id"]: r["status"] for r in pg_schema.jobs()}
    assert "queued" in statuses.values() or interrupted, statuses

    for n in (3, 4):
        cluster.worker(f"worker-{n}", migrate=False)
    jobs = [wait_final(api.url, job_id, timeout=150) for job_id in ids]
    assert [j["status"] for j in jobs] == ["succeeded"] * len(ids), [j["error"] for j in jobs]
    for job in jobs:
        expected = 2 if job["id"] in interrupted else 1
        assert job["attempts"] == expected, (job["id"], job["attempts"], interrupted)
        assert video_frames(api.url, job["id"], tmp_path) == spec["frames"]
    assert len(stored_outputs(cluster, "overture.mp4")) == len(ids)


# -- Redis restarted -------------------------------------------------------------------------


class RedisServer:
    """A redis-server of this test's own on a free loopback port, keeping nothing on disk."""

    def __init__(self, folder: Path) -> None:
        executable = shutil.which("redis-server")
        if executable is None:
            pytest.fail("redis-server is not installed (scripts/services.sh needs it too)")
        self.executable = executable
        self.folder = folder
        self.port = free_port()
        self.proc: subprocess.Popen[bytes] | None = None

    @property
    def url(self) -> str:
        return f"redis://127.0.0.1:{self.port}/0"

    def client(self) -> redis.Redis:
        return redis.Redis(host="127.0.0.1", port=self.port, socket_connect_timeout=2)

    def start(self) -> str:
        """Start the server and return its run id (a new one for every start)."""
        args = [self.executable, "--port", str(self.port), "--bind", "127.0.0.1"]
        args += ["--save", "", "--appendonly", "no", "--daemonize", "no"]
        args += ["--dir", str(self.folder)]
        log = (self.folder / "redis.log").open("ab")
        self.proc = subprocess.Popen(args, stdout=log, stderr=subprocess.STDOUT)
        log.close()
        client = self.client()
        wait_for(client.ping, timeout=20, what="redis-server to answer")
        return str(client.info("server")["run_id"])

    def stop(self) -> None:
        if self.proc is not None and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(timeout=20)


@pytest.fixture
def own_redis(tmp_path: Path) -> Iterator[RedisServer]:
    folder = tmp_path / "redis"
    folder.mkdir()
    server = RedisServer(folder)
    server.start()
    yield server
    server.stop()


def test_redis_restarted_while_jobs_are_queued_loses_nothing(
    pg_schema: PgSchema, queue_name: str, own_redis: RedisServer, make_cluster: Any
) -> None:
    cluster = make_cluster(
        OVERTURE_DATABASE_URL=pg_schema.sqlalchemy_url(),
        OVERTURE_QUEUE_URL=own_redis.url,
        OVERTURE_QUEUE_NAME=queue_name,
    )
    cluster.migrate()
    api = cluster.api(migrate=False)
    # One worker process busy with a long job, so the others wait in Redis. All are queued
    # before the worker starts: it takes the first one, and the long job's render time is not
    # a race against four submits on a busy machine.
    blocker = submit(api.url, image=picture(*LONG_IMAGE), spec=LONG_SPEC)
    queued = [submit(api.url, image=png_bytes(40, 30, seed=n))["id"] for n in range(4)]
    worker = cluster.worker(migrate=False)
    wait_for(lambda: running_row(pg_schema, blocker["id"]), timeout=60, what="the long job")
    queue_key = f"huey.redis.{queue_name}"
    before = own_redis.client()
    assert before.llen(queue_key) >= len(queued), "the jobs wait in Redis"
    first_run = str(before.info("server")["run_id"])

    own_redis.stop()
    # Submitting while the queue is down still works: the row is stored, the sweeper enqueues.
    queued.append(submit(api.url, image=png_bytes(40, 30, seed=9))["id"])
    assert own_redis.start() != first_run, "a new server, empty: it keeps nothing on disk"

    for job_id in [blocker["id"], *queued]:
        job = wait_final(api.url, job_id, timeout=120)
        assert job["status"] == "succeeded", job["error"]
        assert job["attempts"] == 1
    wait_for(lambda: "sweep re-enqueued" in worker.output(), timeout=30, what="a sweep")


# -- PostgreSQL connection dropped -----------------------------------------------------------


class TcpProxy:
    """A loopback TCP proxy to PostgreSQL that the test can stall, cut and restore."""

    def __init__(self, target: tuple[str, int]) -> None:
        self.target = target
        self.port = free_port()
        self.held_bytes = 0  # bytes from the client waiting while forwarding is stalled
        self._forwarding = threading.Event()
        self._forwarding.set()
        self._lock = threading.Lock()
        self._sockets: set[socket.socket] = set()
        self._listening = threading.Event()
        self._thread: threading.Thread | None = None
        self.restore()

    def restore(self) -> None:
        """Listen (again) on the same port and forward."""
        self._forwarding.set()
        listener = socket.socket()
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        listener.bind(("127.0.0.1", self.port))
        listener.listen(64)
        listener.settimeout(0.1)
        self._listening.set()
        self._thread = threading.Thread(target=self._accept, args=(listener,), daemon=True)
        self._thread.start()

    def stall(self) -> None:
        self.held_bytes = 0
        self._forwarding.clear()

    def cut(self) -> None:
        """Drop every connection and refuse new ones: PostgreSQL is gone for the API."""
        self._listening.clear()
        if self._thread is not None:
            self._thread.join(timeout=5)
        with self._lock:
            sockets, self._sockets = self._sockets, set()
        for sock in sockets:
            with contextlib.suppress(OSError):
                sock.shutdown(socket.SHUT_RDWR)
            sock.close()
        self._forwarding.set()

    def _accept(self, listener: socket.socket) -> None:
        with listener:
            while self._listening.is_set():
                try:
                    client, _ = listener.accept()
                except TimeoutError:
                    continue
                except OSError:
                    return
                try:
                    upstream = socket.create_connection(self.target, timeout=5)
                except OSError:
                    client.close()
                    continue
                upstream.settimeout(None)
                client.settimeout(None)
                with self._lock:
                    self._sockets.update((client, upstream))
                for src, dst, count in ((client, upstream, True), (upstream, client, False)):
                    threading.Thread(target=self._pump, args=(src, dst, count), daemon=True).start()

    def _pump(self, src: socket.socket, dst: socket.socket, from_client: bool) -> None:
        try:
            while True:
                data = src.recv(65536)
                if not data:
                    break
                if from_client and not self._forwarding.is_set():
                    self.held_bytes += len(data)
                self._forwarding.wait()
                dst.sendall(data)
        except OSError:
            pass
        finally:
            for sock in (src, dst):
                with contextlib.suppress(OSError):
                    sock.shutdown(socket.SHUT_RDWR)


def assert_unavailable(response: httpx.Response) -> None:
    assert response.status_code == 503, response.text
    assert response.headers["content-type"].startswith("application/problem+json")
    body = response.json()
    assert body["type"].endswith("/service-unavailable") and body["status"] == 503
    assert int(response.headers["retry-after"]) > 0


def test_postgres_connection_dropped_under_a_request_gives_503_then_recovers(
    redis_env: dict[str, str], pg_schema: PgSchema, make_cluster: Any
) -> None:
    proxy = TcpProxy((pg_schema.host, pg_schema.port))
    cluster = make_cluster(**redis_env)
    cluster.migrate()
    # Only the API goes through the proxy; the worker reaches PostgreSQL directly.
    api = cluster.api(
        migrate=False,
        env={
            "OVERTURE_DATABASE_URL": pg_schema.sqlalchemy_url(port=proxy.port, application="-api")
        },
    )
    cluster.worker(migrate=False)
    job = submit(api.url, image=png_bytes(40, 30))
    assert wait_final(api.url, job["id"])["status"] == "succeeded"

    # Cut while a request is inside PostgreSQL: the query is sent, the answer never comes.
    proxy.stall()
    result: dict[str, httpx.Response] = {}
    request = threading.Thread(
        target=lambda: result.update(r=httpx.get(f"{api.url}/v1/jobs/{job['id']}", timeout=60))
    )
    request.start()
    wait_for(lambda: proxy.held_bytes > 0, timeout=20, what="the API's query to reach the proxy")
    proxy.cut()
    request.join(timeout=60)
    assert_unavailable(result["r"])

    # While PostgreSQL stays unreachable every database request is a clean 503.
    assert_unavailable(httpx.get(f"{api.url}/v1/jobs/{job['id']}", timeout=30))
    assert_unavailable(httpx.get(f"{api.url}/v1/jobs", timeout=30))
    assert_unavailable(httpx.get(f"{api.url}/readyz", timeout=30))
    assert httpx.get(f"{api.url}/healthz", timeout=30).status_code == 200

    # Back: the same API process answers again, without a restart.
    proxy.restore()
    wait_for(
        lambda: httpx.get(f"{api.url}/v1/jobs/{job['id']}", timeout=30).status_code == 200,
        timeout=30,
        what="the API to reach PostgreSQL again",
    )
    assert api.alive()
    again = submit(api.url, image=png_bytes(40, 30, seed=3))
    assert wait_final(api.url, again["id"])["status"] == "succeeded"

    # The server ends the API's connections (a failover, an admin): the next requests work.
    assert pg_schema.terminate("-api") >= 1
    for _ in range(5):
        assert httpx.get(f"{api.url}/v1/jobs/{job['id']}", timeout=30).status_code == 200
    proxy.cut()


# -- a job that kills its worker -------------------------------------------------------------


def _cpu_limited() -> None:
    # Runs in the worker host before exec. The consumer itself uses about a second of CPU
    # to start and little after; each forked render process starts from zero and is killed
    # by the kernel (SIGXCPU, then SIGKILL) once it has used a few seconds. No core files.
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    resource.setrlimit(resource.RLIMIT_CPU, (3, 4))


def test_job_that_kills_its_worker_every_time_fails_after_the_attempt_limit(
    redis_env: dict[str, str], pg_schema: PgSchema, make_cluster: Any
) -> None:
    cluster = make_cluster(**redis_env, OVERTURE_MAX_ATTEMPTS="2")
    cluster.migrate()
    api = cluster.api(migrate=False)
    hosts = [cluster.worker(f"worker-{n}", migrate=False, preexec_fn=_cpu_limited) for n in (1, 2)]
    # The largest output the default limits allow, many frames encoded in the render process
    # itself (PNG frames in a zip; no ffmpeg child to hit the limit first).
    big = submit(
        api.url,
        image=picture(3840, 2160),
        spec={"frames": 40, "hold": 0, "format": "zip", "thumbnail_width": 16},
    )
    job = wait_final(api.url, big["id"], timeout=150)
    assert job["status"] == "failed"
    assert job["attempts"] == 2
    assert job["error"]["type"] == "worker-lost"
    logs = "".join(h.output() for h in hosts)
    assert len(re.findall(rf"job {big['id']}: attempt \d", logs)) == 2, "no third attempt"
    # The hosts live on (huey replaces a dead worker process) and take the next job.
    small = submit(api.url, image=png_bytes(40, 30), spec=SMALL_SPEC)
    assert wait_final(api.url, small["id"])["status"] == "succeeded"
    assert all(h.alive() for h in hosts)


def _memory_limited() -> None:
    # About 60 % above what a worker process needs for a small job here; a 36-megapixel
    # render needs far more.
    limit = 1024 * 2**20
    resource.setrlimit(resource.RLIMIT_CORE, (0, 0))
    resource.setrlimit(resource.RLIMIT_AS, (limit, limit))


def test_job_that_exhausts_worker_memory_fails_once_and_the_worker_lives_on(
    redis_env: dict[str, str], pg_schema: PgSchema, make_cluster: Any
) -> None:
    cluster = make_cluster(**redis_env, OVERTURE_MAX_OUTPUT_PIXELS="40000000")
    cluster.migrate()
    api = cluster.api(migrate=False)
    host = cluster.worker(migrate=False, preexec_fn=_memory_limited)
    warm = submit(api.url, image=png_bytes(40, 30), spec=SMALL_SPEC)
    assert wait_final(api.url, warm["id"])["status"] == "succeeded", "fits in the limit"

    big = submit(api.url, image=picture(6000, 6000), spec={"frames": 3, "hold": 0})
    job = wait_final(api.url, big["id"], timeout=120)
    assert job["status"] == "failed" and job["attempts"] == 1
    # Reported as what it is, not blamed on the picture.
    assert job["error"]["type"] != "invalid-image", job["error"]
    assert "memory" in job["error"]["detail"].lower(), job["error"]

    after = submit(api.url, image=png_bytes(40, 30, seed=1), spec=SMALL_SPEC)
    assert wait_final(api.url, after["id"])["status"] == "succeeded"
    assert host.alive()
