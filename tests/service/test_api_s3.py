"""The API and the worker on objects in a bucket (moto's real S3 server, a fresh bucket per
test), as a client sees them: uploads land in the bucket, not on a local disk; outputs are
stored with their Content-Type and Content-Disposition; downloads answer 307 to a presigned
URL that really serves them, or with ``s3_proxy`` the API streams them with ranges and
validators; delete and cancel remove the objects; an unreachable storage is a 503.

The job is real: submitted through the API, rendered by the real worker function in this
process (:class:`service.worker.JobRunner`), read back by a decoder.
"""

from __future__ import annotations

import io
import urllib.parse
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from api_helpers import api_client, assert_problem, image_bytes, make_settings, run_worker, submit
from fastapi.testclient import TestClient
from PIL import Image

from service.storage.s3 import MULTIPART_BYTES
from service.webvtt import track_of
from service.worker import LEARNED_COSTS

SPEC = {"frames": 4, "hold": 1, "fps": 10, "format": "gif", "thumbnail_width": 16}
FG_SIZE = (40, 24)


@pytest.fixture
def s3_app(tmp_path: Path, s3_server: Any, s3_bucket: str) -> Iterator[Callable[..., TestClient]]:
    """``s3_app(**settings)``: a client of an app whose storage is ``s3://<bucket>/jobs``."""
    stack: list[Any] = []

    def make(**overrides: Any) -> TestClient:
        settings = make_settings(
            tmp_path / f"app{len(stack)}",
            storage_url=f"s3://{s3_bucket}/jobs",
            s3_endpoint_url=s3_server.endpoint,
            **overrides,
        )
        manager = api_client(settings)
        stack.append(manager)
        return manager.__enter__()

    yield make
    for manager in reversed(stack):
        manager.__exit__(None, None, None)


def objects(s3_server: Any, bucket: str) -> dict[str, dict[str, Any]]:
    """Every object of the bucket: key -> its HEAD."""
    client = s3_server.client()
    found = {}
    for page in client.get_paginator("list_objects_v2").paginate(Bucket=bucket):
        for item in page.get("Contents", []):
            found[item["Key"]] = client.head_object(Bucket=bucket, Key=item["Key"])
    return found


def finished_job(client: TestClient) -> dict[str, Any]:
    job_id = submit(client, SPEC, foreground=image_bytes(*FG_SIZE)).json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    job = client.get(f"/v1/jobs/{job_id}").json()
    assert job["status"] == "succeeded"
    return job


def stored_track(client: TestClient, job_id: str) -> str:
    """The WebVTT the API makes from the job row with local files (the same function)."""
    record = client.app.state.store.get(job_id)  # type: ignore[attr-defined]
    track = track_of(job_id, record.output)
    assert track is not None and track.count(f"/v1/jobs/{job_id}/sprite.jpg#xywh=") == 5
    return track


def gif_frames(data: bytes) -> list[tuple[int, int]]:
    with Image.open(io.BytesIO(data)) as image:
        sizes = []
        for index in range(image.n_frames):
            image.seek(index)
            sizes.append(image.size)
        return sizes


def test_upload_lands_in_the_bucket_and_nothing_stays_on_local_disk(
    s3_app: Callable[..., TestClient], s3_server: Any, s3_bucket: str
) -> None:
    client = s3_app()
    png = image_bytes(*FG_SIZE)
    response = submit(client, SPEC, foreground=png)
    assert response.status_code == 202, response.text
    job_id = response.json()["id"]
    stored = objects(s3_server, s3_bucket)
    key = f"jobs/{job_id[:2]}/{job_id}/inputs/foreground.png"
    assert list(stored) == [key]
    assert stored[key]["ContentType"] == "image/png"
    body = s3_server.client().get_object(Bucket=s3_bucket, Key=key)["Body"].read()
    assert body == png
    settings = client.settings  # type: ignore[attr-defined]
    assert not settings.files_path.exists(), "no local files folder with objects"
    assert list(settings.scratch_path.iterdir()) == [], "the upload's scratch copy is gone"


def test_an_upload_over_the_multipart_size_is_stored_whole(
    s3_app: Callable[..., TestClient], s3_server: Any, s3_bucket: str
) -> None:
    client = s3_app()
    # Noise does not compress: a PNG over one multipart part.
    big = image_bytes(1800, 1700)
    assert len(big) > MULTIPART_BYTES
    response = submit(client, {"frames": 2, "hold": 0}, foreground=big)
    assert response.status_code == 202, response.text
    (head,) = objects(s3_server, s3_bucket).values()
    assert head["ContentLength"] == len(big)
    assert head["ETag"].strip('"').endswith("-2"), "uploaded in parts"


