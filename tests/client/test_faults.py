"""The client against the network's faults, with a real proxy in front of the real service:
a download cut in the middle of the body resumes with Range, a 503 with Retry-After and the
service's own 429 are retried, a submit whose answer was lost is retried with its
Idempotency-Key and makes one job, and a job is followed by polling when its event stream
cannot be had."""

from __future__ import annotations

import time
from typing import Any

import httpx
import pytest
from fault_proxy import Fault, FaultProxy, problem_answer, redirect_answer
from service_process import wait_for

from overture_client import Client, RateLimitedError, RetryPolicy

pytestmark = pytest.mark.e2e
SMALL = {"frames": 3, "hold": 1, "format": "gif", "thumbnail_width": 16}


def test_a_download_cut_mid_body_resumes_with_range(
    service: Any, proxy: FaultProxy, png: Any, tmp_path: Any
) -> None:
    with Client(proxy.url) as client:
        job = client.submit(png(320, 240, 5), spec={"frames": 24, "hold": 0, "format": "mp4"})
        job.wait(timeout=60)
        assert job.output is not None and job.output.bytes > 100_000
        whole = service.client.get(job.links.video).content
        video = f"/v1/jobs/{job.id}/video"
        cuts = [proxy.add(Fault("GET", video, "cut", after=after)) for after in (40_000, 70_000)]

        written = job.download(tmp_path / "resumed.mp4")

    assert all(cut.used.is_set() for cut in cuts)
    assert written.read_bytes() == whole
    asked = proxy.requests("GET", video)
    assert [seen.headers.get("range") for seen in asked] == [
        None,
        "bytes=40000-",
        "bytes=110000-",  # 70000 more of the second answer
    ]
    assert [seen.status for seen in asked] == [200, 206, 206]
    assert all(seen.headers.get("if-range") for seen in asked[1:])


def test_a_redirect_to_another_origin_is_followed_without_the_key_and_resumes_there(
    service: Any, proxy: FaultProxy, png: Any, tmp_path: Any
) -> None:
    # "storage" stands for a presigned storage URL: another origin (localhost, not
    # 127.0.0.1) in front of the same service, where the video is cut once mid-body.
    storage = FaultProxy(service.port)
    try:
        with Client(proxy.url, api_key="ov_example") as client:
            job = client.submit(png(320, 240, 6), spec={"frames": 16, "hold": 0, "format": "mp4"})
            job.wait(timeout=60)
            video = job.links.video
            elsewhere = f"http://localhost:{storage.port}{video}"
            for _ in range(2):
                proxy.add(Fault("GET", video, "answer", raw=redirect_answer(307, elsewhere)))
            cut = storage.add(Fault("GET", video, "cut", after=30_000))
            written = job.download(tmp_path / "redirected.mp4")
        assert cut.used.is_set()
        assert written.read_bytes() == service.client.get(video).content
        at_service = proxy.requests("GET", video)
        assert [s.headers.get("authorization") for s in at_service] == ["Bearer ov_example"] * 2
        at_storage = storage.requests("GET", video)
        assert [s.headers.get("range") for s in at_storage] == [None, "bytes=30000-"]
        assert all("authorization" not in s.headers for s in at_storage)
        assert [s.status for s in at_storage] == [200, 206]
    finally:
        storage.close()


def test_a_redirect_within_the_origin_keeps_the_key(
    proxy: FaultProxy, png: Any, tmp_path: Any
) -> None:
    with Client(proxy.url, api_key="ov_example") as client:
        job = client.submit(png(32, 24, 7), spec={"frames": 2, "hold": 0, "format": "gif"})
        job.wait(timeout=60)
        proxy.add(
            Fault("GET", job.links.sprite, "answer", raw=redirect_answer(302, job.links.sprite))
        )
        assert job.sprite()[:3] == b"\xff\xd8\xff"
    asked = proxy.requests("GET", job.links.sprite)
    assert [s.headers.get("authorization") for s in asked] == ["Bearer ov_example"] * 2


