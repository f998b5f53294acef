"""The outputs of a finished job as a browser or player fetches them: the video with its
headers, byte ranges and revalidation; thumbnails, sprite sheet and the WebVTT track.

The finished job is real: submitted through the API, then rendered by the real worker
function (:class:`service.worker.JobRunner`) in this process.
"""

from __future__ import annotations

import io
import json
import re
import zipfile
from collections.abc import Iterator
from dataclasses import dataclass
from email.utils import formatdate

import imageio.v3 as iio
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
from decoded import decode_rgba
from fastapi.testclient import TestClient
from PIL import Image

from service.files import JobFiles

SPEC = {"lead": 1, "frames": 5, "hold": 2, "fps": 10, "thumbnail_width": 24}  # 8 frames
FG_SIZE = (48, 32)


@dataclass
class Finished:
    client: TestClient
    id: str
    job: dict

    @property
    def base(self) -> str:
        return f"/v1/jobs/{self.id}"


@pytest.fixture(scope="module")
def finished(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Finished]:
    settings = make_settings(tmp_path_factory.mktemp("files"))
    with api_client(settings) as c:
        job_id = submit(c, SPEC, foreground=image_bytes(*FG_SIZE)).json()["id"]
        assert run_worker(c, job_id) == "succeeded"
        yield Finished(c, job_id, c.get(f"/v1/jobs/{job_id}").json())


# -- the video ------------------------------------------------------------------------------


def test_finished_job_describes_its_output(finished: Finished) -> None:
    job = finished.job
    assert job["status"] == "succeeded"
    assert job["progress"] == {"frames_done": 8, "frames_total": 8, "eta_seconds": None}
    assert job["finished_at"] is not None and job["error"] is None
    out = job["output"]
    assert out["format"] == "mp4" and out["frames"] == 8 and out["fps"] == 10
    # Named after the uploaded foreground (foreground.png): foreground-overture.mp4.
    assert out["filename"] == "foreground-overture.mp4"
    assert job["foreground_name"] == "foreground.png"
    assert out["duration"] == pytest.approx(0.8)


def test_video_is_the_mp4_with_its_frames(finished: Finished) -> None:
    response = finished.client.get(finished.base + "/video")
    assert response.status_code == 200
    assert response.headers["content-type"] == "video/mp4"
    assert response.headers["content-disposition"] == (
        'attachment; filename="foreground-overture.mp4"'
    )
    assert response.headers["accept-ranges"] == "bytes"
    assert response.headers["etag"] and response.headers["last-modified"]
    assert int(response.headers["content-length"]) == finished.job["output"]["bytes"]
    frames = iio.imread(response.content, index=None, extension=".mp4")
    out = finished.job["output"]
    assert frames.shape[0] == 8
    assert frames.shape[1:3] == (out["height"], out["width"])


@pytest.mark.parametrize("path", ["/video", "/thumbnails/3", "/sprite.jpg", "/poster"])
def test_head_gives_the_get_headers_without_the_body(finished: Finished, path: str) -> None:
    got = finished.client.get(finished.base + path)
    head = finished.client.head(finished.base + path)
    assert head.status_code == 200 and head.content == b""
    for name in ("content-type", "content-length", "etag", "last-modified", "accept-ranges"):
        assert head.headers[name] == got.headers[name], name
    assert int(head.headers["content-length"]) == len(got.content)


def test_head_of_a_missing_thumbnail_or_job_is_404(finished: Finished) -> None:
    assert finished.client.head(finished.base + "/thumbnails/99").status_code == 404
    assert finished.client.head(f"/v1/jobs/{'0' * 32}/video").status_code == 404


def test_video_inline(finished: Finished) -> None:
    response = finished.client.get(finished.base + "/video?inline=1")
    assert response.headers["content-disposition"].startswith("inline;")
    assert "foreground-overture.mp4" in response.headers["content-disposition"]