def test_outputs_are_objects_with_their_headers_and_the_worker_leaves_no_scratch(
    s3_app: Callable[..., TestClient], s3_server: Any, s3_bucket: str
) -> None:
    client = s3_app()
    job = finished_job(client)
    prefix = f"jobs/{job['id'][:2]}/{job['id']}/"
    stored = objects(s3_server, s3_bucket)
    names = {key.removeprefix(prefix): head for key, head in stored.items()}
    assert names["overture.gif"]["ContentType"] == "image/gif"
    # Named after the uploaded foreground, like the local file's download.
    assert names["overture.gif"]["ContentDisposition"] == (
        f'attachment; filename="{Path(job["foreground_name"]).stem}-overture.gif"'
    )
    assert names["overture.gif"]["ContentLength"] == job["output"]["bytes"]
    thumbnails = sorted(n for n in names if n.startswith("thumbnails/0"))
    assert len(thumbnails) == job["output"]["frames"] == 5
    assert {names[n]["ContentType"] for n in thumbnails} == {"image/jpeg"}
    assert names["thumbnails/sprite.jpg"]["ContentType"] == "image/jpeg"
    assert names["thumbnails.vtt"]["ContentType"].startswith("text/vtt")
    assert names["poster.jpg"]["ContentType"] == "image/jpeg"
    settings = client.settings  # type: ignore[attr-defined]
    # What stays is the host's own: the costs its renders measured, for the next ETA.
    left = [p for p in settings.scratch_path.rglob("*") if p.name not in ("jobs", LEARNED_COSTS)]
    assert left == [], "an attempt's scratch space is gone"


def test_downloads_redirect_to_presigned_urls_that_serve_the_files(
    s3_app: Callable[..., TestClient], s3_server: Any
) -> None:
    client = s3_app(signed_url_seconds=120)
    job = finished_job(client)
    base = f"/v1/jobs/{job['id']}"
    answer = client.get(f"{base}/video", follow_redirects=False)
    assert answer.status_code == 307
    assert answer.headers["cache-control"] == "no-store"
    location = answer.headers["location"]
    assert location.startswith(s3_server.endpoint + "/")
    query = urllib.parse.parse_qs(urllib.parse.urlsplit(location).query)
    assert query["X-Amz-Expires"] == ["120"]
    video = httpx.get(location)
    assert video.status_code == 200
    assert video.headers["content-type"] == "image/gif"
    assert video.headers["content-disposition"].startswith("attachment;")
    assert gif_frames(video.content) == [FG_SIZE] * 5
    inline = httpx.get(
        client.get(f"{base}/video?inline=1", follow_redirects=False).headers["location"]
    )
    assert inline.headers["content-disposition"].startswith("inline;")
    head = client.head(f"{base}/video", follow_redirects=False)
    assert head.status_code == 307
    probed = httpx.head(head.headers["location"])
    assert probed.status_code == 200 and int(probed.headers["content-length"]) == len(video.content)

    thumb = client.get(f"{base}/thumbnails/3", follow_redirects=False)
    assert thumb.status_code == 307
    picture = httpx.get(thumb.headers["location"])
    assert picture.headers["content-type"] == "image/jpeg"
    with Image.open(io.BytesIO(picture.content)) as image:
        assert image.width == 16
    sprite = httpx.get(client.get(f"{base}/sprite.jpg", follow_redirects=False).headers["location"])
    with Image.open(io.BytesIO(sprite.content)) as image:
        assert image.format == "JPEG"
    vtt = client.get(f"{base}/thumbnails.vtt", follow_redirects=False)
    assert vtt.status_code == 307
    track = httpx.get(vtt.headers["location"])
    assert track.headers["content-type"].startswith("text/vtt")
    assert track.text == stored_track(client, job["id"])
    poster = client.get(f"{base}/poster", follow_redirects=False)
    assert poster.status_code == 307
    still = httpx.get(poster.headers["location"])
    assert still.headers["content-type"] == "image/jpeg"
    with Image.open(io.BytesIO(still.content)) as image:
        assert image.size == FG_SIZE
    # Missing things are still the API's problems, not a redirect.
    assert_problem(client.get(f"{base}/thumbnails/5", follow_redirects=False), 404, "not-found")


def test_the_page_may_load_media_from_the_storage_origin_only_when_redirected(
    s3_app: Callable[..., TestClient], s3_server: Any
) -> None:
    csp = s3_app().get("/").headers["content-security-policy"]
    directives = dict(d.strip().split(" ", 1) for d in csp.split(";"))
    for name in ("media-src", "img-src", "connect-src"):
        assert s3_server.endpoint in directives[name].split(), (name, csp)
    assert s3_server.endpoint not in directives["script-src"]
    proxied = s3_app(s3_proxy=True).get("/").headers["content-security-policy"]
    assert s3_server.endpoint not in proxied


