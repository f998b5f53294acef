"""Fixtures for the scaled-out tests: the machine's real PostgreSQL and Redis, and real processes.

Each test gets its own PostgreSQL schema (``pg_schema``, from the ``postgres`` plugin: the job
table, Alembic's version table and PostgresHuey's tables all land in it through
``search_path``) and its own huey name (which prefixes every Redis key and every PostgresHuey
row), so runs never see each other's jobs; both are removed at the end.

A server that does not answer skips these tests on a developer's machine and fails them when
the ``CI`` environment variable is set (``scripts/services.sh`` starts both servers before
``make test``, so a missing one in CI is a broken set-up, not a reason to go green).
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import signal
import subprocess
import sys
import uuid
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import httpx
import pytest
import redis
from PIL import Image
from postgres import PgSchema, unavailable
from waiting import free_port, wait_for

REDIS_HOST = "127.0.0.1"
REDIS_PORT = 6379

REPO = Path(__file__).resolve().parents[2]
OVERTURE = [sys.executable, "-m", "service.cli"]

# Short enough that a lost worker is noticed within seconds, long enough that a busy 2-core
# machine does not expire a healthy worker's lease between two heartbeats.
FAST_RECOVERY = {
    "OVERTURE_LEASE_SECONDS": "4",
    "OVERTURE_HEARTBEAT_SECONDS": "0.5",
    "OVERTURE_SWEEP_SECONDS": "0.5",
    "OVERTURE_REQUEUE_AFTER_SECONDS": "3",
    "OVERTURE_MAX_ATTEMPTS": "3",
}


# -- servers ---------------------------------------------------------------------------------


@pytest.fixture(scope="session")
def redis_client() -> Iterator[redis.Redis]:
    client = redis.Redis(host=REDIS_HOST, port=REDIS_PORT, socket_connect_timeout=3)
    try:
        client.ping()
    except redis.RedisError as exc:
        unavailable(f"Redis on {REDIS_HOST}:{REDIS_PORT}", exc)
    yield client
    client.close()


@pytest.fixture
def queue_name(redis_client: redis.Redis) -> Iterator[str]:
    """A huey name of its own: every Redis key huey writes contains it."""
    name = f"overturescale{uuid.uuid4().hex[:12]}"
    yield name
    keys = list(redis_client.scan_iter(match=f"*{name}*", count=1000))
    if keys:
        redis_client.delete(*keys)


# -- processes -------------------------------------------------------------------------------


@dataclass
class Proc:
    """One ``overture`` process started as a separate host would start it."""

    name: str
    args: list[str]
    popen: subprocess.Popen[bytes]
    log: Path
    port: int | None = None

    @property
    def url(self) -> str:
        assert self.port is not None, f"{self.name} is not an API process"
        return f"http://127.0.0.1:{self.port}"

    def alive(self) -> bool:
        return self.popen.poll() is None

    def kill(self) -> None:
        """SIGKILL the whole process group: the host is gone, with every child it had."""
        if self.alive():
            with contextlib.suppress(ProcessLookupError):
                os.killpg(self.popen.pid, signal.SIGKILL)
        self.popen.wait(timeout=30)

    def stop(self, timeout: float = 30) -> None:
        """SIGTERM, as an orchestrator stops a container; SIGKILL if it does not end."""
        if self.alive():
            try:
                os.killpg(self.popen.pid, signal.SIGTERM)
            except ProcessLookupError:
                return
            try:
                self.popen.wait(timeout=timeout)
            except subprocess.TimeoutExpired:
                self.kill()
        # Children of a stopped group must not outlive the test.
        with contextlib.suppress(ProcessLookupError):
            os.killpg(self.popen.pid, signal.SIGKILL)

    def output(self) -> str:
        return self.log.read_text(errors="replace") if self.log.exists() else ""


@dataclass
class Cluster:
    """API and worker processes sharing one environment, like hosts sharing a deployment.

    With objects in a bucket (``OVERTURE_STORAGE_URL=s3://...``) the hosts share no folder:
    each process gets its own data, files and scratch folders (:attr:`isolated`), so the
    bucket, PostgreSQL and the queue are all they have in common."""

    env: dict[str, str]
    logs: Path
    procs: list[Proc] = field(default_factory=list)
    _gate_read: int = -1
    _gate_write: int = -1

    def gate(self) -> int:
        """A starting gate: processes started with ``gate=`` wait (in a shell, before the
        interpreter starts) until :meth:`open_gate`, so that they really start together."""
        read, self._gate_write = os.pipe()
        self._gate_read = read
        return read

    def open_gate(self) -> None:
        os.close(self._gate_write)
        os.close(self._gate_read)

    def start(
        self,
        name: str,
        args: list[str],
        *,
        env: dict[str, str] | None = None,
        gate: int | None = None,
        **popen: Any,
    ) -> Proc:
        """Start ``overture <args>`` in a process group of its own, output to a log file."""
        log = self.logs / f"{name}.log"
        handle = log.open("ab")
        argv = OVERTURE + args
        env = {**self.host_dirs(name), **(env or {})}
        if gate is not None:
            argv = ["sh", "-c", f'read _ < /dev/fd/{gate}; exec "$0" "$@"', *argv]
            popen["pass_fds"] = (gate,)
        popen_proc = subprocess.Popen(
            argv,
            env={**self.env, **env},
            cwd=REPO,
            stdin=subprocess.DEVNULL,
            stdout=handle,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            **popen,
        )
        handle.close()
        proc = Proc(name=name, args=args, popen=popen_proc, log=log)
        self.procs.append(proc)
        return proc

    @property
    def isolated(self) -> bool:
        return self.env.get("OVERTURE_STORAGE_URL", "").startswith("s3://")

    def host_dirs(self, name: str) -> dict[str, str]:
        """A host's own folders when the hosts share none (:attr:`isolated`)."""
        if not self.isolated:
            return {}
        root = self.logs.parent / "hosts" / name
        return {
            "OVERTURE_DATA_DIR": str(root / "data"),
            "OVERTURE_FILES_DIR": str(root / "files"),
            "OVERTURE_SCRATCH_DIR": str(root / "scratch"),
        }

    def host_files(self) -> list[Path]:
        """Every file left in the hosts' own folders (isolated: logs and SQLite aside)."""
        root = self.logs.parent / "hosts"
        return sorted(p for p in root.rglob("*") if p.is_file()) if root.exists() else []

    def migrate(self) -> None:
        result = subprocess.run(
            OVERTURE + ["migrate"], env=self.env, cwd=REPO, capture_output=True, timeout=120
        )
        assert result.returncode == 0, result.stderr.decode(errors="replace")

    def api(
        self,
        name: str = "api",
        port: int | None = None,
        *,
        wait: bool = True,
        migrate: bool = True,
        env: dict[str, str] | None = None,
        **popen: Any,
    ) -> Proc:
        """``overture api --port P``; ``env`` overrides this process's variables only."""
        port = port or free_port()
        args = ["api", "--host", "127.0.0.1", "--port", str(port)]
        proc = self.start(name, args + ([] if migrate else ["--no-migrate"]), env=env, **popen)
        proc.port = port
        if wait:
            self.wait_ready(proc)
        return proc

    def worker(
        self,
        name: str = "worker",
        workers: int = 1,
        *,
        migrate: bool = True,
        env: dict[str, str] | None = None,
        **popen: Any,
    ) -> Proc:
        """``overture worker --workers N``, a host of its own (its own process group)."""
        args = ["worker", "--workers", str(workers)] + ([] if migrate else ["--no-migrate"])
        return self.start(name, args, env=env, **popen)

    def wait_ready(self, proc: Proc, timeout: float = 60) -> None:
        def ready() -> bool:
            assert proc.alive(), f"{proc.name} exited:\n{proc.output()}"
            return httpx.get(f"{proc.url}/readyz", timeout=2).status_code == 200

        wait_for(ready, timeout=timeout, interval=0.2, what=f"{proc.name} to be ready")

    def close(self) -> None:
        # All at once: each host's shutdown takes a moment, and they do not depend on each other.
        for proc in self.procs:
            if proc.alive():
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.popen.pid, signal.SIGTERM)
        for proc in self.procs:
            proc.stop(timeout=10)

    def dump_logs(self) -> str:
        return "\n".join(f"===== {p.name} {p.args}\n{p.output()[-4000:]}" for p in self.procs)


