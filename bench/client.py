"""Client overhead: one 1080p job through ``overture submit`` against the same job through
plain HTTP calls written by hand with httpx (POST the multipart, follow the event stream,
GET the video into a file), and through the library (``Client.submit / wait / download``),
on the same real ``overture serve``, alternated round by round so that the machine's load
falls on all three alike. Prints the median wall time of each and its ratio to the hand-made
calls (the baseline).

    .venv/bin/python bench/client.py [--rounds 5] [--frames 24]

``overture submit`` is a new process each time (what a pipeline's shell step pays: Python's
start and the client's imports); the library runs in this process.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import httpx
from PIL import Image

REPO = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO))

from overture_client import Client  # noqa: E402


def _bench_service() -> object:
    spec = importlib.util.spec_from_file_location("bench_service", REPO / "bench" / "service.py")
    assert spec is not None and spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def by_hand(url: str, image: Path, spec: dict[str, object], out: Path) -> None:
    """The baseline: what a pipeline writes without the client."""
    with httpx.Client(base_url=url, timeout=120) as http:
        response = http.post(
            "/v1/jobs",
            files={"foreground": (image.name, image.read_bytes(), "image/png")},
            data={"spec": json.dumps(spec)},
        )
        response.raise_for_status()
        job = response.json()
        with http.stream("GET", job["links"]["events"]) as events:
            for line in events.iter_lines():
                if line.startswith("data:"):
                    job = json.loads(line[5:])
                    if job["status"] in ("succeeded", "failed", "canceled"):
                        break
        assert job["status"] == "succeeded", job
        with http.stream("GET", job["links"]["video"]) as video, out.open("wb") as file:
            for chunk in video.iter_raw():
                file.write(chunk)


def with_library(url: str, image: Path, spec: dict[str, object], out: Path) -> None:
    with Client(url) as client:
        client.submit(image, spec=spec).wait().download(out)


def with_command(url: str, image: Path, spec: dict[str, object], out: Path) -> None:
    args = [str(image), "--frames", str(spec["frames"]), "--hold", str(spec["hold"])]
    done = subprocess.run(
        [str(Path(sys.executable).parent / "overture"), "submit", *args]
        + ["--server", url, "-o", str(out)],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    if done.returncode != 0:
        raise SystemExit(f"overture submit failed: {done.stderr}")


def command_start(url: str, job_id: str) -> float:
    """Seconds of ``overture jobs get ID``: one GET, so about the command's own start."""
    started = time.perf_counter()
    done = subprocess.run(
        [str(Path(sys.executable).parent / "overture"), "jobs", "get", job_id, "--server", url],
        capture_output=True,
        cwd=REPO,
    )
    assert done.returncode == 0, done.stderr
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rounds", type=int, default=5)
    parser.add_argument("--frames", type=int, default=24)
    args = parser.parse_args()
    bench_service = _bench_service()
    spec: dict[str, object] = {"frames": args.frames, "hold": 0, "format": "mp4"}
    ways = {"httpx by hand": by_hand, "Client": with_library, "overture submit": with_command}
    times: dict[str, list[float]] = {name: [] for name in ways}
    starts: list[float] = []
    with tempfile.TemporaryDirectory() as folder:
        root = Path(folder)
        image = root / "sunrise-1080p.png"
        with Image.open(REPO / "examples" / "sunrise.png") as sample:
            sample.convert("RGB").resize((1920, 1080)).save(image)
        (root / "data").mkdir()
        port = bench_service.free_port()  # type: ignore[attr-defined]
        proc = bench_service.start_service(root / "data", port, 1, 1)  # type: ignore[attr-defined]
        url = f"http://127.0.0.1:{port}"
        try:
            by_hand(url, image, spec, root / "warm-up.mp4")
            names = list(ways)
            for round_ in range(args.rounds):
                order = names[round_ % len(names) :] + names[: round_ % len(names)]
                for name in order:
                    out = root / f"{round_}-{len(times[name])}.mp4"
                    started = time.perf_counter()
                    ways[name](url, image, spec, out)
                    times[name].append(time.perf_counter() - started)
                    assert out.stat().st_size > 0
                with httpx.Client(base_url=url) as http:
                    last = http.get("/v1/jobs", params={"limit": 1}).json()["items"][0]["id"]
                starts.append(command_start(url, last))
        finally:
            bench_service.stop_service(proc)  # type: ignore[attr-defined]
    base = statistics.median(times["httpx by hand"])
    print(f"1920x1080 mp4, {args.frames} frames, {args.rounds} rounds alternated, 1 worker")
    for name, values in times.items():
        median = statistics.median(values)
        print(f"{name:>16}: median {median:6.3f} s   ratio {median / base:5.3f}x to httpx by hand")
    start = statistics.median(starts)
    print(f"the command's own start (overture jobs get, one GET): median {start:6.3f} s")


if __name__ == "__main__":
    main()
