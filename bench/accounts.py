"""Accounts benchmark (issue 11): webhook latency, auth's cost per request, the service's
overhead over the command line. The real ``overture serve`` on a free loopback port.

1. **Webhooks.** ``--webhook-jobs`` small jobs with a ``webhook_url`` on a loopback receiver:
   per job, the time from ``finished_at`` (the row's final transition) to the receipt of the
   delivery (p50, p95), against the same-run baseline of an event-stream client following the
   same job (``GET /v1/jobs/{id}/events``, what a page does instead of a webhook).
2. **Auth's cost.** The request rate of ``GET /v1/jobs/{id}`` with auth off (no key yet: the
   loopback default), then, in the same service, after the first key is created (auth on,
   Bearer header), and the ratio; ``GET /healthz`` (no key, no database) as the baseline.
3. **Overhead.** A 1920x1080 job of 48 skew + 24 hold frames to mp4 with thumbnails:
   ``overture render`` (a process per render) against the service's submit -> succeeded (as
   a client sees it: the POST, then polling ``GET /v1/jobs/{id}`` every 10 ms), alternated,
   ``--rounds`` each; the ratio of the medians (goal: within 1.10).

    .venv/bin/python bench/accounts.py [--webhook-jobs 20] [--duration 4] [--rounds 5]

The machine is shared and small: read the ratios, not the absolute figures.
"""

from __future__ import annotations

import argparse
import asyncio
import io
import json
import os
import re
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
import urllib.parse
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from pathlib import Path

import httpx
import numpy as np
from harness import free_port, iso_seconds, png, stop_service, wait_ready
from PIL import Image

REPO = Path(__file__).resolve().parent.parent

OVERTURE = [sys.executable, "-m", "service.cli"]
SMALL = {"frames": 6, "hold": 2, "format": "gif", "thumbnail_width": 16}
BIG = {"frames": 48, "hold": 24, "format": "mp4"}
# A client polling GET /v1/jobs/{id} this often: at most this late, and little load.
POLL_SECONDS = 0.05


def percentile(values: list[float], q: float) -> float:
    ordered = sorted(values)
    return ordered[max(0, round(q * len(ordered)) - 1)]


