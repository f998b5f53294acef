"""Issue 9, points 1, 6 and 14 through the API and the real worker: sizes decided at submit,
values that could not render refused, a worker's memory capped, and failed jobs explained in
a sentence without the internals (class names, ffmpeg's text, paths)."""

from __future__ import annotations

import errno
import io
import json
import os
import re
import subprocess
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from api_helpers import (
    api_client,
    assert_problem,
    image_bytes,
    make_settings,
    run_worker,
    submit,
)
from PIL import Image
from waiting import wait_for

from engine.media import ffmpeg_exe
from engine.spec import MAX_SIDE
from service.errors import job_error
from service.files import JobFiles
from service.settings import Settings

REPO = Path(__file__).resolve().parents[2]
# What a user must never read in error.detail: Python class names, ffmpeg's own text, paths.
INTERNALS = re.compile(
    r"[A-Z]\w*(Error|Exception|Interrupt)\b|Traceback|Errno|ffmpeg|x264|\[\w+ @ 0x|/tmp/|"
    r"/data/|\.py\b"
)


def tall_png(width: int, height: int) -> bytes:
    """A real PNG of any size that compresses to a few hundred bytes (the issue's 472 bytes)."""
    buffer = io.BytesIO()
    Image.new("RGB", (width, height), (200, 30, 30)).save(buffer, format="PNG")
    return buffer.getvalue()


# -- point 1: sizes decided at submit ---------------------------------------------------------


def test_the_issue_png_of_1_by_100000_is_refused_at_submit(client: Any) -> None:
    data = tall_png(1, 100_000)
    assert len(data) < 1000
    response = submit(client, {"frames": 2}, foreground=data)
    body = assert_problem(response, 422, "limit-exceeded")
    assert body["limit"] == "max_output_side" and body["limit_value"] == MAX_SIDE
    assert body["field"] == "foreground"
    assert client.get("/v1/jobs").json()["items"] == []


def test_a_background_with_a_side_over_the_maximum_is_refused(client: Any) -> None:
    response = submit(client, {}, foreground=tall_png(10, 10), background=tall_png(MAX_SIDE + 1, 2))
    body = assert_problem(response, 422, "limit-exceeded")
    assert body["limit"] == "max_output_side" and body["field"] == "background"


@pytest.mark.parametrize(
    ("width", "limit", "value"),
    [(15, "min_thumbnail_width", 16), (1025, "max_thumbnail_width", 1024)],
)
def test_a_thumbnail_width_outside_the_settings_is_refused_at_submit(
    client: Any, width: int, limit: str, value: int
) -> None:
    body = assert_problem(submit(client, {"thumbnail_width": width}), 422, "limit-exceeded")
    assert (body["limit"], body["limit_value"], body["field"]) == (limit, value, "thumbnail_width")
    assert client.get("/v1/jobs").json()["items"] == []


def test_the_thumbnail_width_limits_are_settings(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setenv("OVERTURE_MAX_THUMBNAIL_WIDTH", "2048")
    settings = Settings(data_dir=tmp_path / "data")
    assert (settings.min_thumbnail_width, settings.max_thumbnail_width) == (16, 2048)
    with api_client(settings) as client:
        assert submit(client, {"thumbnail_width": 2048, "frames": 2}).status_code == 202


def test_an_explicit_size_over_the_maximum_side_is_a_validation_error(client: Any) -> None:
    response = submit(client, {"width": MAX_SIDE + 1, "height": 1})
    body = assert_problem(response, 422, "validation-error")
    assert body["field"] == "width"


def test_a_tall_accepted_job_renders_with_thumbnails_in_their_box(client: Any) -> None:
    # 2 x 16384, the tallest accepted: the thumbnails used to be 160 x 1310720.
    response = submit(client, {"frames": 2, "hold": 1}, foreground=tall_png(2, MAX_SIDE))
    assert response.status_code == 202, response.text
    job_id = response.json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    job = client.get(f"/v1/jobs/{job_id}").json()
    assert job["status"] == "succeeded", job
    thumb = client.get(f"/v1/jobs/{job_id}/thumbnails/0")
    with Image.open(io.BytesIO(thumb.content)) as image:
        assert image.size == (1, 640)
    sprite = client.get(f"/v1/jobs/{job_id}/sprite.jpg")
    with Image.open(io.BytesIO(sprite.content)) as image:
        assert image.size == (3, 640)


# -- point 6: values that cannot render are refused -------------------------------------------


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"fps": 1e-6}, "fps"),
        ({"fps": 0.001}, "fps"),
        ({"fps": 60, "format": "gif"}, "fps"),
        ({"fps": 240.01}, "fps"),
    ],
)
def test_a_value_that_cannot_render_is_refused_at_submit(
    client: Any, spec: dict[str, Any], field: str
) -> None:
    body = assert_problem(submit(client, spec), 422, "validation-error")
    assert body["field"] == field