@pytest.mark.parametrize(
    ("header", "start", "stop"),
    [("bytes=0-99", 0, 100), ("bytes=100-", 100, None), ("bytes=-50", -50, None)],
)
def test_single_range_is_206_with_those_bytes(finished: Finished, header, start, stop) -> None:
    full = finished.client.get(finished.base + "/video").content
    response = finished.client.get(finished.base + "/video", headers={"Range": header})
    assert response.status_code == 206
    expected = full[start:stop]
    assert response.content == expected
    first = start if start >= 0 else len(full) + start
    assert response.headers["content-range"] == (
        f"bytes {first}-{first + len(expected) - 1}/{len(full)}"
    )


def test_two_ranges_are_one_multipart_byteranges_206(finished: Finished) -> None:
    full = finished.client.get(finished.base + "/video").content
    response = finished.client.get(finished.base + "/video", headers={"Range": "bytes=0-9,100-149"})
    assert response.status_code == 206
    kind, _, boundary = response.headers["content-type"].partition("; boundary=")
    assert kind == "multipart/byteranges" and boundary
    # RFC 9110 14.6: each part has its Content-Type and Content-Range, then its bytes.
    parts = response.content.split(b"--" + boundary.encode())
    assert parts[-1].strip() == b"--"  # the closing delimiter
    bodies = []
    for part in parts[1:-1]:
        head, _, body = part.partition(b"\r\n\r\n")
        assert b"Content-Type: video/mp4" in head
        bodies.append((head, body.removesuffix(b"\r\n")))
    assert [body for _, body in bodies] == [full[0:10], full[100:150]]
    assert b"Content-Range: bytes 0-9/%d" % len(full) in bodies[0][0]
    assert b"Content-Range: bytes 100-149/%d" % len(full) in bodies[1][0]


def test_range_past_the_end_is_416_problem(finished: Finished) -> None:
    size = finished.job["output"]["bytes"]
    response = finished.client.get(finished.base + "/video", headers={"Range": f"bytes={size}-"})
    assert_problem(response, 416, "range-not-satisfiable")
    assert response.headers["content-range"] == f"bytes */{size}"


def test_malformed_range_is_400_problem(finished: Finished) -> None:
    response = finished.client.get(finished.base + "/video", headers={"Range": "pages=1-2"})
    assert_problem(response, 400, "bad-request")


def test_if_none_match_gives_304(finished: Finished) -> None:
    etag = finished.client.get(finished.base + "/video").headers["etag"]
    response = finished.client.get(finished.base + "/video", headers={"If-None-Match": etag})
    assert response.status_code == 304
    assert response.content == b""
    assert response.headers["etag"] == etag
    weak = finished.client.get(finished.base + "/video", headers={"If-None-Match": f"W/{etag}"})
    assert weak.status_code == 304
    other = finished.client.get(finished.base + "/video", headers={"If-None-Match": '"other"'})
    assert other.status_code == 200 and len(other.content) == finished.job["output"]["bytes"]


def test_if_modified_since(finished: Finished) -> None:
    last = finished.client.get(finished.base + "/video").headers["last-modified"]
    same = finished.client.get(finished.base + "/video", headers={"If-Modified-Since": last})
    assert same.status_code == 304
    old = formatdate(0, usegmt=True)
    assert (
        finished.client.get(finished.base + "/video", headers={"If-Modified-Since": old})
    ).status_code == 200


def test_if_range_with_a_stale_etag_gives_the_whole_file(finished: Finished) -> None:
    response = finished.client.get(
        finished.base + "/video", headers={"Range": "bytes=0-9", "If-Range": '"stale"'}
    )
    assert response.status_code == 200
    assert len(response.content) == finished.job["output"]["bytes"]


# -- thumbnails, sprite, WebVTT --------------------------------------------------------------


def _image(data: bytes) -> np.ndarray:
    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"), dtype=np.int16)


def test_thumbnails_list_every_frame_in_order(finished: Finished) -> None:
    body = finished.client.get(finished.base + "/thumbnails").json()
    assert body["count"] == 8
    assert body["items"] == [f"{finished.base}/thumbnails/{k}" for k in range(8)]
    for url in body["items"]:
        response = finished.client.get(url)
        assert response.status_code == 200 and response.headers["content-type"] == "image/jpeg"
        assert _image(response.content).shape[1] == 24  # thumbnail_width


