"""Local files against objects in a bucket (moto's S3 server), measured in the same run.

1. **Jobs per minute** of bench/scale.py's job (480x360, 48 + 12 frames, mp4) with
   ``overture serve --workers 2`` on local files, then on S3: the ratio is the storage's
   cost (inputs fetched to scratch, outputs uploaded) on a same-run baseline.
2. **Time to first byte** of a video download (a 1280x720 mp4 of a few MiB): the API
   serving its local file (the baseline), the 307 to a presigned URL followed to the storage,
   and ``OVERTURE_S3_PROXY=true`` (the API streaming the object); the median of many GETs.
3. **The API's memory** while 20 clients upload a 40 MB image each at once, on local files
   and on S3: the peak resident set (RSS, sampled every 10 ms) over the idle API, against
   the 800 MB that holding the uploads in memory would take (the same-run baseline is the
   bytes in flight).

moto keeps objects in memory and runs on the same cores: S3 here is a local server, not the
network; it measures what our side costs. Uses SQLite and SqliteHuey (the embedded default)
in temporary folders; needs nothing running.

    .venv/bin/python bench/storage.py [--jobs 12] [--ttfb-requests 40] [--uploads 20]
"""

from __future__ import annotations

import argparse
import io
import json
import os
import signal
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path

import boto3
import httpx
import numpy as np
import psutil
from harness import free_port
from PIL import Image

REPO = Path(__file__).resolve().parents[1]
OVERTURE = [sys.executable, "-m", "service.cli"]
SPEC = {"frames": 48, "hold": 12, "fps": 24, "format": "mp4", "thumbnail_width": 32}
SIZE = (480, 360)
BIG_SPEC = {"frames": 48, "hold": 24, "fps": 24, "format": "mp4", "thumbnail_width": 32}
AWS = {
    "AWS_ACCESS_KEY_ID": "bench",
    "AWS_SECRET_ACCESS_KEY": "bench-secret",
    "AWS_DEFAULT_REGION": "us-east-1",
    "AWS_EC2_METADATA_DISABLED": "true",
}
MB = 1_000_000