def test_the_slowest_and_fastest_gif_render_every_frame(client: Any) -> None:
    for fps in (0.01, 50):
        response = submit(client, {"frames": 2, "hold": 1, "fps": fps, "format": "gif"})
        assert response.status_code == 202, response.text
        job_id = response.json()["id"]
        assert run_worker(client, job_id) == "succeeded"
        video = client.get(f"/v1/jobs/{job_id}/video")
        with Image.open(io.BytesIO(video.content)) as gif:
            assert gif.n_frames == 3
            assert gif.info["duration"] == round(1000 / fps)


# -- point 14: error details ------------------------------------------------------------------


def _failed_job(client: Any, job_id: str) -> dict[str, Any]:
    assert run_worker(client, job_id) == "failed"
    job = client.get(f"/v1/jobs/{job_id}").json()
    assert job["status"] == "failed", job
    return job["error"]


def test_an_encoder_failure_is_a_sentence_and_the_raw_text_is_logged(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, caplog: pytest.LogCaptureFixture
) -> None:
    # An ffmpeg that fails the way a broken build does (an external program, not our code).
    fake = tmp_path / "ffmpeg"
    fake.write_text(
        "#!/bin/sh\ncat > /dev/null\n"
        "echo '[libx264 @ 0x55d0c0ffee00] frobnication failed: Invalid argument' >&2\nexit 1\n"
    )
    fake.chmod(0o755)
    with api_client(make_settings(tmp_path)) as client:
        response = submit(client, {"frames": 2, "hold": 0})
        job_id = response.json()["id"]
        monkeypatch.setenv("IMAGEIO_FFMPEG_EXE", str(fake))
        ffmpeg_exe.cache_clear()
        try:
            error = _failed_job(client, job_id)
        finally:
            monkeypatch.delenv("IMAGEIO_FFMPEG_EXE")
            ffmpeg_exe.cache_clear()
    assert error["type"] == "internal-error"
    assert error["detail"].endswith(".") and not INTERNALS.search(error["detail"]), error
    assert "frobnication failed" in caplog.text  # the internals stay in the log


def test_a_missing_input_is_a_sentence_without_its_path(client: Any) -> None:
    response = submit(client, {"frames": 2, "hold": 0})
    job_id = response.json()["id"]
    folder = JobFiles(client.settings.files_path, job_id).folder / "inputs"
    for path in folder.iterdir():
        path.unlink()
    error = _failed_job(client, job_id)
    assert error["type"] == "invalid-image"
    assert error["detail"].endswith(".") and not INTERNALS.search(error["detail"]), error


def test_a_corrupt_input_is_a_sentence_without_the_decoder_text(client: Any) -> None:
    response = submit(client, {"frames": 2, "hold": 0})
    job_id = response.json()["id"]
    folder = JobFiles(client.settings.files_path, job_id).folder / "inputs"
    for path in folder.iterdir():
        path.write_bytes(path.read_bytes()[:60] + b"\0" * 40 + b"IEND\xaeB`\x82")
    error = _failed_job(client, job_id)
    assert error["type"] == "invalid-image"
    assert not INTERNALS.search(error["detail"]) and "PNG" not in error["detail"], error


def test_a_full_disk_is_storage_full() -> None:
    # The real error of a write to a full device.
    with pytest.raises(OSError) as caught, open("/dev/full", "wb", buffering=0) as full:
        full.write(b"x")
    assert caught.value.errno == errno.ENOSPC
    error = job_error(caught.value)
    assert error["type"] == "storage-full"
    assert not INTERNALS.search(error["detail"]), error


