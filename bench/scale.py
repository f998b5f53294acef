"""Jobs per minute with 1, 2 and 4 worker processes, scaled out on PostgreSQL and Redis.

Each worker is its own ``overture worker --workers 1`` process (as a host would run it), all
fed by one ``overture api`` with the same job, submitted in a burst. The job table's own
timestamps give the makespan: from the first job created to the last one finished. The
1-worker run is the baseline of the same run, so the speed-up column is comparable across
machines however busy they are (on a 2-core machine expect at most about 2x).

Needs the machine's PostgreSQL (127.0.0.1:5432, database ``test``, trust auth) and Redis
(127.0.0.1:6379); uses a schema and a huey name of its own and removes both at the end.

    .venv/bin/python bench/scale.py [--jobs 24] [--workers 1 2 4] [--queue redis|postgres]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
import urllib.parse
import uuid
from pathlib import Path

import httpx
import numpy as np
import psycopg
import redis
from harness import free_port
from PIL import Image

REPO = Path(__file__).resolve().parents[1]
OVERTURE = [sys.executable, "-m", "service.cli"]
PG = {"host": "127.0.0.1", "port": 5432, "dbname": "test"}
REDIS_URL = "redis://127.0.0.1:6379/0"
# The same small job every time: a 480x360 picture, 48 skew frames and 12 held, as mp4. It
# takes several times longer to render than to submit, so the burst is never starved.
SPEC = {"frames": 48, "hold": 12, "fps": 24, "format": "mp4", "thumbnail_width": 32}
SIZE = (480, 360)


def picture() -> bytes:
    height, width = SIZE[1], SIZE[0]
    y, x = np.mgrid[0:height, 0:width]
    pixels = np.stack([x * 255 // width, y * 255 // height, (x // 16 % 2) * 255], axis=-1)
    buffer = io.BytesIO()
    Image.fromarray(pixels.astype(np.uint8)).save(buffer, format="PNG")
    return buffer.getvalue()


def pg_user() -> str:
    for user in ("root", "postgres"):
        try:
            with psycopg.connect(user=user, connect_timeout=3, **PG):
                return user
        except psycopg.Error:
            continue
    sys.exit("PostgreSQL is not reachable on 127.0.0.1:5432 (database test)")


def wait_until(condition, timeout: float, what: str) -> None:  # noqa: ANN001
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            sys.exit(f"timed out waiting for {what}")
        time.sleep(0.1)


class Deployment:
    """One schema, one huey name, one API; worker processes come and go."""

    def __init__(self, queue: str) -> None:
        self.user = pg_user()
        self.schema = f"overture_bench_{uuid.uuid4().hex[:10]}"
        self.queue_name = f"overturebench{uuid.uuid4().hex[:10]}"
        options = urllib.parse.quote(f"-csearch_path={self.schema}", safe="")
        libpq = f"postgresql://{self.user}@127.0.0.1:5432/test?options={options}"
        self.folder = Path(tempfile.mkdtemp(prefix="overture-bench-"))
        self.env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
        self.env.update(
            {
                "OVERTURE_DATABASE_URL": libpq.replace("postgresql://", "postgresql+psycopg://"),
                "OVERTURE_QUEUE_URL": REDIS_URL if queue == "redis" else libpq,
                "OVERTURE_QUEUE_NAME": self.queue_name,
                "OVERTURE_DATA_DIR": str(self.folder / "data"),
                "OVERTURE_FILES_DIR": str(self.folder / "files"),
                "OVERTURE_MAX_QUEUED_JOBS": "1000",
            }
        )
        self.libpq = libpq
        self.procs: list[subprocess.Popen[bytes]] = []
        with psycopg.connect(user=self.user, autocommit=True, **PG) as conn:
            conn.execute(f'CREATE SCHEMA "{self.schema}"')
        subprocess.run(
            OVERTURE + ["migrate"], env=self.env, cwd=REPO, check=True, stdout=subprocess.DEVNULL
        )
        self.port = free_port()
        self.api = self.start(["api", "--port", str(self.port), "--no-migrate"])
        self.url = f"http://127.0.0.1:{self.port}"

        def ready() -> bool:
            try:
                return httpx.get(f"{self.url}/readyz", timeout=2).status_code == 200
            except httpx.HTTPError:
                return False

        wait_until(ready, 60, "the API")

    def start(self, args: list[str]) -> subprocess.Popen[bytes]:
        log = (self.folder / f"{len(self.procs)}-{args[0]}.log").open("ab")
        proc = subprocess.Popen(
            OVERTURE + args,
            env=self.env,
            cwd=REPO,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        self.procs.append(proc)
        return proc

    def stop(self, proc: subprocess.Popen[bytes]) -> None:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=30)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()

    def submit(self, image: bytes, count: int) -> list[str]:
        ids = []
        with httpx.Client(timeout=30) as client:
            for _ in range(count):
                response = client.post(
                    f"{self.url}/v1/jobs",
                    files={"foreground": ("fg.png", image, "image/png")},
                    data={"spec": json.dumps(SPEC)},
                )
                response.raise_for_status()
                ids.append(response.json()["id"])
        return ids

    def rows(self, ids: list[str]) -> list[tuple[str, float, float | None]]:
        with psycopg.connect(self.libpq) as conn:
            return conn.execute(
                "SELECT status, created_at, finished_at FROM jobs WHERE id = ANY(%s)", (ids,)
            ).fetchall()

    def wait_done(self, ids: list[str], timeout: float = 600) -> list[tuple[str, float, float]]:
        def done() -> bool:
            return all(status in ("succeeded", "failed") for status, *_ in self.rows(ids))

        wait_until(done, timeout, f"{len(ids)} jobs")
        rows = self.rows(ids)
        failed = [r for r in rows if r[0] != "succeeded"]
        if failed:
            sys.exit(f"{len(failed)} job(s) failed; logs in {self.folder}")
        return rows  # type: ignore[return-value]

    def close(self) -> None:
        for proc in self.procs:
            self.stop(proc)
        with psycopg.connect(user=self.user, autocommit=True, **PG) as conn:
            conn.execute(f'DROP SCHEMA "{self.schema}" CASCADE')
        client = redis.Redis.from_url(REDIS_URL)
        keys = list(client.scan_iter(match=f"*{self.queue_name}*"))
        if keys:
            client.delete(*keys)


def measure(deployment: Deployment, image: bytes, workers: int, jobs: int) -> tuple[float, float]:
    """Seconds from the first job created to the last finished with ``workers`` processes,
    and the seconds the burst took to submit (it must be much shorter)."""
    procs = [deployment.start(["worker", "--workers", "1", "--no-migrate"]) for _ in range(workers)]
    try:
        # Warm-up: every process loads the engine and its compiled kernels before the clock.
        deployment.wait_done(deployment.submit(image, 2 * workers))
        started = time.monotonic()
        ids = deployment.submit(image, jobs)
        submitted = time.monotonic() - started
        rows = deployment.wait_done(ids)
    finally:
        for proc in procs:
            deployment.stop(proc)
    return max(r[2] for r in rows) - min(r[1] for r in rows), submitted


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=24, help="jobs per measurement")
    parser.add_argument("--workers", type=int, nargs="+", default=[1, 2, 4])
    parser.add_argument("--queue", choices=("redis", "postgres"), default="redis")
    args = parser.parse_args()
    if args.workers[0] != 1:
        parser.error("the first measurement is the baseline: start --workers with 1")

    image = picture()
    deployment = Deployment(args.queue)
    print(
        f"# {args.jobs} jobs of {SIZE[0]}x{SIZE[1]}, {SPEC['frames']}+{SPEC['hold']} frames "
        f"{SPEC['format']}; PostgreSQL job table, {args.queue} queue; {os.cpu_count()} cores"
    )
    print(f"{'workers':>7} {'seconds':>8} {'jobs/min':>9} {'speed-up':>9} {'submit s':>9}")
    try:
        baseline = None
        for count in args.workers:
            seconds, submitted = measure(deployment, image, count, args.jobs)
            rate = args.jobs * 60.0 / seconds
            baseline = baseline or rate
            print(
                f"{count:>7} {seconds:>8.2f} {rate:>9.1f} {rate / baseline:>8.2f}x "
                f"{submitted:>9.2f}",
                flush=True,
            )
    finally:
        deployment.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
