"""Every call of the blocking client against the real ``overture serve`` (auth off): submit
(each kind of input), get, list with its pages, wait (the event stream), download,
thumbnails, sprite, WebVTT, cancel, delete, and the service's refusals as exceptions
carrying their problem."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path
from typing import Any

import imageio_ffmpeg
import pytest
from PIL import Image

from overture_client import (
    Client,
    ConflictError,
    JobCanceled,
    JobSpec,
    NotFoundError,
    ValidationError,
)

pytestmark = pytest.mark.e2e
SMALL = {"frames": 3, "hold": 1, "format": "gif", "thumbnail_width": 16}


@pytest.fixture
def client(service: Any) -> Any:
    with Client(service.url) as c:
        yield c


def test_submit_wait_download_and_the_outputs(client: Client, png: Any, tmp_path: Path) -> None:
    seen: list[tuple[str, int]] = []
    job = client.submit(png(64, 48), spec={"frames": 6, "hold": 2, "format": "mp4"})
    assert job.status == "queued" and job.progress.frames_total == 8

    assert (
        job.wait(timeout=60, on_progress=lambda j: seen.append((j.status, j.progress.frames_done)))
        is job
    )
    assert job.status == "succeeded" and seen[-1] == ("succeeded", 8)
    assert job.output is not None and (job.output.width, job.output.height) == (64, 48)

    written = job.download(tmp_path / "out.mp4")
    assert written == tmp_path / "out.mp4" and not (tmp_path / "out.mp4.part").exists()
    assert written.stat().st_size == job.output.bytes
    reader = imageio_ffmpeg.read_frames(str(written))
    meta = next(reader)
    assert (sum(1 for _ in reader), tuple(meta["size"])) == (8, (64, 48))
    # A folder: the output's file name in it.
    assert job.download(tmp_path) == tmp_path / job.output.filename

    thumbnails = job.thumbnails()
    assert len(thumbnails) == 8
    sizes = set()
    for data in thumbnails:
        with Image.open(io.BytesIO(data)) as thumbnail:
            assert thumbnail.format == "JPEG"
            sizes.add(thumbnail.size)
    assert len(sizes) == 1
    with Image.open(io.BytesIO(job.sprite())) as sprite:
        assert sprite.format == "JPEG" and sprite.width >= next(iter(sizes))[0]
    assert job.vtt().startswith("WEBVTT")
    assert job.poster()[:3] == b"\xff\xd8\xff"  # JPEG


@pytest.mark.parametrize("kind", ["path", "bytes", "file", "pil", "spec-model"])
def test_each_kind_of_input_is_uploaded(
    client: Client, png: Any, tmp_path: Path, kind: str
) -> None:
    data = png(40, 30, 3)
    path = tmp_path / "in.png"
    path.write_bytes(data)
    spec: Any = dict(SMALL)
    if kind == "path":
        image: Any = str(path)
    elif kind == "bytes":
        image = data
    elif kind == "file":
        image = path.open("rb")
    elif kind == "pil":
        image = Image.open(path).convert("RGB").resize((20, 16))
    else:
        image, spec = path, JobSpec(**SMALL)
    job = client.submit(image, background=data if kind == "bytes" else None, spec=spec)
    job.wait(timeout=60)
    assert job.output is not None
    assert (job.output.width, job.output.height) == ((20, 16) if kind == "pil" else (40, 30))
    assert job.output.format == "gif"


def test_a_list_of_foregrounds_is_a_sequence(client: Client, png: Any) -> None:
    images = [png(32, 24, seed) for seed in (40, 41, 42)]
    job = client.submit(images, spec={"frames": 3, "hold": 1, "format": "gif"}).wait(timeout=60)
    assert job.output is not None and job.output.frames == 3 * 4
    assert job.progress.frames_total == 12


def test_get_and_list_with_its_pages(client: Client, png: Any) -> None:
    made = [client.submit(png(16, 16, seed), spec=SMALL).id for seed in range(5)]
    assert client.get(made[0]).id == made[0]
    # Newest first, over pages of two: the five just made lead the list.
    listed = [job.id for job in client.list(limit=5, page_size=2)]
    assert listed == made[::-1]
    for job_id in made:
        client.get(job_id).wait(timeout=60)
    succeeded = {job.id for job in client.list(status="succeeded")}
    assert set(made) <= succeeded
    assert all(job.status == "succeeded" for job in client.list(status="succeeded", limit=3))


def test_cancel_a_running_job_and_delete_jobs(client: Client, png: Any) -> None:
    long_job = client.submit(png(160, 120), spec={"frames": 1500, "hold": 0, "format": "mp4"})
    canceled = client.cancel(long_job.id)
    assert canceled.status == "canceled"
    with pytest.raises(JobCanceled):
        long_job.wait(timeout=30)
    # A finished job is answered as it is, not deleted by a cancel.
    assert client.cancel(long_job.id).status == "canceled"

    long_job.delete()
    with pytest.raises(NotFoundError) as gone:
        client.get(long_job.id)
    assert gone.value.status == 404 and gone.value.slug == "not-found"
    with pytest.raises(NotFoundError):
        client.delete(long_job.id)  # already gone

    running = client.submit(png(160, 120, 1), spec={"frames": 1500, "hold": 0, "format": "mp4"})
    client.delete(running.id)  # canceled, then deleted
    with pytest.raises(NotFoundError):
        client.get(running.id)


def test_refusals_are_exceptions_carrying_the_problem(
    client: Client, png: Any, tmp_path: Path
) -> None:
    with pytest.raises(ValidationError) as refused:
        client.submit(png(16, 16), spec={"frames": 1})
    assert (refused.value.status, refused.value.slug, refused.value.field) == (
        422,
        "validation-error",
        "frames",
    )
    assert "frames" in refused.value.detail

    with pytest.raises(ValidationError) as limited:
        client.submit(png(16, 16), spec={"thumbnail_width": 5000})
    assert (limited.value.slug, limited.value.limit) == ("limit-exceeded", "max_thumbnail_width")
    assert limited.value.limit_value == 1024

    with pytest.raises(ValidationError) as not_image:
        client.submit(b"not an image")
    assert not_image.value.slug == "invalid-image" and not_image.value.field == "foreground"

    queued = client.submit(png(160, 120, 2), spec={"frames": 1500, "hold": 0, "format": "mp4"})
    with pytest.raises(ConflictError) as early:
        queued.download(tmp_path / "never.mp4")
    assert early.value.slug == "job-not-done"
    assert list(tmp_path.iterdir()) == []  # no .part left behind
    client.delete(queued.id)


def test_the_same_idempotency_key_gives_the_same_job(client: Client, png: Any) -> None:
    image = png(16, 16, 9)
    first = client.submit(image, spec=SMALL, idempotency_key="client-test-key")
    again = client.submit(image, spec=SMALL, idempotency_key="client-test-key")
    assert again.id == first.id
    with pytest.raises(ValidationError) as reused:
        client.submit(png(16, 16, 10), spec=SMALL, idempotency_key="client-test-key")
    assert reused.value.slug == "idempotency-key-reused"


def test_the_client_works_without_pillow_numpy_or_the_project(
    service: Any, png: Any, tmp_path: Path
) -> None:
    # A process where only httpx and pydantic (and the standard library) can be imported.
    image = tmp_path / "in.png"
    image.write_bytes(png(24, 16, 50))
    script = f"""
