"""The worker in-process against a temporary SQLite job table and real image files: claim,
progress, outputs renamed into place, succeeded; failures with a reason; cancel."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from dataclasses import replace
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import numpy as np
import pytest
from PIL import Image
from service_process import REPO

from service.eta import COSTS
from service.files import JobFiles
from service.queue import JobQueue
from service.settings import Settings
from service.store import JobStore, jobs
from service.worker import LEARNED_COSTS, JobRunner


def decode_video(path: Path) -> tuple[int, tuple[int, int]]:
    """Frame count and size read back by ffmpeg (not by our encoder)."""
    reader = imageio_ffmpeg.read_frames(str(path))
    meta = reader.__next__()
    frames = sum(1 for _ in reader)
    return frames, tuple(meta["size"])


@pytest.fixture
def runner(settings: Settings, store: JobStore, job_queue: JobQueue) -> JobRunner:
    return JobRunner(settings, store=store, queue=job_queue)


def test_job_runs_to_succeeded_with_outputs_in_place(
    runner: JobRunner, store: JobStore, settings: Settings, make_job: Any, make_image: Any
) -> None:
    job = make_job(make_image("fg.png", 64, 48), {"frames": 5, "hold": 2, "lead": 1})

    assert runner.run(job.id) == "succeeded"

    done = store.get(job.id)
    assert done is not None
    assert done.status == "succeeded"
    assert done.attempts == 1
    assert done.error is None
    assert (done.frames_done, done.frames_total) == (8, 8)
    assert done.lease_owner is None
    assert done.finished_at is not None and done.render_seconds is not None
    files = JobFiles(settings.files_path, job.id)
    video = files.video_path("mp4")
    assert done.output == {
        "format": "mp4",
        "width": 64,
        "height": 48,
        "frames": 8,
        "fps": 24.0,
        "duration": pytest.approx(8 / 24),
        "frame_width": 64,
        "frame_height": 48,
        "poster": 5,  # lead 1 + 5 skew frames: the last, at 0 degrees, is the whole image
        "poster_path": "poster.jpg",
        "bytes": video.stat().st_size,
        "video": "overture.mp4",
        "thumbnails": {"count": 8, "width": 160, "height": 120, "format": "jpeg"},
        "sprite": {
            "path": "thumbnails/sprite.jpg",
            "columns": 8,
            "rows": 1,
            "tile_width": 160,
            "tile_height": 120,
        },
    }
    assert decode_video(video) == (8, (64, 48))
    with Image.open(files.poster_path("jpeg")) as poster:
        assert (poster.format, poster.size) == ("JPEG", (64, 48))
    names = sorted(p.name for p in files.thumbnails_dir.iterdir())
    assert names == [f"{k:05d}.jpg" for k in range(8)] + ["sprite.jpg"]
    with Image.open(files.thumbnails_dir / "00003.jpg") as thumb:
        assert (thumb.format, thumb.size) == ("JPEG", (160, 120))
    with Image.open(files.thumbnails_dir / "sprite.jpg") as sprite:
        assert sprite.size == (8 * 160, 120)
    assert not files.work_dir.exists()


def test_the_worker_takes_its_next_eta_of_a_format_from_what_its_renders_measured(
    runner: JobRunner, settings: Settings, make_job: Any, make_image: Any
) -> None:
    # A hold long enough to measure (half a second of the encoder's reports at least: ProRes
    # encodes each repeat whole, 240 of them take 2 s here).
    spec = {"frames": 24, "hold": 240, "lead": 2, "format": "mov"}
    job = make_job(make_image("fg.png", 640, 360), spec)
    fitted = COSTS["mov"]
    assert runner.costs.costs_of(job.spec) is fitted
    assert runner.run(job.id) == "succeeded"
    learned = runner.costs.costs_of(job.spec)
    # The hold and the close as this machine made them (as fitted, they would be equal).
    assert (learned.repeat, learned.finish) != (fitted.repeat, fitted.finish)
    assert learned.repeat > 0 and (learned.base, learned.reach) == (fitted.base, fitted.reach)
    assert runner.costs.costs_of({**job.spec, "format": "mp4"}) is COSTS["mp4"]
    # The host's next worker process starts with them (kept in its scratch folder) ...
    kept = settings.scratch_path / LEARNED_COSTS
    assert JobRunner(settings).costs.costs_of(job.spec) == learned
    # ... unless the file is damaged: then with the fitted costs, and a job still renders.
    kept.write_text('{"mov": {"repeat": [NaN, "x"], "finish": 3}, "webm": [')
    fresh = JobRunner(settings)
    assert fresh.costs.costs_of(job.spec) is fitted
    small = make_job(make_image("small.png", 64, 48), {"frames": 5, "hold": 2, "format": "mov"})
    assert fresh.run(small.id) == "succeeded"
    kept.write_text('{"mov": {"repeat": [-1, "x", true], "finish": [0.5], "nope": [1]}}')
    assert JobRunner(settings).costs.costs_of(job.spec) == replace(fitted, finish=0.5)


def test_a_second_claim_of_a_finished_job_does_nothing(
    runner: JobRunner, store: JobStore, make_job: Any, make_image: Any
) -> None:
    job = make_job(make_image("fg.png", 32, 24), {"frames": 2, "hold": 0, "format": "gif"})
    assert runner.run(job.id) == "succeeded"
    first = store.get(job.id)

    assert runner.run(job.id) == "skipped"
    again = store.get(job.id)
    assert again == first


def test_a_job_held_by_another_worker_is_left_alone(
    runner: JobRunner, store: JobStore, settings: Settings, make_job: Any, make_image: Any
) -> None:
    job = make_job(make_image("fg.png", 32, 24), {"frames": 2, "hold": 0})
    assert store.claim(job.id, "elsewhere:1:x", lease_seconds=60) is not None

    assert runner.run(job.id) == "skipped"

    held = store.get(job.id)
    assert held is not None
    assert (held.status, held.lease_owner, held.attempts) == ("running", "elsewhere:1:x", 1)
    assert not JobFiles(settings.files_path, job.id).video_path("mp4").exists()


def test_over_an_image_background_with_gif_output(
    runner: JobRunner, store: JobStore, settings: Settings, make_job: Any, make_image: Any
) -> None:
    foreground = make_image("fg.png", 40, 30, seed=1)
    background = make_image("bg.jpg", 50, 40, seed=2)
    job = make_job(
        foreground,
        {"frames": 3, "hold": 1, "format": "gif", "thumbnail_width": 20},
        background=background,
    )
    assert runner.run(job.id) == "succeeded"
    done = store.get(job.id)
    assert done is not None and done.output is not None
    # The background decides the frame size; the thumbnails keep its aspect ratio.
    assert (done.output["width"], done.output["height"], done.output["frames"]) == (50, 40, 4)
    assert done.output["thumbnails"] == {"count": 4, "width": 20, "height": 16, "format": "jpeg"}
    gif = JobFiles(settings.files_path, job.id).video_path("gif")
    with Image.open(gif) as image:
        assert image.format == "GIF"
        assert image.size == (50, 40)
        assert image.n_frames == 4


def test_a_bad_image_found_while_rendering_fails_the_job_with_a_reason(
    runner: JobRunner, store: JobStore, settings: Settings, make_job: Any, tmp_path: Path
) -> None:
    # Bytes that passed no decoder: the API would refuse them, but a file can go bad later.
    broken = tmp_path / "broken.png"
    broken.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 40)
    job = make_job(broken, {"frames": 2, "hold": 0})

    assert runner.run(job.id) == "failed"

    failed = store.get(job.id)
    assert failed is not None
    assert failed.status == "failed"
    assert failed.error is not None
    assert failed.error["type"] == "invalid-image"
    assert failed.error["detail"]
    assert failed.lease_owner is None and failed.finished_at is not None
    files = JobFiles(settings.files_path, job.id)
    assert not files.work_dir.exists()
    assert not files.video_path("mp4").exists()


def test_a_missing_input_file_fails_the_job_instead_of_leaving_it_running(
    runner: JobRunner, store: JobStore, make_job: Any, make_image: Any, settings: Settings
) -> None:
    job = make_job(make_image("fg.png", 32, 24), {"frames": 2, "hold": 0})
    files = JobFiles(settings.files_path, job.id)
    (files.folder / job.inputs["foreground"]).unlink()

    assert runner.run(job.id) == "failed"

    failed = store.get(job.id)
    assert failed is not None and failed.status == "failed"
    assert failed.error is not None and failed.error["detail"]


def _run_in_thread(runner: JobRunner, job_id: str) -> tuple[threading.Thread, list[str]]:
    outcome: list[str] = []
    thread = threading.Thread(target=lambda: outcome.append(runner.run(job_id)), daemon=True)
    thread.start()
    return thread, outcome


def _big_job(make_job: Any, make_image: Any) -> Any:
    """Enough frames of a large enough image that the render is still going after the
    first progress write (heartbeat every 0.2 s in these settings)."""
    pixels = np.random.default_rng(3).integers(0, 256, size=(480, 640, 3), dtype=np.uint8)
    image = make_image("big.png", pixels=pixels)
    return make_job(image, {"frames": 1500, "hold": 0, "interpolation": "bicubic"})


def test_progress_is_written_while_rendering_and_cancel_stops_and_cleans_up(
    runner: JobRunner,
    store: JobStore,
    settings: Settings,
    make_job: Any,
    make_image: Any,
    wait_for: Any,
) -> None:
    job = _big_job(make_job, make_image)
    thread, outcome = _run_in_thread(runner, job.id)

    def rendering() -> Any:
        current = store.get(job.id)
        assert current is not None and current.status in ("queued", "running"), current
        return current if current.frames_done > 0 else None

    running = wait_for(rendering, timeout=60, what="progress to be written")
    assert 0 < running.frames_done < running.frames_total == 1500
    files = JobFiles(settings.files_path, job.id)
    assert files.work_dir.exists()

    assert store.cancel(job.id)
    thread.join(timeout=60)
    assert not thread.is_alive()

    # Canceled (not finished): the render stopped before its last frame.
    assert outcome == ["canceled"]
    canceled = store.get(job.id)
    assert canceled is not None
    assert canceled.status == "canceled"
    assert canceled.frames_done < 1500
    assert canceled.output is None
    assert not files.work_dir.exists()
    assert not files.video_path("mp4").exists()
    assert not files.thumbnails_dir.exists()


def test_a_worker_that_lost_its_lease_stops_without_touching_the_job(
    runner: JobRunner,
    store: JobStore,
    settings: Settings,
    make_job: Any,
    make_image: Any,
    wait_for: Any,
) -> None:
    job = _big_job(make_job, make_image)
    thread, outcome = _run_in_thread(runner, job.id)
    wait_for(
        lambda: (store.get(job.id) or job).frames_done > 0,
        timeout=60,
        what="progress to be written",
    )
    # As if the lease had expired and the sweeper and another worker had taken the job.
    with store.engine.begin() as conn:
        conn.execute(jobs.update().where(jobs.c.id == job.id).values(lease_owner="other:2:y"))
    thread.join(timeout=60)
    assert outcome == ["lost"]
    taken = store.get(job.id)
    assert taken is not None
    assert (taken.status, taken.lease_owner) == ("running", "other:2:y")
    assert not JobFiles(settings.files_path, job.id).video_path("mp4").exists()


def test_an_interrupt_python_drops_as_the_encoder_starts_still_gives_the_job_back(
    store: JobStore, settings: Settings, make_job: Any, make_image: Any
) -> None:
    # In CI, SIGTERM came as the render forked its ffmpeg: huey's KeyboardInterrupt was
    # raised in logging's at-fork hook, Python dropped it, and the render went on until the
    # consumer killed it at the shutdown's bound (a stop that took the whole bound).
    job = _big_job(make_job, make_image)
    done = subprocess.run(
        [
            sys.executable,
            str(Path(__file__).with_name("interrupted_render.py")),
            str(settings.data_dir),
            job.id,
        ],
        env={**os.environ, "PYTHONPATH": str(REPO)},
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert "Exception ignored" in done.stderr, done.stderr  # the interrupt was dropped
    assert done.stdout.split() == ["interrupted", "1"], done.stderr
    back = store.get(job.id)
    assert back is not None
    assert (back.status, back.attempts, back.lease_owner) == ("queued", 0, None)
    assert not JobFiles(settings.files_path, job.id).video_path("mp4").exists()