def test_proxied_downloads_stream_with_ranges_and_validators(
    s3_app: Callable[..., TestClient],
) -> None:
    client = s3_app(s3_proxy=True)
    job = finished_job(client)
    url = f"/v1/jobs/{job['id']}/video"
    whole = client.get(url, follow_redirects=False)
    assert whole.status_code == 200
    data = whole.content
    assert len(data) == job["output"]["bytes"] == int(whole.headers["content-length"])
    assert gif_frames(data) == [FG_SIZE] * 5
    assert whole.headers["content-type"] == "image/gif"
    assert whole.headers["accept-ranges"] == "bytes"
    assert (
        whole.headers["content-disposition"]
        == f'attachment; filename="{Path(job["foreground_name"]).stem}-overture.gif"'
    )
    etag = whole.headers["etag"]

    part = client.get(url, headers={"Range": "bytes=2-9"})
    assert part.status_code == 206 and part.content == data[2:10]
    assert part.headers["content-range"] == f"bytes 2-9/{len(data)}"
    suffix = client.get(url, headers={"Range": "bytes=-4"})
    assert suffix.status_code == 206 and suffix.content == data[-4:]
    several = client.get(url, headers={"Range": "bytes=0-1, 5-6"})
    assert several.status_code == 206
    assert several.headers["content-type"].startswith("multipart/byteranges; boundary=")
    assert int(several.headers["content-length"]) == len(several.content)
    assert data[0:2] in several.content and data[5:7] in several.content

    assert client.get(url, headers={"If-None-Match": etag}).status_code == 304
    assert (
        client.get(url, headers={"If-Modified-Since": whole.headers["last-modified"]}).status_code
        == 304
    )
    stale = client.get(url, headers={"Range": "bytes=0-3", "If-Range": '"other"'})
    assert stale.status_code == 200 and stale.content == data
    fresh = client.get(url, headers={"Range": "bytes=0-3", "If-Range": etag})
    assert fresh.status_code == 206 and fresh.content == data[:4]
    modified = whole.headers["last-modified"]
    dated = client.get(url, headers={"Range": "bytes=0-3", "If-Range": modified})
    assert dated.status_code == 206 and dated.content == data[:4]
    assert_problem(client.get(url, headers={"Range": "bytes=zz"}), 400, "bad-request")
    assert_problem(
        client.get(url, headers={"Range": f"bytes={len(data) + 5}-"}), 416, "range-not-satisfiable"
    )
    head = client.head(url)
    assert head.status_code == 200 and head.content == b""
    assert int(head.headers["content-length"]) == len(data)
    thumb = client.get(f"/v1/jobs/{job['id']}/thumbnails/0")
    assert thumb.status_code == 200 and thumb.headers["content-type"] == "image/jpeg"
    vtt = client.get(f"/v1/jobs/{job['id']}/thumbnails.vtt")
    assert vtt.status_code == 200 and vtt.text == stored_track(client, job["id"])


def test_delete_and_cancel_remove_the_objects(
    s3_app: Callable[..., TestClient], s3_server: Any, s3_bucket: str
) -> None:
    client = s3_app()
    done = finished_job(client)
    queued = submit(client, SPEC, foreground=image_bytes(*FG_SIZE)).json()
    assert {k.split("/")[2] for k in objects(s3_server, s3_bucket)} == {done["id"], queued["id"]}
    canceled = client.delete(f"/v1/jobs/{queued['id']}")
    assert canceled.status_code == 202 and canceled.json()["status"] == "canceled"
    assert {k.split("/")[2] for k in objects(s3_server, s3_bucket)} == {done["id"]}
    assert client.delete(f"/v1/jobs/{done['id']}").status_code == 204
    assert objects(s3_server, s3_bucket) == {}


def test_an_unreachable_storage_is_503_and_not_ready(tmp_path: Path, s3_bucket: str) -> None:
    from waiting import free_port

    settings = make_settings(
        tmp_path,
        storage_url=f"s3://{s3_bucket}/jobs",
        s3_endpoint_url=f"http://127.0.0.1:{free_port()}",
    )
    with api_client(settings) as client:
        ready = assert_problem(client.get("/readyz"), 503, "service-unavailable")
        assert "storage" in ready["checks"]
        refused = assert_problem(submit(client, SPEC), 503, "service-unavailable")
        assert "storage" in refused["detail"]
        assert client.get("/v1/jobs").json()["items"] == [], "no job without its inputs"
        assert list(settings.scratch_path.iterdir()) == []