def test_a_spec_the_engine_refuses_is_its_sentence() -> None:
    from engine.errors import SpecError

    error = job_error(SpecError("fps must be at most 50 for gif, got 60", field="fps", value=60))
    assert error == {
        "type": "validation-error",
        "detail": "The spec cannot be rendered: fps must be at most 50 for gif, got 60.",
    }


# -- point 1: the worker's memory limit -------------------------------------------------------

# Runs the real worker on one job in a process of its own whose address space is capped the
# way a worker process caps itself (service.worker.limit_memory, as runner._worker_started).
_LIMITED_WORKER = """
import json, resource, sys
from service.settings import Settings
from service.worker import JobRunner, limit_memory
settings = Settings(data_dir=sys.argv[1])
applied = limit_memory(int(sys.argv[3]))
runner = JobRunner(settings)
outcome = runner.run(sys.argv[2])
print(json.dumps({"outcome": outcome, "limit": applied,
                  "soft": resource.getrlimit(resource.RLIMIT_AS)[0]}))
"""


def _run_limited(settings: Any, job_id: str, limit: int) -> dict[str, Any]:
    done = subprocess.run(
        [sys.executable, "-c", _LIMITED_WORKER, str(settings.data_dir), job_id, str(limit)],
        capture_output=True,
        text=True,
        timeout=120,
        cwd=REPO,
        env={**os.environ, "PYTHONPATH": str(REPO)},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_job_over_the_worker_memory_limit_fails_with_a_clear_error(client: Any) -> None:
    # 36 megapixels of input to decode (about 250 MB) and 4K frames to encode, over a limit
    # that a small job fits in: the limit stops the job, not the host.
    limit = 560 * 2**20
    small = submit(client, {"frames": 2, "hold": 0}).json()["id"]
    big = submit(
        client,
        {"frames": 3, "hold": 0, "width": 3840, "height": 2160},
        foreground=tall_png(6000, 6000),
    ).json()["id"]
    assert _run_limited(client.settings, small, limit) == {
        "outcome": "succeeded",
        "limit": limit,
        "soft": limit,
    }
    assert _run_limited(client.settings, big, limit)["outcome"] == "failed"
    job = client.get(f"/v1/jobs/{big}").json()
    assert job["status"] == "failed" and job["attempts"] == 1
    assert job["error"]["type"] == "resources-exhausted", job["error"]
    assert "memory" in job["error"]["detail"] and not INTERNALS.search(job["error"]["detail"])


def test_worker_processes_apply_the_memory_setting_to_themselves(start_service: Any) -> None:
    limit = 1536 * 2**20
    service = start_service(OVERTURE_WORKER_MEMORY_BYTES=str(limit))

    def address_space_limits() -> list[str] | None:
        pids = service.worker_pids()
        if not pids:
            return None
        values = []
        for pid in pids:
            limits = Path(f"/proc/{pid}/limits").read_text()
            line = next(x for x in limits.splitlines() if x.startswith("Max address space"))
            values.append(line.split()[3])
        return values if all(v != "unlimited" for v in values) else None

    assert wait_for(address_space_limits, timeout=30, what="the workers' limit") == [str(limit)]
    # The warm-up ran under the limit; a job does too.
    job = service.submit(image_bytes(40, 30), {"frames": 3, "hold": 1})
    assert service.wait_for_status(job["id"])["status"] == "succeeded"


def test_ffmpeg_inherits_the_limit(tmp_path: Path) -> None:
    # The encoder's own address space is capped too: rlimits pass through fork and exec.
    code = (
        "import sys, numpy as np\n"
        "from service.worker import limit_memory\n"
        "from engine.media import open_writer\n"
        f"limit_memory({1024 * 2**20})\n"
        "w = open_writer(sys.argv[1], 8, 8, 24.0, queue_frames=0)\n"
        "print(open(f'/proc/{w._process.pid}/limits').read())\n"
        "w.write(np.zeros((8, 8, 3), np.uint8)); w.close()\n"
    )
    done = subprocess.run(
        [sys.executable, "-c", code, str(tmp_path / "out.mp4")],
        capture_output=True,
        text=True,
        timeout=60,
        cwd=REPO,
    )
    assert done.returncode == 0, done.stderr
    line = next(line for line in done.stdout.splitlines() if line.startswith("Max address space"))
    assert line.split()[3] == str(1024 * 2**20)
    assert np.asarray(Image.new("RGB", (1, 1))).shape == (1, 1, 3)