def base_env(tmp_path: Path, **overrides: str) -> dict[str, str]:
    """The environment every process of one deployment shares (nothing from the caller's)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env.update(
        {
            "PYTHONUNBUFFERED": "1",
            "OVERTURE_DATA_DIR": str(tmp_path / "data"),
            # The folder every host mounts: one files tree for APIs and workers alike.
            "OVERTURE_FILES_DIR": str(tmp_path / "shared-files"),
            **FAST_RECOVERY,
        }
    )
    env.update(overrides)
    return env


@pytest.fixture(scope="session")
def warm_kernels(tmp_path_factory: pytest.TempPathFactory) -> None:
    """Render once in this process so numba's on-disk cache holds the kernels: every worker
    process then loads them instead of compiling them again (which can take most of a
    minute on a busy 2-core machine, the same for each of the test's many processes)."""
    from engine.output_spec import OutputSpec
    from engine.pipeline import render_overture
    from engine.spec import OvertureSpec

    folder = tmp_path_factory.mktemp("warm")
    source = folder / "fg.png"
    source.write_bytes(png_bytes(24, 16))
    mapping = {k: v for k, v in SMALL_SPEC.items() if k not in ("format", "thumbnail_width")}
    for extension in (".zip", ".mp4"):
        render_overture(
            source,
            folder / f"out{extension}",
            OvertureSpec.from_mapping(mapping),
            OutputSpec(extension.lstrip("."), thumbnail_width=16),
            thumbnails=folder / f"thumbs{extension}",
        )


@pytest.fixture
def make_cluster(
    tmp_path: Path, request: pytest.FixtureRequest, warm_kernels: None
) -> Iterator[Callable[..., Cluster]]:
    clusters: list[Cluster] = []

    def make(**env: str) -> Cluster:
        logs = tmp_path / f"logs-{len(clusters)}"
        logs.mkdir()
        cluster = Cluster(env=base_env(tmp_path, **env), logs=logs)
        clusters.append(cluster)
        return cluster

    yield make
    failed = getattr(request.node, "rep_call", None)
    for cluster in clusters:
        cluster.close()
        if failed is not None and failed.failed:
            print(cluster.dump_logs(), file=sys.stderr)


@pytest.hookimpl(hookwrapper=True, tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> Iterator[None]:
    # Lets fixtures see whether the test failed, to print the processes' logs only then.
    outcome = yield
    report = outcome.get_result()
    setattr(item, f"rep_{report.when}", report)


@pytest.fixture(params=["redis", "postgres"])
def queue_kind(request: pytest.FixtureRequest) -> str:
    return str(request.param)


@pytest.fixture(params=["files", "s3"])
def storage_env(request: pytest.FixtureRequest) -> dict[str, str]:
    """Where the cluster keeps inputs and outputs: the shared folder (files), or a bucket of
    moto's S3 server with nothing else shared (s3: the hosts get their own folders)."""
    if request.param == "files":
        return {}
    return dict(request.getfixturevalue("s3_env"))


def stored_outputs(cluster: Cluster, pattern: str = "overture.*") -> list[str]:
    """The job outputs named ``pattern`` the cluster stored: in the shared folder, or as
    objects of its bucket (read with boto3, not through our code)."""
    import fnmatch
    import urllib.parse

    import boto3

    url = cluster.env.get("OVERTURE_STORAGE_URL", "")
    if not url.startswith("s3://"):
        files = Path(cluster.env["OVERTURE_FILES_DIR"])
        return sorted(p.relative_to(files).as_posix() for p in files.glob(f"*/*/{pattern}"))
    bucket = urllib.parse.urlsplit(url).netloc
    client = boto3.client("s3", endpoint_url=cluster.env["OVERTURE_S3_ENDPOINT_URL"])
    keys = [
        item["Key"]
        for page in client.get_paginator("list_objects_v2").paginate(Bucket=bucket)
        for item in page.get("Contents", [])
    ]
    client.close()
    return sorted(k for k in keys if fnmatch.fnmatch(k.rsplit("/", 1)[-1], pattern))


@pytest.fixture
def scaled_env(
    pg_schema: PgSchema, queue_name: str, queue_kind: str, redis_client: redis.Redis
) -> dict[str, str]:
    """OVERTURE_* settings of a scaled-out deployment: PostgreSQL jobs, Redis or PG queue."""
    queue_url = (
        f"redis://{REDIS_HOST}:{REDIS_PORT}/0" if queue_kind == "redis" else pg_schema.libpq_url()
    )
    return {
        "OVERTURE_DATABASE_URL": pg_schema.sqlalchemy_url(),
        "OVERTURE_QUEUE_URL": queue_url,
        "OVERTURE_QUEUE_NAME": queue_name,
    }


# -- jobs ------------------------------------------------------------------------------------


def png_bytes(width: int, height: int, seed: int = 0) -> bytes:
    """A small picture with structure (a gradient and a band), so frames differ."""
    image = Image.new("RGB", (width, height))
    pixels = image.load()
    for y in range(height):
        for x in range(width):
            band = 255 if (x + seed) % 16 < 8 else 0
            pixels[x, y] = ((x * 255) // max(1, width - 1), (y * 255) // max(1, height - 1), band)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()


SMALL_SPEC = {"frames": 4, "hold": 1, "fps": 12, "format": "gif", "thumbnail_width": 16}


def submit(
    api_url: str,
    *,
    image: bytes,
    spec: dict[str, Any] | None = None,
    client: httpx.Client | None = None,
) -> dict[str, Any]:
    """POST /v1/jobs as a client would; returns the Job (asserts 202)."""
    files = {"foreground": ("fg.png", image, "image/png")}
    data = {"spec": json.dumps(spec if spec is not None else SMALL_SPEC)}
    post = client.post if client is not None else httpx.post
    response = post(f"{api_url}/v1/jobs", files=files, data=data, timeout=30)
    assert response.status_code == 202, response.text
    return response.json()


def get_job(api_url: str, job_id: str) -> dict[str, Any]:
    response = httpx.get(f"{api_url}/v1/jobs/{job_id}", timeout=10)
    assert response.status_code == 200, response.text
    return response.json()
