"""End to end: the real ``overture serve`` in a subprocess, real images over HTTP, the video
decoded back by ffmpeg; a worker killed mid-job; the whole service restarted with jobs queued.
"""

from __future__ import annotations

import io
import json
import os
import signal
from pathlib import Path
from typing import Any

import httpx
import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image

pytestmark = pytest.mark.e2e
BIG_FRAMES = 1200


def png(width: int, height: int, seed: int = 0) -> bytes:
    pixels = np.random.default_rng(seed).integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    # A band of constant colour so that the frames differ visibly as it shears.
    pixels[:, : width // 4] = (250, 20, 20)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


def decode_video(data: bytes, tmp_path: Path, suffix: str) -> tuple[int, tuple[int, int]]:
    """Frame count and size as ffmpeg reads the file back."""
    path = tmp_path / f"video{suffix}"
    path.write_bytes(data)
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = reader.__next__()
    return sum(1 for _ in reader), tuple(meta["size"])


def read_events(client: httpx.Client, job_id: str) -> list[tuple[str, dict[str, Any]]]:
    """Every event of the job's stream until the server ends it (after a final status)."""
    events: list[tuple[str, dict[str, Any]]] = []
    name, data = "message", []
    with client.stream("GET", f"/v1/jobs/{job_id}/events", timeout=120) as response:
        assert response.status_code == 200
        assert response.headers["content-type"].startswith("text/event-stream")
        for line in response.iter_lines():
            if line.startswith("event:"):
                name = line[len("event:") :].strip()
            elif line.startswith("data:"):
                data.append(line[len("data:") :].strip())
            elif line == "" and data:
                events.append((name, json.loads("\n".join(data))))
                name, data = "message", []
    return events


def big_job_spec() -> dict[str, Any]:
    # Long enough that progress (written every 0.5 s) is seen well before the end even on
    # an idle machine (~1 s there, a few seconds under load), short enough to render twice.
    return {"frames": BIG_FRAMES, "hold": 0, "format": "mp4", "thumbnail_width": 32}


def test_a_job_goes_from_submission_to_video_and_thumbnails(
    shared_service: Any, tmp_path: Path
) -> None:
    spec = {"frames": 6, "hold": 2, "lead": 1, "format": "mp4", "thumbnail_width": 32}
    job = shared_service.submit(png(64, 48), spec)
    assert job["status"] == "queued"

    events = read_events(shared_service.client, job["id"])
    assert events, "the event stream sent nothing"
    last_name, last = events[-1]
    assert last["status"] == "succeeded", last
    assert {name for name, _ in events} <= {"progress", "status"}

    done = shared_service.job(job["id"])
    assert done["status"] == "succeeded"
    assert done["attempts"] == 1
    assert done["progress"]["frames_done"] == done["progress"]["frames_total"] == 9
    assert (done["output"]["frames"], done["output"]["width"], done["output"]["height"]) == (
        9,
        64,
        48,
    )

    video = shared_service.client.get(done["links"]["video"])
    assert video.status_code == 200
    assert video.headers["content-type"] == "video/mp4"
    assert decode_video(video.content, tmp_path, ".mp4") == (9, (64, 48))

    listing = shared_service.client.get(done["links"]["thumbnails"]).json()
    assert listing["count"] == 9 and len(listing["items"]) == 9
    for url in listing["items"]:
        thumb = shared_service.client.get(url)
        assert thumb.status_code == 200, url
        with Image.open(io.BytesIO(thumb.content)) as image:
            assert (image.format, image.size) == ("JPEG", (32, 24))
    sprite = shared_service.client.get(done["links"]["sprite"])
    assert sprite.status_code == 200
    with Image.open(io.BytesIO(sprite.content)) as image:
        assert image.size == (9 * 32, 24)


def test_a_gif_over_an_image_background_followed_by_polling(
    shared_service: Any, tmp_path: Path
) -> None:
    spec = {"frames": 4, "hold": 1, "direction": "out", "format": "gif"}
    job = shared_service.submit(png(40, 30, 1), spec, background=png(50, 36, 2))
    done = shared_service.wait_for_status(job["id"])
    assert done["status"] == "succeeded", done
    video = shared_service.client.get(done["links"]["video"])
    assert video.headers["content-type"] == "image/gif"
    with Image.open(io.BytesIO(video.content)) as gif:
        assert (gif.size, gif.n_frames) == ((50, 36), 5)


def wait_until_rendering(service: Any, job_id: str, wait_for: Any) -> dict[str, Any]:
    """Poll the job until a heartbeat has written progress (the render is under way)."""

    def rendering() -> dict[str, Any] | None:
        current = service.job(job_id)
        assert current["status"] in ("queued", "running"), current
        return current if current["progress"]["frames_done"] > 0 else None

    return wait_for(rendering, timeout=90, what=f"job {job_id} to make progress")


def test_sigkill_of_the_worker_mid_job_and_the_job_still_succeeds(
    running_service: Any, tmp_path: Path, wait_for: Any
) -> None:
    job = running_service.submit(png(320, 240), big_job_spec())
    wait_until_rendering(running_service, job["id"], wait_for)
    owner = running_service.store().get(job["id"]).lease_owner
    pid = int(owner.split(":")[1])
    assert pid in running_service.worker_pids()

    os.kill(pid, signal.SIGKILL)

    # At the kill the job was mid-render: the table still says running, by the dead worker.
    lost = running_service.store().get(job["id"])
    assert (lost.status, lost.lease_owner, lost.attempts) == ("running", owner, 1)
    done = running_service.wait_for_status(job["id"], timeout=150)
    assert done["status"] == "succeeded", done
    assert done["attempts"] == 2
    video = running_service.client.get(done["links"]["video"])
    assert decode_video(video.content, tmp_path, ".mp4") == (BIG_FRAMES, (320, 240))
    # huey's consumer replaced the killed worker.
    assert pid not in running_service.worker_pids()
    assert running_service.worker_pids()


def test_a_restart_with_jobs_queued_loses_none_and_leaves_no_process(
    running_service: Any, tmp_path: Path, wait_for: Any
) -> None:
    first = running_service.submit(png(320, 240), big_job_spec())
    others = [
        running_service.submit(png(48, 32, seed), {"frames": 3, "hold": 1, "format": "gif"})
        for seed in range(3)
    ]
    wait_until_rendering(running_service, first["id"], wait_for)
    processes = running_service.snapshot()
    assert len(processes) >= 5  # supervisor, api, consumer, huey's scheduler, a worker

    assert running_service.stop() == 0

    assert running_service.alive(processes) == []
    store = running_service.store()
    interrupted = store.get(first["id"])
    # Released by the SIGTERM'd worker: queued again, the attempt not counted.
    assert (interrupted.status, interrupted.attempts, interrupted.lease_owner) == (
        "queued",
        0,
        None,
    )
    assert [store.get(job["id"]).status for job in others] == ["queued"] * 3
    # Even with the queue's storage gone, the job table is enough.
    for path in running_service.data_dir.glob("queue.db*"):
        path.unlink()

    running_service.start()

    for job in [first, *others]:
        done = running_service.wait_for_status(job["id"], timeout=150)
        assert done["status"] == "succeeded", done
    assert running_service.job(first["id"])["attempts"] == 1


def test_ctrl_c_stops_the_service_and_all_its_processes(running_service: Any) -> None:
    processes = running_service.snapshot()
    workers = running_service.worker_pids()
    assert workers and all(pid in dict(processes) for pid in workers)

    running_service.popen.send_signal(signal.SIGINT)
    assert running_service.popen.wait(timeout=30) == 0

    assert running_service.alive(processes) == []


def test_cancel_mid_render_stops_the_worker_and_removes_its_files(
    shared_service: Any, wait_for: Any
) -> None:
    from service.files import JobFiles

    job = shared_service.submit(png(320, 240), big_job_spec())
    wait_until_rendering(shared_service, job["id"], wait_for)
    files = JobFiles(shared_service.data_dir / "files", job["id"])
    assert files.work_dir.exists()

    response = shared_service.client.delete(f"/v1/jobs/{job['id']}")
    assert response.status_code == 202
    assert response.json()["status"] == "canceled"

    wait_for(lambda: not files.work_dir.exists(), timeout=30, what="the attempt's files to go")
    # The single worker is free again: the next job runs.
    after = shared_service.submit(png(48, 32), {"frames": 2, "hold": 0, "format": "gif"})
    assert shared_service.wait_for_status(after["id"])["status"] == "succeeded"
    canceled = shared_service.job(job["id"])
    assert canceled["status"] == "canceled"
    assert canceled["progress"]["frames_done"] < BIG_FRAMES
    assert not files.video_path("mp4").exists()
    assert not files.thumbnails_dir.exists()


def test_migrate_command_brings_a_fresh_data_folder_to_the_latest_schema(tmp_path: Path) -> None:
    import subprocess
    import sys

    from service.migrate import current_revision
    from service.store import create_db_engine

    env = {**os.environ, "OVERTURE_DATA_DIR": str(tmp_path / "data")}
    repo = Path(__file__).resolve().parents[2]
    done = subprocess.run(
        [sys.executable, "-m", "service.cli", "migrate"],
        cwd=repo,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert done.returncode == 0, done.stderr
    engine = create_db_engine(f"sqlite:///{tmp_path / 'data' / 'overture.db'}")
    try:
        revision = current_revision(engine)
    finally:
        engine.dispose()
    assert revision is not None and revision in done.stdout


def test_serve_on_a_busy_port_exits_1_and_leaves_no_process(tmp_path: Path) -> None:
    import socket
    import subprocess
    import sys
    import time

    repo = Path(__file__).resolve().parents[2]
    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        env = {
            **{k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")},
            "OVERTURE_DATA_DIR": str(tmp_path / "data"),
            "OVERTURE_WORKERS": "1",
        }
        proc = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
            cwd=repo,
            env=env,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
        )
        seen: dict[int, int | None] = {}
        deadline = time.monotonic() + 120
        # Record every process the supervisor starts while it is up, to check them after.
        while proc.poll() is None and time.monotonic() < deadline:
            for pid in _descendants(proc.pid):
                seen.setdefault(pid, _start_time(pid))
            time.sleep(0.02)
        output = proc.communicate(timeout=60)[0].decode(errors="replace")
    assert proc.returncode == 1, output
    assert "api exited" in output
    assert len(seen) >= 2, f"the supervisor started {sorted(seen)} only"  # api, worker
    leftovers = [pid for pid, started in seen.items() if _start_time(pid) == started]
    assert leftovers == [], f"still running: {leftovers}"


def _descendants(pid: int) -> list[int]:
    found, todo = [], [pid]
    while todo:
        for task in Path(f"/proc/{todo.pop()}/task").glob("*/children"):
            try:
                children = [int(p) for p in task.read_text().split()]
            except (FileNotFoundError, ProcessLookupError):
                continue
            found.extend(children)
            todo.extend(children)
    return found


def _start_time(pid: int) -> int | None:
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return None
    fields = stat.rsplit(")", 1)[1].split()
    return None if fields[0] == "Z" else int(fields[19])
