"""A full disk, for real: the data folder (job table, queue, files) on a small tmpfs mounted
for the test and filled with a file to leave little room.

- an upload with less than ``OVERTURE_MIN_FREE_BYTES`` free: 507 ``storage-full``, and
  ``/readyz`` 503 naming ``storage`` until there is room again;
- an upload that does not fit (the check passed, the write ran out): 507 as well, and no
  trace of it (no half-written input, no job);
- a job whose video does not fit: ``failed`` with ``storage-full`` after one attempt, its
  partial files gone, and nothing to download (409, never a partial file).

Mounting needs root (or CAP_SYS_ADMIN); without it the tests are skipped, except under
``CI=true`` where a skip would hide that the case was never tried.
"""

from __future__ import annotations

import io
import os
import subprocess
import uuid
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from api_helpers import api_client, assert_problem, submit
from PIL import Image

from service.files import JobFiles
from service.migrate import upgrade
from service.settings import Settings
from service.store import JobStore
from service.worker import JobRunner

MiB = 1024 * 1024
FS_BYTES = 16 * MiB


def _mount_tmpfs(target: Path, size: int) -> str | None:
    """Mount a tmpfs of ``size`` bytes on ``target``; None, or why it could not be done."""
    try:
        run = subprocess.run(
            ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(target)],
            capture_output=True,
            text=True,
            timeout=30,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        return f"cannot run mount: {exc}"
    if run.returncode != 0:
        return f"mount -t tmpfs failed (not root, or no CAP_SYS_ADMIN?): {run.stderr.strip()}"
    return None


@pytest.fixture
def small_fs(tmp_path: Path) -> Iterator[Path]:
    """A fresh 16 MiB tmpfs, unmounted at teardown."""
    target = tmp_path / "small-fs"
    target.mkdir()
    why = _mount_tmpfs(target, FS_BYTES)
    if why is not None:
        if os.environ.get("CI") == "true":
            pytest.fail(f"the disk-full tests must run in CI: {why}")
        pytest.skip(why)
    try:
        yield target
    finally:
        subprocess.run(["umount", "-l", str(target)], check=False, timeout=30)


def fill(fs: Path, leave: int) -> Path:
    """Take all the free space of ``fs`` but ``leave`` bytes with one file; returns it."""
    filler = fs / f"filler-{uuid.uuid4().hex[:6]}"
    free = os.statvfs(fs).f_bavail * os.statvfs(fs).f_frsize
    with filler.open("wb") as out:
        os.posix_fallocate(out.fileno(), 0, max(free - leave, 1))
    return filler


def free(fs: Path) -> int:
    stat = os.statvfs(fs)
    return stat.f_bavail * stat.f_frsize


def noise_png(width: int, height: int) -> bytes:
    """A PNG that does not compress: its size is about ``3 * width * height`` bytes."""
    pixels = np.random.default_rng(9).integers(0, 256, (height, width, 3), dtype=np.uint8)
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, "PNG", compress_level=1)
    return out.getvalue()


def job_folders(settings: Settings) -> list[str]:
    return (
        sorted(p.name for p in settings.files_path.iterdir())
        if settings.files_path.exists()
        else []
    )


def test_readyz_and_uploads_refused_under_min_free_bytes(small_fs: Path) -> None:
    settings = Settings(data_dir=small_fs / "data", min_free_bytes=4 * MiB)
    with api_client(settings) as client:
        assert client.get("/readyz").status_code == 200
        filler = fill(small_fs, leave=2 * MiB)

        body = assert_problem(client.get("/readyz"), 503, "service-unavailable")
        assert set(body["checks"]) == {"storage"}, body
        assert "OVERTURE_MIN_FREE_BYTES" in body["checks"]["storage"]

        body = assert_problem(submit(client, {"frames": 2}), 507, "storage-full")
        assert body["limit"] == "min_free_bytes" and body["limit_value"] == 4 * MiB
        assert job_folders(settings) == []
        # The service keeps answering everything else.
        assert client.get("/healthz").status_code == 200
        listing = client.get("/v1/jobs")
        assert listing.status_code == 200 and listing.json()["items"] == []

        filler.unlink()
        assert client.get("/readyz").status_code == 200
        assert submit(client, {"frames": 2}).status_code == 202


def test_an_upload_that_does_not_fit_is_507_and_leaves_nothing(small_fs: Path) -> None:
    # No margin asked for (min_free_bytes=0): the check passes, the write itself runs out.
    settings = Settings(data_dir=small_fs / "data", min_free_bytes=0)
    image = noise_png(400, 400)  # about 480 KB
    with api_client(settings) as client:
        fill(small_fs, leave=len(image) // 2)
        response = submit(client, {"frames": 2}, foreground=image)
        assert_problem(response, 507, "storage-full")
        assert job_folders(settings) == [], "a half-written input stayed"
        assert client.get("/healthz").status_code == 200
        assert client.get("/v1/jobs").json()["items"] == []


@pytest.mark.parametrize("fmt", ["avi", "mp4"])
def test_a_render_that_fills_the_disk_fails_once_with_storage_full(
    small_fs: Path, fmt: str
) -> None:
    # The job table, the queue and the files share the full disk, the hardest case: the
    # failure must still be recorded, once, and the job not tried again.
    settings = Settings(
        data_dir=small_fs / "data", min_free_bytes=0, max_attempts=3, lease_seconds=30
    )
    settings.ensure_dirs()
    store = JobStore.from_url(settings.resolved_database_url)
    upgrade(store.engine)
    try:
        with api_client(settings) as client:
            # An .avi is uncompressed (2.7 MB a 720p frame); noise keeps an .mp4 big too.
            spec = {"format": fmt, "frames": 40, "hold": 0, "width": 1280, "height": 720}
            image = noise_png(320, 180) if fmt == "avi" else noise_png(1280, 720)
            response = submit(client, spec, foreground=image)
            assert response.status_code == 202, response.text
            job_id = response.json()["id"]
            fill(small_fs, leave=3 * MiB)
            room = free(small_fs)

            runner = JobRunner(settings)
            try:
                assert runner.run(job_id) == "failed"
            finally:
                runner.store.close()

            job = client.get(f"/v1/jobs/{job_id}").json()
            assert job["status"] == "failed", job
            assert job["error"]["type"] == "storage-full", job["error"]
            record = store.get(job_id)
            assert record is not None and record.attempts == 1
            # Not retried: nothing for the sweeper to recover or re-enqueue.
            assert store.sweep(requeue_after_seconds=0) == ([], [])
            # Nothing half-written anywhere, nothing to download, the room given back.
            files = JobFiles(settings.files_path, job_id)
            assert not files.work_dir.exists()
            assert not files.video_path(fmt).exists()
            assert_problem(client.get(f"/v1/jobs/{job_id}/video"), 409, "job-not-done")
            assert free(small_fs) >= room - 256 * 1024
            assert client.get("/healthz").status_code == 200
    finally:
        store.close()