def test_retention_removes_the_objects_of_an_expired_job(
    s3_app: Callable[..., TestClient], s3_server: Any, s3_bucket: str
) -> None:
    from waiting import wait_for

    from service.sweeper import expire_jobs

    client = s3_app()
    kept = finished_job(client)
    job_id = submit(client, {**SPEC, "retention_seconds": 1}, foreground=image_bytes(*FG_SIZE))
    job_id = job_id.json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    wait_for(
        lambda: client.get(f"/v1/jobs/{job_id}/video", follow_redirects=False).status_code == 410,
        timeout=10,
        what="the video to expire",
    )
    assert any(job_id in key for key in objects(s3_server, s3_bucket))
    store = client.app.state.store  # type: ignore[attr-defined]
    assert expire_jobs(store, client.settings) == [job_id]  # type: ignore[attr-defined]
    left = {key.split("/")[2] for key in objects(s3_server, s3_bucket)}
    assert left == {kept["id"]}, "only the expired job's objects go"


def test_with_auth_on_signed_links_redirect_and_the_vtt_cues_are_signed(
    s3_app: Callable[..., TestClient],
) -> None:
    from service.keys import KeyStore

    client = s3_app(auth="required")
    made = KeyStore(client.app.state.store.engine).create("a")  # type: ignore[attr-defined]
    headers = {"Authorization": f"Bearer {made.key}"}
    job_id = submit(client, SPEC, foreground=image_bytes(*FG_SIZE), headers=headers).json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    links = client.get(f"/v1/jobs/{job_id}", headers=headers).json()["signed_links"]
    assert client.get(f"/v1/jobs/{job_id}/video", follow_redirects=False).status_code == 401
    video = client.get(links["video"], follow_redirects=False)
    assert video.status_code == 307
    assert gif_frames(httpx.get(video.headers["location"]).content) == [FG_SIZE] * 5
    track = client.get(links["vtt"], follow_redirects=False)
    assert track.status_code == 200, "with auth on the API writes the track"
    cues = [line for line in track.text.splitlines() if "#xywh=" in line]
    assert len(cues) == 5 and all("signature=" in cue for cue in cues)
    sprite = client.get(cues[0].split("#")[0], follow_redirects=False)
    assert sprite.status_code == 307
    assert httpx.get(sprite.headers["location"]).headers["content-type"] == "image/jpeg"


def test_the_inputs_are_streamed_from_the_bucket_with_their_type_and_name(
    s3_app: Callable[..., TestClient],
) -> None:
    client = s3_app()
    png = image_bytes(*FG_SIZE)
    jpeg = image_bytes(*FG_SIZE, "JPEG", seed=3)
    files = {
        "foreground": ("front.png", png, "image/png"),
        "background": ("behind.jpg", jpeg, "image/jpeg"),
    }
    job = client.post("/v1/jobs", files=files, data={"spec": '{"frames": 2}'}).json()
    for role, data, media_type, name in (
        ("foreground", png, "image/png", "front.png"),
        ("background", jpeg, "image/jpeg", "behind.jpg"),
    ):
        # Through the API, not a redirect: the page fetch()es them (no CORS on the bucket).
        answer = client.get(f"/v1/jobs/{job['id']}/inputs/{role}", follow_redirects=False)
        assert answer.status_code == 200, answer.text
        assert answer.content == data
        assert answer.headers["content-type"] == media_type
        assert answer.headers["content-disposition"] == f'inline; filename="{name}"'
    assert client.delete(f"/v1/jobs/{job['id']}").status_code == 202
    assert_problem(client.get(f"/v1/jobs/{job['id']}/inputs/foreground"), 404, "not-found")


@pytest.mark.parametrize("proxy", [False, True])
def test_a_foreground_named_in_any_script_names_the_download_in_the_bucket_too(
    s3_app: Callable[..., TestClient], s3_server: Any, s3_bucket: str, proxy: bool
) -> None:
    """A defect: the worker stored the video with a Content-Disposition that had to be
    ASCII, so a foreground called ``café.png`` failed its job at publishing (local files
    were named by Starlette's RFC 5987 ``filename*`` all along)."""
    client = s3_app(s3_proxy=proxy)
    job_id = submit(client, SPEC, foreground=image_bytes(*FG_SIZE), filename="café.png").json()[
        "id"
    ]
    assert run_worker(client, job_id) == "succeeded"
    named = "attachment; filename*=utf-8''caf%C3%A9-overture.gif"
    stored = objects(s3_server, s3_bucket)[f"jobs/{job_id[:2]}/{job_id}/overture.gif"]
    assert stored["ContentDisposition"] == named
    answer = client.get(f"/v1/jobs/{job_id}/video", follow_redirects=False)
    if not proxy:  # the bucket answers the presigned link with the name stored
        assert answer.status_code == 307
        answer = httpx.get(answer.headers["location"])
    assert answer.status_code == 200 and gif_frames(answer.content) == [FG_SIZE] * 5
    assert answer.headers["content-disposition"] == named
