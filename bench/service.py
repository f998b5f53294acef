"""Service benchmark: the real ``overture serve`` on a free loopback port and a fresh data folder.

1. Submits ``--jobs`` small jobs at once (concurrent multipart POSTs) and waits for all to
   succeed: jobs per minute (first submission to last success) and the median and 95th
   percentile of submission -> succeeded, from the jobs' own ``created_at`` / ``finished_at``.
2. With the workers idle, the request rate that ``GET /v1/jobs/{id}`` sustains (a database
   read per request) against the same-run baseline ``GET /healthz`` (no database work), and
   their ratio. The load comes from ``wrk`` when it is installed (Debian's ``wrk``), else from
   a small asyncio HTTP/1.1 client on keep-alive connections; the output says which.

    .venv/bin/python bench/service.py [--jobs 50] [--duration 5] [--connections 32]
                                      [--api-processes 1] [--client auto|wrk|asyncio]

The machine is shared and small: read the ratio, not the absolute figures.
"""

from __future__ import annotations

import argparse
import asyncio
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import urllib.parse
from pathlib import Path
from typing import Any

import httpx
from harness import free_port, iso_seconds, png, stop_service, wait_ready

REPO = Path(__file__).resolve().parent.parent
SMALL_SPEC = {"frames": 12, "hold": 4, "format": "mp4", "thumbnail_width": 48}


def start_service(
    data_dir: Path, port: int, workers: int | None, api_processes: int
) -> subprocess.Popen[bytes]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env.update(
        {
            "OVERTURE_DATA_DIR": str(data_dir),
            "OVERTURE_MAX_QUEUED_JOBS": "1000",
            # A load generator is one client far over any sensible per-address rate limit
            # (still counted on every request, as in production; bench/accounts.py too).
            "OVERTURE_RATE_LIMIT_PER_MINUTE": "1000000000",
        }
    )
    if workers:
        env["OVERTURE_WORKERS"] = str(workers)
    log = (data_dir.parent / "serve.log").open("wb")
    proc = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--port", str(port)]
        + ["--api-processes", str(api_processes)],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    return wait_ready(proc, port, data_dir.parent / "serve.log")


async def run_jobs(url: str, count: int) -> dict[str, Any]:
    images = [png(96, 64, seed) for seed in range(count)]
    limits = httpx.Limits(max_connections=count, max_keepalive_connections=count)
    async with httpx.AsyncClient(base_url=url, timeout=120, limits=limits) as client:

        async def submit(image: bytes) -> str:
            response = await client.post(
                "/v1/jobs",
                files={"foreground": ("fg.png", image, "image/png")},
                data={"spec": json.dumps(SMALL_SPEC)},
            )
            response.raise_for_status()
            return str(response.json()["id"])

        started = time.monotonic()
        ids = await asyncio.gather(*(submit(image) for image in images))
        submitted = time.monotonic() - started
        pending = set(ids)
        jobs: dict[str, dict[str, Any]] = {}
        deadline = time.monotonic() + 900
        while pending:
            if time.monotonic() > deadline:
                raise SystemExit(f"{len(pending)} jobs not finished after 900 s")
            for job_id in list(pending):
                job = (await client.get(f"/v1/jobs/{job_id}")).json()
                if job["status"] in ("succeeded", "failed", "canceled"):
                    jobs[job_id] = job
                    pending.discard(job_id)
            await asyncio.sleep(0.25)
    failed = [j for j in jobs.values() if j["status"] != "succeeded"]
    if failed:
        raise SystemExit(f"{len(failed)} jobs did not succeed: {failed[0]}")
    created = [iso_seconds(j["created_at"]) for j in jobs.values()]
    finished = [iso_seconds(j["finished_at"]) for j in jobs.values()]
    latencies = sorted(f - c for f, c in zip(finished, created, strict=True))
    span = max(finished) - min(created)
    return {
        "ids": ids,
        "submit_seconds": submitted,
        "span_seconds": span,
        "jobs_per_minute": 60 * len(jobs) / span,
        "median": statistics.median(latencies),
        "p95": latencies[max(0, round(0.95 * len(latencies)) - 1)],
    }