def wait_until(condition: Callable[[], bool], timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while True:
        try:
            if condition():
                return
        except (httpx.HTTPError, OSError):
            pass
        if time.monotonic() > deadline:
            sys.exit(f"timed out waiting for {what}")
        time.sleep(0.05)


def picture(width: int, height: int, noise: bool = False) -> bytes:
    if noise:  # does not compress: a PNG of about 3 bytes a pixel
        rng = np.random.default_rng(0)
        pixels = rng.integers(0, 256, (height, width, 3), dtype=np.uint8)
    else:
        y, x = np.mgrid[0:height, 0:width]
        pixels = np.stack([x * 255 // width, y * 255 // height, (x // 16 % 2) * 255], -1)
    buffer = io.BytesIO()
    Image.fromarray(pixels.astype(np.uint8)).save(buffer, format="PNG", compress_level=1)
    return buffer.getvalue()


class Processes:
    def __init__(self, folder: Path) -> None:
        self.folder = folder
        self.procs: list[subprocess.Popen[bytes]] = []

    def start(self, name: str, argv: list[str], env: dict[str, str]) -> subprocess.Popen[bytes]:
        log = (self.folder / f"{name}.log").open("ab")
        proc = subprocess.Popen(
            argv, env=env, cwd=REPO, stdout=log, stderr=subprocess.STDOUT, start_new_session=True
        )
        log.close()
        self.procs.append(proc)
        return proc

    def stop(self, proc: subprocess.Popen[bytes]) -> None:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGTERM)
            try:
                proc.wait(timeout=40)
            except subprocess.TimeoutExpired:
                os.killpg(proc.pid, signal.SIGKILL)
                proc.wait()

    def close(self) -> None:
        for proc in reversed(self.procs):
            self.stop(proc)


class Service:
    """``overture serve`` (or ``api``) on its own data folder, local files or a bucket."""

    def __init__(
        self,
        procs: Processes,
        name: str,
        *,
        s3: str | None,
        command: str = "serve",
        workers: int = 2,
        data_dir: Path | None = None,
        **settings: str,
    ) -> None:
        self.port = free_port()
        self.url = f"http://127.0.0.1:{self.port}"
        self.data_dir = data_dir or procs.folder / name
        env = {k: v for k, v in os.environ.items() if not k.startswith(("OVERTURE_", "AWS_"))}
        env.update(AWS, OVERTURE_DATA_DIR=str(self.data_dir), OVERTURE_MAX_QUEUED_JOBS="1000")
        if s3 is not None:
            bucket = f"bench-{uuid.uuid4().hex[:10]}"
            boto3.client("s3", endpoint_url=s3, **_credentials()).create_bucket(Bucket=bucket)
            env.update(OVERTURE_STORAGE_URL=f"s3://{bucket}/jobs", OVERTURE_S3_ENDPOINT_URL=s3)
        env.update(settings)
        argv = OVERTURE + [command, "--port", str(self.port)]
        if command == "serve":
            argv += ["--workers", str(workers)]
        self.proc = procs.start(name, argv, env)
        self.env = env
        wait_until(lambda: httpx.get(f"{self.url}/readyz", timeout=2).status_code == 200, 120, name)

    def submit(self, client: httpx.Client, image: bytes, spec: dict[str, object]) -> str:
        response = client.post(
            f"{self.url}/v1/jobs",
            files={"foreground": ("fg.png", image, "image/png")},
            data={"spec": json.dumps(spec)},
        )
        response.raise_for_status()
        return str(response.json()["id"])

    def wait_done(self, client: httpx.Client, ids: list[str]) -> list[dict[str, object]]:
        jobs: dict[str, dict[str, object]] = {}

        def done() -> bool:
            for job_id in ids:
                if job_id not in jobs:
                    job = client.get(f"{self.url}/v1/jobs/{job_id}").json()
                    if job["status"] in ("succeeded", "failed", "canceled"):
                        if job["status"] != "succeeded":
                            sys.exit(f"job {job_id} {job['status']}: {job.get('error')}")
                        jobs[job_id] = job
            return len(jobs) == len(ids)

        wait_until(done, 900, f"{len(ids)} jobs")
        return [jobs[i] for i in ids]


def _credentials() -> dict[str, str]:
    return {
        "aws_access_key_id": AWS["AWS_ACCESS_KEY_ID"],
        "aws_secret_access_key": AWS["AWS_SECRET_ACCESS_KEY"],
        "region_name": AWS["AWS_DEFAULT_REGION"],
    }


def jobs_per_minute(service: Service, jobs: int) -> float:
    image = picture(*SIZE)
    with httpx.Client(timeout=60) as client:
        service.wait_done(client, [service.submit(client, image, SPEC) for _ in range(4)])
        started = time.monotonic()
        ids = [service.submit(client, image, SPEC) for _ in range(jobs)]
        service.wait_done(client, ids)
        return jobs * 60.0 / (time.monotonic() - started)


def first_byte_seconds(url: str, requests: int) -> float:
    """Median seconds from sending GET ``url`` (redirects followed) to its first body byte."""
    times = []
    with httpx.Client(timeout=30, follow_redirects=True) as client:
        for _ in range(requests):
            started = time.perf_counter()
            with client.stream("GET", url) as response:
                response.raise_for_status()
                next(response.iter_raw(4096))
                times.append(time.perf_counter() - started)
    return statistics.median(times)


def upload_peak_rss(service: Service, uploads: int, image: bytes) -> tuple[float, float, float]:
    """Idle RSS, peak RSS (MB) of the API process during ``uploads`` simultaneous uploads of
    ``image``, and the seconds they took."""
    api = psutil.Process(service.proc.pid)
    idle = api.memory_info().rss
    peak = idle
    stop = threading.Event()

    def sample() -> None:
        nonlocal peak
        while not stop.is_set():
            peak = max(peak, api.memory_info().rss)
            time.sleep(0.01)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    barrier = threading.Barrier(uploads)
    errors: list[str] = []

    def upload() -> None:
        with httpx.Client(timeout=300) as client:
            barrier.wait()
            response = client.post(
                f"{service.url}/v1/jobs",
                files={"foreground": ("big.png", image, "image/png")},
                # A small output: the upload and its checks are measured, not the render.
                data={"spec": json.dumps({"frames": 2, "hold": 0, "width": 480, "height": 480})},
            )
            if response.status_code != 202:
                errors.append(response.text[:200])

    started = time.monotonic()
    threads = [threading.Thread(target=upload) for _ in range(uploads)]
    for thread in threads:
        thread.start()
    for thread in threads:
        thread.join()
    seconds = time.monotonic() - started
    stop.set()
    sampler.join()
    if errors:
        sys.exit(f"{len(errors)} upload(s) failed: {errors[0]}")
    return idle / MB, peak / MB, seconds


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=12, help="jobs per jobs/min measurement")
    parser.add_argument("--ttfb-requests", type=int, default=40)
    parser.add_argument("--uploads", type=int, default=20)
    parser.add_argument("--upload-mb", type=float, default=40)
    parser.add_argument(
        "--parts", nargs="+", choices=("jobs", "ttfb", "rss"), default=["jobs", "ttfb", "rss"]
    )
    args = parser.parse_args()

    folder = Path(tempfile.mkdtemp(prefix="overture-bench-storage-"))
    procs = Processes(folder)
    moto_port = free_port()
    s3 = f"http://127.0.0.1:{moto_port}"
    procs.start(
        "moto",
        [sys.executable, "-m", "moto.server", "--host", "127.0.0.1", "--port", str(moto_port)],
        {**os.environ, **AWS},
    )
    wait_until(lambda: httpx.get(f"{s3}/moto-api/", timeout=2).status_code < 500, 60, "moto")
    print(f"# {os.cpu_count()} cores; moto's S3 server on loopback; logs in {folder}")
    try:
        if "jobs" in args.parts:
            jobs_part(procs, s3, args.jobs)
        if "ttfb" in args.parts:
            ttfb_part(procs, s3, args.ttfb_requests)
        if "rss" in args.parts:
            rss_part(procs, s3, args.uploads, args.upload_mb)
    finally:
        procs.close()
    return 0


def jobs_part(procs: Processes, s3: str, jobs: int) -> None:
    # 1. jobs per minute
    print(f"\n## jobs/min: {jobs} jobs of {SIZE[0]}x{SIZE[1]}, 48+12 frames mp4, 2 workers")
    rates = {}
    for kind in ("local", "s3"):
        service = Service(procs, f"jobs-{kind}", s3=s3 if kind == "s3" else None)
        rates[kind] = jobs_per_minute(service, jobs)
        procs.stop(service.proc)
        print(f"{kind:>6}: {rates[kind]:6.1f} jobs/min", flush=True)
    print(f"  S3 / local: {rates['s3'] / rates['local']:.2f}x")


def ttfb_part(procs: Processes, s3: str, requests: int) -> None:
    # 2. time to first byte of a video download
    print(f"\n## time to first byte of GET /video, median of {requests}")
    big = picture(1280, 720, noise=True)
    local = Service(procs, "ttfb-local", s3=None, workers=1)
    remote = Service(procs, "ttfb-s3", s3=s3, workers=1)
    with httpx.Client(timeout=60) as client:
        local_id = local.submit(client, big, BIG_SPEC)
        remote_id = remote.submit(client, big, BIG_SPEC)
        (local_job,) = local.wait_done(client, [local_id])
        remote.wait_done(client, [remote_id])
    proxy = Service(
        procs,
        "ttfb-proxy",
        s3=None,
        command="api",
        data_dir=remote.data_dir,
        OVERTURE_STORAGE_URL=remote.env["OVERTURE_STORAGE_URL"],
        OVERTURE_S3_ENDPOINT_URL=s3,
        OVERTURE_S3_PROXY="true",
    )
    size = local_job["output"]["bytes"]  # type: ignore[index]
    baseline = first_byte_seconds(f"{local.url}/v1/jobs/{local_id}/video", requests)
    presigned = first_byte_seconds(f"{remote.url}/v1/jobs/{remote_id}/video", requests)
    proxied = first_byte_seconds(f"{proxy.url}/v1/jobs/{remote_id}/video", requests)
    print(f"  video of {size / MB:.1f} MB")
    print(f"  local file (baseline): {baseline * 1000:6.2f} ms")
    print(f"  307 + presigned GET:   {presigned * 1000:6.2f} ms  {presigned / baseline:5.2f}x")
    print(f"  proxied through API:   {proxied * 1000:6.2f} ms  {proxied / baseline:5.2f}x")
    print(f"  presigned / proxied:   {presigned / proxied:5.2f}x")
    for service in (proxy, remote, local):
        procs.stop(service.proc)


def rss_part(procs: Processes, s3: str, uploads: int, upload_mb: float) -> None:
    # 3. the API's memory under simultaneous uploads
    side = int((upload_mb * MB / 3) ** 0.5)
    image = picture(side, side, noise=True)
    in_flight = uploads * len(image) / MB
    print(
        f"\n## API RSS: {uploads} clients upload {len(image) / MB:.1f} MB each "
        f"({side}x{side} PNG) at once: {in_flight:.0f} MB in flight"
    )
    for kind in ("local", "s3"):
        api = Service(procs, f"rss-{kind}", s3=s3 if kind == "s3" else None, command="api")
        idle, peak, seconds = upload_peak_rss(api, uploads, image)
        print(
            f"{kind:>6}: idle {idle:6.1f} MB, peak {peak:6.1f} MB (+{peak - idle:6.1f} MB) "
            f"= {(peak - idle) / in_flight:5.1%} of the bytes in flight; {seconds:5.1f} s",
            flush=True,
        )
        procs.stop(api.proc)


if __name__ == "__main__":
    sys.exit(main())