def test_a_503_with_retry_after_is_retried_and_the_submit_keeps_its_key(
    proxy: FaultProxy, png: Any
) -> None:
    retries: list[tuple[int, float, Any]] = []
    busy = proxy.add(
        Fault(
            "POST", "/v1/jobs", "answer", raw=problem_answer(503, "Busy", "service-unavailable", 1)
        )
    )
    with Client(proxy.url, on_retry=lambda *a: retries.append(a)) as client:
        job = client.submit(png(16, 16, 21), spec=SMALL)
        assert busy.used.is_set()
        [(attempt, delay, cause)] = retries
        assert attempt == 1 and cause.status_code == 503 and 1.0 <= delay <= 1.1
        posts = proxy.requests("POST", "/v1/jobs")
        assert len(posts) == 2
        assert posts[0].headers["idempotency-key"] == posts[1].headers["idempotency-key"]
        assert posts[1].status == 202
        assert job.wait(timeout=60).status == "succeeded"


def test_a_submit_whose_answer_was_lost_is_retried_and_makes_one_job(
    service: Any, proxy: FaultProxy, png: Any
) -> None:
    image = png(24, 24, 22)
    lost = proxy.add(Fault("POST", "/v1/jobs", "lose"))
    before = {job["id"] for job in service.client.get("/v1/jobs?limit=100").json()["items"]}
    with Client(proxy.url, retry=RetryPolicy(backoff=0.05)) as client:
        job = client.submit(image, spec=SMALL)
    # The service made the job and answered 202; the proxy dropped that answer.
    assert lost.used.is_set() and b" 202 " in lost.lost.split(b"\r\n", 1)[0] + b" "
    assert job.id.encode() in lost.lost
    posts = proxy.requests("POST", "/v1/jobs")
    assert [seen.status for seen in posts] == [202, 200]  # the retry got the first job back
    assert posts[0].headers["idempotency-key"] == posts[1].headers["idempotency-key"]
    after = {job["id"] for job in service.client.get("/v1/jobs?limit=100").json()["items"]}
    assert after - before == {job.id}


def test_without_an_event_stream_the_job_is_followed_by_polling(
    proxy: FaultProxy, png: Any
) -> None:
    with Client(proxy.url) as client:
        job = client.submit(png(64, 48, 23), spec={"frames": 40, "hold": 0, "format": "gif"})
        events = f"/v1/jobs/{job.id}/events"
        cuts = [proxy.add(Fault("GET", events, "cut", after=0)) for _ in range(3)]
        assert job.wait(timeout=60, poll_interval=0.1).status == "succeeded"
    assert all(cut.used.is_set() for cut in cuts)
    assert len(proxy.requests("GET", events)) == 3  # then polling, no fourth stream
    assert len(proxy.requests("GET", f"/v1/jobs/{job.id} ")) >= 1


def test_the_services_own_429_is_retried_after_its_retry_after(
    limited_service: Any, png: Any
) -> None:
    http = limited_service.client
    # One worker renders a long job; a second is queued: the queue (limit 1) is full.
    long_job = limited_service.submit(png(160, 120, 30), {"frames": 1500, "hold": 0})
    wait_for(lambda: limited_service.job(long_job["id"])["status"] == "running", timeout=60)
    queued = limited_service.submit(png(16, 16, 31), SMALL)
    refusals: list[httpx.Response] = []

    def on_retry(attempt: int, delay: float, cause: Any) -> None:
        refusals.append(cause)
        http.delete(f"/v1/jobs/{queued['id']}")  # room in the queue for the retry

    with Client(limited_service.url, on_retry=on_retry) as client:
        started = time.monotonic()
        job = client.submit(png(16, 16, 32), spec=SMALL)
        waited = time.monotonic() - started
        [refused] = refusals
        assert refused.status_code == 429 and refused.headers["retry-after"] == "5"
        assert refused.json()["type"].endswith("/queue-full")
        assert waited >= 5.0  # the service's Retry-After was honoured
        assert client.get(job.id).status in ("queued", "running", "succeeded")
        client.delete(long_job["id"])
        client.delete(job.id)

        # Without retries, the refusal is an exception carrying the problem.
        filler = client.submit(png(160, 120, 33), spec={"frames": 1500, "hold": 0})
        wait_for(lambda: client.get(filler.id).status == "running", timeout=60)
        second = client.submit(png(16, 16, 34), spec=SMALL)
        impatient = Client(limited_service.url, retry=RetryPolicy(retries=0))
        with impatient, pytest.raises(RateLimitedError) as full:
            impatient.submit(png(16, 16, 35), spec=SMALL)
        assert (full.value.slug, full.value.limit, full.value.retry_after) == (
            "queue-full",
            "max_queued_jobs",
            5.0,
        )
        client.delete(second.id)
        client.delete(filler.id)
