"""Signed download links: a job's ``signed_links`` open its files and event stream without a
key; a tampered, misused or expired link is 403 problem+json."""

from __future__ import annotations

import time

import pytest
from api_helpers import assert_problem, image_bytes, run_worker, submit

from service.keys import KeyStore
from service.store import JobStore


@pytest.fixture
def finished(client_with):
    """A client with auth required, and a succeeded job of a key: (client, job, headers)."""
    client = client_with(auth="required")
    made = KeyStore(JobStore.from_url(client.settings.resolved_database_url).engine).create("a")
    headers = {"Authorization": f"Bearer {made.key}"}
    response = submit(client, {"frames": 3, "hold": 1}, foreground=image_bytes(), headers=headers)
    job_id = response.json()["id"]
    assert set(response.json()["signed_links"]) >= {"events"}
    assert response.json()["signed_links"]["video"] is None  # no outputs yet
    assert run_worker(client, job_id) == "succeeded"
    job = client.get(f"/v1/jobs/{job_id}", headers=headers).json()
    return client, job, headers


def test_signed_links_work_without_a_key(finished) -> None:
    client, job, headers = finished
    links = job["signed_links"]
    assert set(links) == {"events", "video", "poster", "sprite", "vtt", "thumbnails", "inputs"}
    for link in links.values():
        assert "expires=" in link and "signature=" in link
    assert "{role}" in links["inputs"]
    assert client.get(f"/v1/jobs/{job['id']}/inputs/foreground").status_code == 401
    uploaded = client.get(links["inputs"].replace("{role}", "foreground"))
    assert uploaded.status_code == 200
    assert (
        uploaded.content
        == client.get(f"/v1/jobs/{job['id']}/inputs/foreground", headers=headers).content
    )
    assert client.get(f"/v1/jobs/{job['id']}/video").status_code == 401  # the plain link
    video = client.get(links["video"])
    assert video.status_code == 200
    assert video.content == client.get(f"/v1/jobs/{job['id']}/video", headers=headers).content
    assert client.get(links["video"], headers={"Range": "bytes=0-9"}).status_code == 206
    assert "{k}" in links["thumbnails"]
    thumbnail = client.get(links["thumbnails"].replace("{k}", "2"))
    assert thumbnail.status_code == 200 and thumbnail.headers["content-type"] == "image/jpeg"
    assert client.get(links["sprite"]).headers["content-type"] == "image/jpeg"
    assert client.get(f"/v1/jobs/{job['id']}/poster").status_code == 401  # the plain link
    poster = client.get(links["poster"])
    assert poster.status_code == 200 and poster.headers["content-type"] == "image/jpeg"
    assert client.get(links["vtt"]).text.startswith("WEBVTT")
    events = client.get(links["events"])
    assert events.status_code == 200
    assert "event: status" in events.text and '"status":"succeeded"' in events.text
    assert client.head(links["video"]).status_code == 200


def test_a_tampered_or_misused_link_is_403(finished) -> None:
    client, job, _ = finished
    video = job["signed_links"]["video"]
    path, query = video.split("?")
    signature = query.split("signature=")[1]
    flipped = signature[:-2] + ("AA" if signature[-2:] != "AA" else "BB")
    tampered = [
        f"{path}?{query.replace(signature, flipped)}",  # another signature
        video.replace("expires=", "expires=1"),  # a later expiry
        f"{path}?signature={signature}",  # no expiry
        video.replace("/video?", "/sprite.jpg?"),  # the video's link on the sprite
        video.replace(job["id"], "0" * 32),  # on another job
    ]
    for url in tampered:
        body = assert_problem(client.get(url), 403, "forbidden")
        assert "signature" not in body["detail"].lower() or "tampered" in body["detail"]
    assert_problem(client.delete(video), 403, "forbidden")  # read-only


def test_an_expired_link_is_403_link_expired(finished) -> None:
    client, job, _ = finished
    signer = client.app.state.signer
    past = int(time.time()) - 1
    for scope, url in (("video", "video"), ("events", "events")):
        link = signer.link(job["id"], scope, past)
        assert link.startswith(f"/v1/jobs/{job['id']}/{url}?")
        assert_problem(client.get(link), 403, "link-expired")
    fresh = signer.link(job["id"], "video", int(time.time()) + 60)
    assert client.get(fresh).status_code == 200


def test_with_auth_on_the_thumbnail_list_and_the_vtt_hand_out_signed_links(finished) -> None:
    client, job, headers = finished
    items = client.get(f"/v1/jobs/{job['id']}/thumbnails", headers=headers).json()["items"]
    assert items and all("signature=" in url for url in items)
    assert client.get(items[-1]).status_code == 200  # no key: what an <img> does
    vtt = client.get(job["signed_links"]["vtt"]).text
    sprite = vtt.splitlines()[3].split("#xywh=")[0]
    assert "signature=" in sprite and client.get(sprite).status_code == 200