def start(data_dir: Path, port: int, env_extra: dict[str, str]) -> subprocess.Popen[bytes]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env.update(
        {
            "OVERTURE_DATA_DIR": str(data_dir),
            "OVERTURE_WORKERS": "1",
            "OVERTURE_RATE_LIMIT_PER_MINUTE": "1000000000",
            "OVERTURE_WEBHOOK_ALLOW_PRIVATE": "true",
            **env_extra,
        }
    )
    log = (data_dir.parent / "serve.log").open("ab")
    proc = subprocess.Popen(
        [*OVERTURE, "serve", "--port", str(port)],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    return wait_ready(proc, port, data_dir.parent / "serve.log")


# -- 1. webhooks -------------------------------------------------------------------------------


class Receiver:
    def __init__(self) -> None:
        self.arrived: dict[str, float] = {}
        receiver = self

        class Handler(BaseHTTPRequestHandler):
            def do_POST(self) -> None:  # noqa: N802
                body = self.rfile.read(int(self.headers["content-length"]))
                receiver.arrived[json.loads(body)["data"]["id"]] = time.time()
                self.send_response(204)
                self.end_headers()

            def log_message(self, *args: object) -> None:
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.url = f"http://127.0.0.1:{self.server.server_address[1]}/hook"
        threading.Thread(target=self.server.serve_forever, daemon=True).start()


async def follow(client: httpx.AsyncClient, job_id: str) -> float:
    """When an event-stream client saw the job's final status."""
    async with client.stream("GET", f"/v1/jobs/{job_id}/events") as response:
        async for line in response.aiter_lines():
            if line.startswith("data:") and '"status":"succeeded"' in line:
                return time.time()
    raise SystemExit(f"the stream of {job_id} ended without success")


async def webhooks(url: str, count: int) -> tuple[list[float], list[float]]:
    receiver = Receiver()
    async with httpx.AsyncClient(base_url=url, timeout=120) as client:
        seen: list[float] = []
        hooks: list[float] = []
        for seed in range(count):  # one at a time: latency, not a queue
            response = await client.post(
                "/v1/jobs",
                files={"foreground": ("fg.png", png(96, 64, seed), "image/png")},
                data={"spec": json.dumps({**SMALL, "webhook_url": receiver.url})},
            )
            job_id = response.json()["id"]
            streamed = await follow(client, job_id)
            deadline = time.monotonic() + 60
            while job_id not in receiver.arrived:
                if time.monotonic() > deadline:
                    raise SystemExit(f"no webhook for {job_id}")
                await asyncio.sleep(0.005)
            finished = iso_seconds((await client.get(f"/v1/jobs/{job_id}")).json()["finished_at"])
            hooks.append(receiver.arrived[job_id] - finished)
            seen.append(streamed - finished)
    receiver.server.shutdown()
    return hooks, seen


# -- 2. request rate ---------------------------------------------------------------------------


async def _rate(url: str, duration: float, connections: int, headers: str = "") -> float:
    parts = urllib.parse.urlsplit(url)
    request = f"GET {parts.path} HTTP/1.1\r\nHost: {parts.netloc}\r\n{headers}\r\n".encode()
    done = 0
    stop = time.monotonic() + duration

    async def hammer() -> None:
        nonlocal done
        reader, writer = await asyncio.open_connection(parts.hostname, parts.port)
        try:
            while time.monotonic() < stop:
                writer.write(request)
                head = await reader.readuntil(b"\r\n\r\n")
                if int(head.split(b" ", 2)[1]) != 200:
                    raise SystemExit(f"{url} answered {head[:300]!r}")
                length = re.search(rb"(?i)\r\ncontent-length:\s*(\d+)", head)
                await reader.readexactly(int(length.group(1)) if length else 0)
                done += 1
        finally:
            writer.close()

    started = time.monotonic()
    await asyncio.gather(*(hammer() for _ in range(connections)))
    return done / (time.monotonic() - started)


def create_key(data_dir: Path) -> str:
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env["OVERTURE_DATA_DIR"] = str(data_dir)
    out = subprocess.run(
        [*OVERTURE, "keys", "create", "--name", "bench"],
        env=env,
        cwd=REPO,
        capture_output=True,
        check=True,
        text=True,
    ).stdout
    return out.strip().splitlines()[-2].removeprefix("key: ")


# -- 3. overhead ------------------------------------------------------------------------------


def picture(width: int, height: int) -> bytes:
    """A photo-like 1080p input (smooth gradients and some noise), PNG."""
    y, x = np.mgrid[0:height, 0:width]
    noise = np.random.default_rng(0).integers(0, 24, size=(height, width), dtype=np.int64)
    rgb = np.stack(
        [
            (x * 255 // width + noise) % 256,
            (y * 255 // height + noise) % 256,
            ((x + y) * 255 // (width + height)) % 256,
        ],
        axis=-1,
    ).astype(np.uint8)
    out = io.BytesIO()
    Image.fromarray(rgb).save(out, format="PNG")
    return out.getvalue()


def cli_render(source: Path, folder: Path) -> float:
    shutil.rmtree(folder, ignore_errors=True)
    folder.mkdir()
    command = [
        str(REPO / ".venv" / "bin" / "overture"),
        "render",
        str(source),
        "--frames",
        "48",
        "--hold",
        "24",
        "--thumbnails",
        str(folder / "thumbs"),
        "-o",
        str(folder / "out.mp4"),
    ]
    started = time.monotonic()
    subprocess.run(command, check=True, capture_output=True)
    return time.monotonic() - started


def service_render(client: httpx.Client, image: bytes) -> tuple[float, float, float]:
    """(client-seen submit -> succeeded, the row's created_at -> started_at (pick-up),
    started_at -> finished_at (the worker))."""
    started = time.monotonic()
    response = client.post(
        "/v1/jobs",
        files={"foreground": ("fg.png", image, "image/png")},
        data={"spec": json.dumps(BIG)},
    )
    job_id = response.json()["id"]
    while True:
        job = client.get(f"/v1/jobs/{job_id}").json()
        if job["status"] in ("succeeded", "failed", "canceled"):
            break
        time.sleep(POLL_SECONDS)  # the client's polling interval
    elapsed = time.monotonic() - started
    if job["status"] != "succeeded":
        raise SystemExit(f"job {job_id}: {job}")
    client.delete(f"/v1/jobs/{job_id}")
    created, started = iso_seconds(job["created_at"]), iso_seconds(job["started_at"])
    return elapsed, started - created, iso_seconds(job["finished_at"]) - started


def settle(client: httpx.Client, job_id: str, headers: dict[str, str] | None = None) -> None:
    """Wait until the job is final, so that its render does not share the measurement's CPU."""
    deadline = time.monotonic() + 120
    while client.get(f"/v1/jobs/{job_id}", headers=headers).json()["status"] not in (
        "succeeded",
        "failed",
        "canceled",
    ):
        if time.monotonic() > deadline:
            raise SystemExit(f"job {job_id} did not finish")
        time.sleep(0.05)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--webhook-jobs", type=int, default=20)
    parser.add_argument("--duration", type=float, default=4.0)
    parser.add_argument("--connections", type=int, default=16)
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--skip", default="", help="comma list of parts to skip: 1,2,3")
    args = parser.parse_args(argv)
    skip = set(args.skip.split(","))
    with tempfile.TemporaryDirectory(prefix="overture-bench-accounts-") as tmp:
        data_dir = Path(tmp) / "data"
        port = free_port()
        url = f"http://127.0.0.1:{port}"
        print(
            f"overture serve on {url}, 1 worker, cores {os.cpu_count()}, "
            f"load {os.getloadavg()[0]:.2f}"
        )
        proc = start(data_dir, port, {})
        try:
            if "3" not in skip:
                source = Path(tmp) / "fg1080.png"
                image = picture(1920, 1080)
                source.write_bytes(image)
                cli: list[float] = []
                served: list[float] = []
                pickups: list[float] = []
                workers: list[float] = []
                with httpx.Client(base_url=url, timeout=300) as client:
                    service_render(client, image)  # warm-up of both
                    cli_render(source, Path(tmp) / "cli")
                    for _ in range(args.rounds):
                        cli.append(cli_render(source, Path(tmp) / "cli"))
                        seen, pickup, work = service_render(client, image)
                        served.append(seen)
                        pickups.append(pickup)
                        workers.append(work)
                c, s = statistics.median(cli), statistics.median(served)
                print(
                    f"overhead: 1920x1080, 48 + 24 frames, mp4 with thumbnails, "
                    f"{args.rounds} rounds alternated"
                )
                print(f"  overture render            median {c:6.2f} s  {sorted(cli)}")
                print(
                    f"  service submit->succeeded  median {s:6.2f} s  ratio {s / c:.2f} "
                    f"(goal <= 1.10)"
                )
                print(
                    f"  of which: created -> started (pick-up) median "
                    f"{statistics.median(pickups):.3f} s, started -> finished (worker) median "
                    f"{statistics.median(workers):.2f} s"
                )
            if "1" not in skip:
                hooks, seen = asyncio.run(webhooks(url, args.webhook_jobs))
                print(f"webhooks: {args.webhook_jobs} jobs, finished_at -> receipt")
                print(
                    f"  webhook        p50 {statistics.median(hooks) * 1000:7.1f} ms  "
                    f"p95 {percentile(hooks, 0.95) * 1000:7.1f} ms"
                )
                print(
                    f"  event stream   p50 {statistics.median(seen) * 1000:7.1f} ms  "
                    f"p95 {percentile(seen, 0.95) * 1000:7.1f} ms (baseline)  ratio of p50 "
                    f"{statistics.median(hooks) / statistics.median(seen):.2f}"
                )
            if "2" not in skip:
                with httpx.Client(base_url=url) as client:
                    job_id = client.post(
                        "/v1/jobs",
                        files={"foreground": ("fg.png", png(32, 24, 1), "image/png")},
                        data={"spec": json.dumps(SMALL)},
                    ).json()["id"]
                    settle(client, job_id)
                job_url = f"{url}/v1/jobs/{job_id}"
                asyncio.run(_rate(job_url, 1.0, args.connections))  # warm-up
                health = asyncio.run(_rate(f"{url}/healthz", args.duration, args.connections))
                off = asyncio.run(_rate(job_url, args.duration, args.connections))
                key = create_key(data_dir)
                bearer = f"Authorization: Bearer {key}\r\n"
                deadline = time.monotonic() + 10
                while httpx.get(job_url).status_code != 401:  # auto turns auth on
                    if time.monotonic() > deadline:
                        raise SystemExit("auth did not turn on")
                    time.sleep(0.1)
                with httpx.Client(base_url=url) as client:
                    own = client.post(
                        "/v1/jobs",
                        headers={"Authorization": f"Bearer {key}"},
                        files={"foreground": ("fg.png", png(32, 24, 2), "image/png")},
                        data={"spec": json.dumps(SMALL)},
                    ).json()["id"]
                    settle(client, own, {"Authorization": f"Bearer {key}"})
                own_url = f"{url}/v1/jobs/{own}"  # the key's own job (the row's owner checked)
                on = asyncio.run(_rate(own_url, args.duration, args.connections, bearer))
                print(
                    f"GET /v1/jobs/{{id}} request rate ({args.connections} keep-alive "
                    f"connections, {args.duration:.0f} s each; rate limit counted in both):"
                )
                print(f"  GET /healthz (baseline)  {health:8.0f} /s")
                print(
                    f"  auth off                 {off:8.0f} /s   ratio to healthz "
                    f"{off / health:.2f}"
                )
                print(f"  auth on (Bearer key)     {on:8.0f} /s   ratio on/off {on / off:.2f}")
        finally:
            stop_service(proc)
    return 0


if __name__ == "__main__":
    sys.exit(main())