def rate_wrk(url: str, duration: float, connections: int) -> float:
    command = ["wrk", "-t2", f"-c{connections}", f"-d{int(max(1, duration))}s", url]
    out = subprocess.run(command, capture_output=True, text=True, check=True).stdout
    if "Non-2xx" in out:
        raise SystemExit(f"non-2xx answers from {url}:\n{out}")
    match = re.search(r"Requests/sec:\s+([\d.]+)", out)
    if match is None:
        raise SystemExit(f"cannot read wrk's output:\n{out}")
    return float(match.group(1))


async def _rate_asyncio(url: str, duration: float, connections: int) -> float:
    """Keep-alive HTTP/1.1 GETs on ``connections`` raw asyncio streams (httpx's async pool
    slows down past a few connections and would measure itself, not the server)."""
    parts = urllib.parse.urlsplit(url)
    request = (f"GET {parts.path or '/'} HTTP/1.1\r\nHost: {parts.netloc}\r\n\r\n").encode()
    done = 0
    stop = time.monotonic() + duration

    async def hammer() -> None:
        nonlocal done
        reader, writer = await asyncio.open_connection(parts.hostname, parts.port)
        try:
            while time.monotonic() < stop:
                writer.write(request)
                head = await reader.readuntil(b"\r\n\r\n")
                status = int(head.split(b" ", 2)[1])
                match = re.search(rb"(?i)\r\ncontent-length:\s*(\d+)", head)
                if status != 200 or match is None:
                    raise SystemExit(f"{url} answered {head[:200]!r}")
                await reader.readexactly(int(match.group(1)))
                done += 1
        finally:
            writer.close()

    started = time.monotonic()
    await asyncio.gather(*(hammer() for _ in range(connections)))
    return done / (time.monotonic() - started)


def rate(url: str, duration: float, connections: int, client: str) -> float:
    if client == "wrk":
        return rate_wrk(url, duration, connections)
    return asyncio.run(_rate_asyncio(url, duration, connections))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--jobs", type=int, default=50)
    parser.add_argument("--duration", type=float, default=5.0, help="seconds per rate run")
    parser.add_argument("--connections", type=int, default=32)
    parser.add_argument("--workers", type=int, default=None, help="default: the cores")
    parser.add_argument("--api-processes", type=int, default=1, help="serve --api-processes")
    parser.add_argument("--client", choices=("auto", "wrk", "asyncio"), default="auto")
    args = parser.parse_args(argv)
    client = args.client
    if client == "auto":
        client = "wrk" if shutil.which("wrk") else "asyncio"

    with tempfile.TemporaryDirectory(prefix="overture-bench-") as tmp:
        data_dir = Path(tmp) / "data"
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        print(
            f"overture serve on {url} (--api-processes {args.api_processes}), "
            f"cores {os.cpu_count()}, load {os.getloadavg()[0]:.2f}"
        )
        proc = start_service(data_dir, port, args.workers, args.api_processes)
        try:
            jobs = asyncio.run(run_jobs(url, args.jobs))
            print(
                f"{args.jobs} jobs ({SMALL_SPEC['frames'] + SMALL_SPEC['hold']} frames of 96x64 "
                f"mp4 each) submitted at once in {jobs['submit_seconds']:.2f} s, all succeeded "
                f"in {jobs['span_seconds']:.1f} s"
            )
            print(f"  jobs per minute         {jobs['jobs_per_minute']:8.1f}")
            print(
                f"  submission -> succeeded median {jobs['median']:.2f} s, p95 {jobs['p95']:.2f} s"
            )

            job_url = f"{url}/v1/jobs/{jobs['ids'][0]}"
            rate(f"{url}/healthz", 1.0, args.connections, client)  # warm-up
            rate(job_url, 1.0, args.connections, client)
            health = rate(f"{url}/healthz", args.duration, args.connections, client)
            job = rate(job_url, args.duration, args.connections, client)
            print(
                f"request rate with idle workers ({client}, {args.connections} keep-alive "
                f"connections, {args.duration:.0f} s each):"
            )
            print(f"  GET /healthz (baseline) {health:8.0f} /s")
            print(f"  GET /v1/jobs/{{id}}       {job:8.0f} /s   ratio {job / health:.2f}")
            print(f"  target >= 1000 /s: {'met' if job >= 1000 else 'NOT met'}")
        finally:
            stop_service(proc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