import sys
class Blocked:
    def find_spec(self, name, path=None, target=None):
        if name.split(".")[0] in {{"PIL", "numpy", "engine", "service", "fastapi", "sqlalchemy"}}:
            raise ImportError(f"{{name}} is not installed here")
sys.meta_path.insert(0, Blocked())
from overture_client import Client
with Client({service.url!r}) as client:
    job = client.submit(open({str(image)!r}, "rb").read(), spec={{"frames": 2, "format": "gif"}})
    print(job.wait(timeout=60).download({str(tmp_path / "out.gif")!r}).stat().st_size)
"""
    done = subprocess.run(
        [sys.executable, "-c", script], capture_output=True, text=True, timeout=120,
        cwd=Path(__file__).resolve().parents[2],
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    assert int(done.stdout) == (tmp_path / "out.gif").stat().st_size > 0


def test_the_inputs_of_a_job_while_kept(client: Client, png: Any) -> None:
    first, second, behind = png(32, 24, seed=1), png(32, 24, seed=2), png(32, 24, seed=3)
    job = client.submit([first, second], background=behind, spec=SMALL)
    assert [i.role for i in job.info.inputs] == ["foreground", "sequence-1", "background"]
    assert job.input() == first
    assert job.input("sequence-1") == second
    assert job.input("background") == behind
    job.delete()  # canceled (its inputs removed at once) or, finished already, deleted
    with pytest.raises(NotFoundError):
        job.input()