def test_thumbnail_past_the_end_is_404(finished: Finished) -> None:
    assert_problem(finished.client.get(finished.base + "/thumbnails/8"), 404, "not-found")
    assert_problem(finished.client.get(finished.base + "/thumbnails/-1"), 404, "not-found")


def test_first_thumbnail_is_the_lead_frame_and_last_the_full_image(finished: Finished) -> None:
    # Direction "in": frame 0 is the background alone (black), the hold frames the image.
    first = _image(finished.client.get(finished.base + "/thumbnails/0").content)
    last = _image(finished.client.get(finished.base + "/thumbnails/7").content)
    assert first.mean() < 8
    assert last.mean() > 60


def _cues(text: str) -> list[tuple[float, float, str]]:
    def seconds(stamp: str) -> float:
        h, m, s = stamp.split(":")
        return int(h) * 3600 + int(m) * 60 + float(s)

    cues = re.findall(r"(\d\d:\d\d:\d\d\.\d{3}) --> (\d\d:\d\d:\d\d\.\d{3})\n(\S+)", text)
    return [(seconds(a), seconds(b), url) for a, b, url in cues]


def test_vtt_maps_each_frame_time_to_its_sprite_tile(finished: Finished) -> None:
    response = finished.client.get(finished.base + "/thumbnails.vtt")
    assert response.status_code == 200
    assert response.headers["content-type"].startswith("text/vtt")
    assert response.text.startswith("WEBVTT\n")
    cues = _cues(response.text)
    assert len(cues) == 8
    sprite = _image(finished.client.get(finished.base + "/sprite.jpg").content)
    for k, (start, end, url) in enumerate(cues):
        assert start == pytest.approx(k / 10, abs=1e-3)
        assert end == pytest.approx((k + 1) / 10, abs=1e-3)
        path, _, fragment = url.partition("#xywh=")
        assert path == finished.base + "/sprite.jpg"
        x, y, w, h = (int(v) for v in fragment.split(","))
        tile = sprite[y : y + h, x : x + w]
        thumb = _image(finished.client.get(f"{finished.base}/thumbnails/{k}").content)
        assert tile.shape == thumb.shape
        # Both are JPEG copies of the same frame.
        assert np.abs(tile - thumb).mean() < 12


def test_sprite_revalidates_with_etag(finished: Finished) -> None:
    etag = finished.client.get(finished.base + "/sprite.jpg").headers["etag"]
    response = finished.client.get(finished.base + "/sprite.jpg", headers={"If-None-Match": etag})
    assert response.status_code == 304


# -- the poster ----------------------------------------------------------------------------


def test_poster_is_the_first_frame_of_the_whole_image_as_jpeg(finished: Finished) -> None:
    assert finished.job["links"]["poster"] == finished.base + "/poster"
    response = finished.client.get(finished.job["links"]["poster"])
    assert response.status_code == 200
    assert response.headers["content-type"] == "image/jpeg"
    poster = _image(response.content)
    # lead 1 + 5 skew frames: frame 5 (0 degrees) shows the whole foreground, full size.
    assert poster.shape == (FG_SIZE[1], FG_SIZE[0], 3)
    original = _image(image_bytes(*FG_SIZE))

    # A JPEG of the very image (noise): its 16 x 16 block means survive the compression.
    def blocks(a: np.ndarray) -> np.ndarray:
        return a.reshape(2, 16, 3, 16, 3).mean(axis=(1, 3))

    assert np.abs(blocks(poster) - blocks(original)).max() < 6
    lead = _image(finished.client.get(finished.base + "/thumbnails/0").content)
    assert lead.mean() < 8 and poster.mean() > 60


def test_poster_revalidates_with_etag(finished: Finished) -> None:
    first = finished.client.get(finished.base + "/poster")
    again = finished.client.get(
        finished.base + "/poster", headers={"If-None-Match": first.headers["etag"]}
    )
    assert again.status_code == 304


# -- before success, and other formats -------------------------------------------------------

OUTPUT_PATHS = [
    "/video", "/thumbnails", "/thumbnails/0", "/sprite.jpg", "/thumbnails.vtt", "/poster"
]  # fmt: skip


@pytest.mark.parametrize("path", OUTPUT_PATHS)
def test_outputs_of_a_queued_job_are_409(client, path: str) -> None:
    job_id = submit(client).json()["id"]
    body = assert_problem(client.get(f"/v1/jobs/{job_id}{path}"), 409, "job-not-done")
    assert body["job_status"] == "queued"


@pytest.mark.parametrize(
    ("fmt", "media_type"),
    [("gif", "image/gif"), ("webm", "video/webm"), ("zip", "application/zip")],
)
def test_other_formats_have_their_type_and_extension(client, fmt: str, media_type: str) -> None:
    job_id = submit(client, {"frames": 3, "hold": 1, "format": fmt}).json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    response = client.get(f"/v1/jobs/{job_id}/video")
    assert response.status_code == 200
    assert response.headers["content-type"] == media_type
    assert f'filename="foreground-overture.{fmt}"' in response.headers["content-disposition"]
    if fmt == "zip":
        assert len(zipfile.ZipFile(io.BytesIO(response.content)).namelist()) == 4
    else:
        assert iio.imread(response.content, index=None, extension=f".{fmt}").shape[0] == 4


def test_a_transparent_sequence_job_renders_every_image_in_order(client) -> None:
    spec = {
        "frames": 3, "hold": 1, "lead": 1, "format": "webm", "background_color": "transparent",
        "thumbnail_width": 16, "steps": [{}, {"axis": "horizontal", "hold": 2}],
    }  # fmt: skip
    images = [image_bytes(24, 16, seed=k) for k in range(3)]
    files = [("foreground", (f"{k}.png", data, "image/png")) for k, data in enumerate(images)]
    job = client.post("/v1/jobs", files=files, data={"spec": json.dumps(spec)}).json()
    total = 1 + (3 + 1) + (3 + 2) + (3 + 1)
    assert job["progress"]["frames_total"] == total
    unset = dict.fromkeys(["axis", "direction", "edge", "sign", "frames", "hold", "easing"])
    assert job["spec"]["steps"] == [unset, {**unset, "axis": "horizontal", "hold": 2}]
    folder = JobFiles(client.settings.files_path, job["id"]).folder
    stored = sorted(p.name for p in (folder / "inputs").iterdir())
    assert stored == ["foreground-01.png", "foreground-02.png", "foreground.png"]
    assert (folder / "inputs" / "foreground-02.png").read_bytes() == images[2]
    assert run_worker(client, job["id"]) == "succeeded"
    done = client.get(f"/v1/jobs/{job['id']}").json()
    assert done["output"]["frames"] == total
    video = folder / "overture.webm"
    frames = decode_rgba(video)
    assert frames.shape == (total, 16, 24, 4)
    assert (frames[0, ..., 3] < 16).all()  # the lead: transparent

    def blocks(a: np.ndarray) -> np.ndarray:  # 8 x 8 means: what lossy 4:2:0 keeps of noise
        return a[..., :3].astype(float).reshape(2, 8, 3, 8, 3).mean(axis=(1, 3))

    originals = [np.asarray(Image.open(io.BytesIO(data)).convert("RGB")) for data in images]
    distance = [np.abs(blocks(frames[-1]) - blocks(image)).mean() for image in originals]
    assert int(np.argmin(distance)) == 2 and distance[2] < 6, distance  # the third, in order
    assert client.get(done["links"]["thumbnails"]).json()["count"] == total
    poster = client.get(done["links"]["poster"])
    assert poster.headers["content-type"] == "image/png"
    assert Image.open(io.BytesIO(poster.content)).mode == "RGBA"


def test_deleting_a_finished_job_removes_its_files(client) -> None:
    job_id = submit(client, {"frames": 3, "hold": 0}).json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    folder = JobFiles(client.settings.files_path, job_id).folder
    assert (folder / "overture.mp4").is_file()
    assert client.delete(f"/v1/jobs/{job_id}").status_code == 204
    assert not folder.exists()
    assert_problem(client.get(f"/v1/jobs/{job_id}"), 404, "not-found")
    assert_problem(client.get(f"/v1/jobs/{job_id}/video"), 404, "not-found")
