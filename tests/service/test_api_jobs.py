"""The job resource as a client sees it: submit, read, list, follow, cancel, delete; health
and metrics. Jobs move through their states by the store's own worker-side calls (claim,
heartbeat, succeed), or by the real worker function."""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Iterator
from datetime import UTC, datetime
from pathlib import Path

import httpx
import pytest
from api_helpers import (
    assert_problem,
    image_bytes,
    make_settings,
    run_worker,
    served_in_thread,
    submit,
)

from engine.spec import OvertureSpec
from service.api import sse
from service.files import JobFiles
from service.store import JobStore

JOB_KEYS = {
    "id",
    "status",
    "spec",
    "attempts",
    "progress",
    "error",
    "created_at",
    "started_at",
    "finished_at",
    "updated_at",
    "output",
    "links",
    "foreground_name",
    "background_name",
    "inputs",
    "expires_at",
    "signed_links",
}


def worker_store(client) -> JobStore:
    """A second connection to the app's job table, playing the worker's side."""
    return JobStore.from_url(client.settings.resolved_database_url)


def parse_time(text: str) -> datetime:
    value = datetime.fromisoformat(text)
    assert value.tzinfo is not None and value.utcoffset().total_seconds() == 0
    return value


# -- create and read ------------------------------------------------------------------------


def test_create_answers_202_with_location_and_the_queued_job(client) -> None:
    before = datetime.now(UTC)
    response = submit(client, {"lead": 3, "frames": 7, "hold": 3})  # the paper's movie 2
    assert response.status_code == 202
    job = response.json()
    assert set(job) == JOB_KEYS
    assert response.headers["location"] == f"/v1/jobs/{job['id']}"
    assert job["status"] == "queued" and job["attempts"] == 0
    assert job["progress"] == {"frames_done": 0, "frames_total": 13, "eta_seconds": None}
    assert job["error"] is None and job["output"] is None and job["started_at"] is None
    created = parse_time(job["created_at"])
    assert before.timestamp() - 1 <= created.timestamp() <= time.time() + 1
    base = f"/v1/jobs/{job['id']}"
    assert job["links"] == {
        "self": base,
        "events": f"{base}/events",
        "video": f"{base}/video",
        "thumbnails": f"{base}/thumbnails",
        "sprite": f"{base}/sprite.jpg",
        "vtt": f"{base}/thumbnails.vtt",
        "poster": f"{base}/poster",
    }
    assert client.get(base).json() == job


def test_stored_spec_is_complete_with_the_engine_defaults(client) -> None:
    job = submit(client, {"frames": 5, "background_color": "red"}).json()
    defaults = OvertureSpec().to_mapping()
    expected = {
        **defaults,
        "frames": 5,
        "background_color": "#ff0000",
        "format": "mp4",
        "codec": None,
        "crf": None,
        "preset": None,
        "thumbnail_width": 160,
        "webhook_url": None,
        "retention_seconds": None,
    }
    assert job["spec"] == expected


def test_no_spec_means_every_default(client) -> None:
    job = submit(client).json()
    assert job["progress"]["frames_total"] == OvertureSpec().total_frames
    assert job["spec"]["format"] == "mp4"


def test_inputs_are_stored_with_the_decoded_format_not_the_client_name(client) -> None:
    jpeg, webp = image_bytes(format="JPEG"), image_bytes(format="WEBP", seed=3)
    job = submit(client, foreground=jpeg, background=webp, filename="../../evil.png").json()
    files = JobFiles(client.settings.files_path, job["id"])
    assert files.input_path("foreground", ".jpg").read_bytes() == jpeg
    assert files.input_path("background", ".webp").read_bytes() == webp
    assert sorted(p.name for p in (files.folder / "inputs").iterdir()) == [
        "background.webp",
        "foreground.jpg",
    ]


def test_created_job_is_on_the_queue(client) -> None:
    depth = client.app.state.queue.depth()
    submit(client)
    assert client.app.state.queue.depth() == depth + 1


# -- idempotency ----------------------------------------------------------------------------


def test_same_idempotency_key_returns_the_first_job(client) -> None:
    first = submit(client, {"frames": 4}, headers={"Idempotency-Key": "order-1"})
    again = submit(client, {"frames": 4}, headers={"Idempotency-Key": "order-1"})
    assert first.status_code == 202
    assert again.status_code == 200
    assert again.json()["id"] == first.json()["id"]
    assert again.headers["location"] == first.headers["location"]
    other = submit(client, {"frames": 4}, headers={"Idempotency-Key": "order-2"})
    assert other.status_code == 202 and other.json()["id"] != first.json()["id"]
    assert len(client.get("/v1/jobs").json()["items"]) == 2
    assert client.app.state.queue.depth() == 2  # the retry enqueued nothing


@pytest.mark.parametrize("key", ["tab\there", "bell\x07", "del\x7f", "caf\xe9"])
def test_an_idempotency_key_outside_printable_ascii_is_refused(client, key: str) -> None:
    response = submit(client, {"frames": 4}, headers={"Idempotency-Key": key.encode("latin-1")})
    assert_problem(response, 422, "validation-error")
    assert response.json()["errors"][0]["field"] == "Idempotency-Key"
    assert client.get("/v1/jobs").json()["items"] == []


def test_retry_with_its_key_gets_the_job_even_when_the_queue_is_full(client_with) -> None:
    c = client_with(max_queued_jobs=1)
    first = submit(c, headers={"Idempotency-Key": "k"})
    assert_problem(submit(c), 429, "queue-full")
    again = submit(c, headers={"Idempotency-Key": "k"})
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"]


def test_a_key_reused_with_another_image_or_spec_is_refused_and_creates_nothing(client) -> None:
    first = submit(client, {"frames": 4}, headers={"Idempotency-Key": "order-1"})
    assert first.status_code == 202
    other_image = submit(
        client,
        {"frames": 4},
        foreground=image_bytes(seed=1),
        headers={"Idempotency-Key": "order-1"},
    )
    body = assert_problem(other_image, 422, "idempotency-key-reused")
    assert body["field"] == "Idempotency-Key"
    other_spec = submit(client, {"frames": 5}, headers={"Idempotency-Key": "order-1"})
    assert_problem(other_spec, 422, "idempotency-key-reused")
    with_background = submit(
        client,
        {"frames": 4},
        background=image_bytes(seed=2),
        headers={"Idempotency-Key": "order-1"},
    )
    assert_problem(with_background, 422, "idempotency-key-reused")
    assert [j["id"] for j in client.get("/v1/jobs").json()["items"]] == [first.json()["id"]]
    # Nothing of the refused requests was left in the files folder.
    inputs = [p.parent.name for p in client.settings.files_path.rglob("inputs")]
    assert inputs == [first.json()["id"]]


def test_the_same_request_spelt_with_its_defaults_is_the_same_request(client) -> None:
    first = submit(client, {}, headers={"Idempotency-Key": "k"})
    spelt_out = {"frames": OvertureSpec().frames, "format": "mp4", "thumbnail_width": 160}
    again = submit(client, spelt_out, filename="another-name.png", headers={"Idempotency-Key": "k"})
    assert again.status_code == 200, again.text
    assert again.json()["id"] == first.json()["id"]


def test_a_key_expires_then_names_a_new_job(client_with, wait_for) -> None:
    c = client_with(idempotency_key_seconds=0.5)
    first = submit(c, {"frames": 4}, headers={"Idempotency-Key": "k"})
    assert first.status_code == 202

    # Within its lifetime another request with the key is refused; once it has passed,
    # the key is free (polled: the time passing is what is waited for).
    def new_job() -> object:
        response = submit(c, {"frames": 5}, headers={"Idempotency-Key": "k"})
        if response.status_code == 422:
            assert_problem(response, 422, "idempotency-key-reused")
            return None
        return response

    second = wait_for(new_job, timeout=10, interval=0.1, what="the key to expire")
    assert second.status_code == 202, second.text
    assert second.json()["id"] != first.json()["id"]
    # The key now names the second job: its request again gets it back.
    again = submit(c, {"frames": 5}, headers={"Idempotency-Key": "k"})
    assert again.status_code == 200 and again.json()["id"] == second.json()["id"]
    # The first job lives on, without the key.
    assert c.get(f"/v1/jobs/{first.json()['id']}").status_code == 200


def test_concurrent_posts_with_one_key_make_one_job(client) -> None:
    responses = []

    def post() -> None:
        responses.append(submit(client, headers={"Idempotency-Key": "race"}))

    threads = [threading.Thread(target=post) for _ in range(4)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(r.status_code for r in responses)[-1] in (200, 202)
    assert len({r.json()["id"] for r in responses}) == 1
    assert len(client.get("/v1/jobs").json()["items"]) == 1
    # The losers' uploads were removed: only the winner has a folder.
    root = client.settings.files_path
    assert [p.name for p in root.glob("*/*")] == [responses[0].json()["id"]]


# -- list -----------------------------------------------------------------------------------


def test_list_pages_newest_first_with_a_cursor(client) -> None:
    ids = [submit(client).json()["id"] for _ in range(5)]
    seen, cursor, pages = [], None, 0
    while True:
        query = "limit=2" + (f"&cursor={cursor}" if cursor else "")
        body = client.get(f"/v1/jobs?{query}").json()
        pages += 1
        assert len(body["items"]) <= 2
        seen += [job["id"] for job in body["items"]]
        cursor = body["next_cursor"]
        if cursor is None:
            break
    assert pages == 3
    assert seen == ids[::-1]


def test_list_filters_by_status(client) -> None:
    ids = [submit(client).json()["id"] for _ in range(3)]
    assert client.delete(f"/v1/jobs/{ids[1]}").status_code == 202
    canceled = client.get("/v1/jobs?status=canceled").json()["items"]
    queued = client.get("/v1/jobs?status=queued").json()["items"]
    assert [j["id"] for j in canceled] == [ids[1]]
    assert [j["id"] for j in queued] == [ids[2], ids[0]]


# -- progress and ETA -----------------------------------------------------------------------


def test_running_job_shows_progress_and_the_eta_its_worker_wrote(client) -> None:
    job_id = submit(client, {"frames": 8, "hold": 2}).json()["id"]  # 10 frames
    now = time.time()
    store = JobStore(worker_store(client).engine, clock=lambda: now - 10)
    assert store.claim(job_id, "w1", 60) is not None
    job = client.get(f"/v1/jobs/{job_id}").json()
    assert job["status"] == "running" and job["progress"]["eta_seconds"] is None  # no report
    # The worker has done 5 of 10 frames and expects to end in 12 s (service.eta's clock).
    store = JobStore(store.engine, clock=lambda: now)
    assert store.heartbeat(job_id, "w1", 60, frames_done=5, frames_total=10, eta_at=now + 12)
    job = client.get(f"/v1/jobs/{job_id}").json()
    assert job["status"] == "running" and job["attempts"] == 1
    assert job["progress"]["frames_done"] == 5 and job["progress"]["frames_total"] == 10
    # Counted down from the worker's end, however long since its last beat.
    assert 12 - (time.time() - now) - 0.01 <= job["progress"]["eta_seconds"] <= 12
    assert parse_time(job["started_at"]).timestamp() == pytest.approx(now - 10, abs=1e-3)
    # A beat with no new estimate keeps the last; past the expected end it is 0, not negative.
    assert store.heartbeat(job_id, "w1", 60, frames_done=6, frames_total=10)
    store = JobStore(store.engine, clock=lambda: now + 20)
    assert store.heartbeat(job_id, "w1", 60, frames_done=6, frames_total=10, eta_at=now - 1)
    assert client.get(f"/v1/jobs/{job_id}").json()["progress"]["eta_seconds"] == 0
    store.close()


def test_a_retried_job_has_no_eta_until_its_new_attempt_reports(client) -> None:
    job_id = submit(client, {"frames": 8, "hold": 2}).json()["id"]  # 10 frames
    now = time.time()
    # The first attempt's worker wrote an ETA, then died (its 5 s lease ran out).
    first = JobStore(worker_store(client).engine, clock=lambda: now - 100)
    assert first.claim(job_id, "w1", 5) is not None
    assert first.heartbeat(job_id, "w1", 5, frames_done=5, frames_total=10, eta_at=now + 50)
    second = JobStore(first.engine, clock=lambda: now - 10)
    assert second.claim(job_id, "w2", 60) is not None
    job = client.get(f"/v1/jobs/{job_id}").json()
    assert job["attempts"] == 2 and job["progress"]["eta_seconds"] is None
    second = JobStore(first.engine, clock=lambda: now)
    assert second.heartbeat(job_id, "w2", 60, frames_done=5, frames_total=10, eta_at=now + 8)
    assert 7 <= client.get(f"/v1/jobs/{job_id}").json()["progress"]["eta_seconds"] <= 8
    assert parse_time(job["started_at"]).timestamp() == pytest.approx(now - 100, abs=1e-3)
    first.close()
    second.close()


def test_failed_job_carries_its_error(client) -> None:
    job_id = submit(client).json()["id"]
    store = worker_store(client)
    store.claim(job_id, "w1", 60)
    store.fail(job_id, "w1", {"type": "invalid-image", "detail": "cannot decode"})
    job = client.get(f"/v1/jobs/{job_id}").json()
    assert job["status"] == "failed"
    assert job["error"] == {"type": "invalid-image", "detail": "cannot decode"}
    assert job["finished_at"] is not None and job["progress"]["eta_seconds"] is None
    store.close()


# -- cancel and delete ----------------------------------------------------------------------


def test_delete_cancels_a_queued_job_then_deletes_it(client) -> None:
    """A canceled job never runs again: its inputs go at once (issue 12: cancel removes the
    objects), its row stays canceled until the second DELETE."""
    job_id = submit(client).json()["id"]
    folder = JobFiles(client.settings.files_path, job_id).folder
    assert (folder / "inputs").is_dir()
    response = client.delete(f"/v1/jobs/{job_id}")
    assert response.status_code == 202
    assert response.json()["status"] == "canceled"
    assert client.get(f"/v1/jobs/{job_id}").json()["status"] == "canceled"
    assert not folder.exists()
    assert client.delete(f"/v1/jobs/{job_id}").status_code == 204
    assert not folder.exists()
    assert_problem(client.get(f"/v1/jobs/{job_id}"), 404, "not-found")


def test_delete_cancels_a_running_job_and_the_worker_loses_it(client) -> None:
    job_id = submit(client).json()["id"]
    store = worker_store(client)
    store.claim(job_id, "w1", 60)
    assert client.delete(f"/v1/jobs/{job_id}").json()["status"] == "canceled"
    assert not store.heartbeat(job_id, "w1", 60, frames_done=1)
    store.close()


def test_a_canceled_job_is_not_rendered(client) -> None:
    job_id = submit(client).json()["id"]
    client.delete(f"/v1/jobs/{job_id}")
    assert run_worker(client, job_id) == "skipped"
    assert client.get(f"/v1/jobs/{job_id}").json()["status"] == "canceled"


# -- events ---------------------------------------------------------------------------------


def test_events_of_a_finished_job_are_one_final_status(client) -> None:
    job_id = submit(client, {"frames": 3, "hold": 0}).json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    response = client.get(f"/v1/jobs/{job_id}/events")
    assert response.headers["content-type"].startswith("text/event-stream")
    events = [e for e in response.text.split("\n\n") if e.startswith("event:")]
    assert len(events) == 1
    assert events[0].startswith("event: status\n")
    data = json.loads(events[0].split("data: ", 1)[1])
    assert data["status"] == "succeeded" and data["output"]["frames"] == 3


@pytest.fixture
def live(tmp_path: Path) -> Iterator[tuple[str, JobStore]]:
    """The app under a real uvicorn (SSE needs a real stream), and a worker-side store."""
    settings = make_settings(tmp_path)
    with served_in_thread(settings) as port:
        store = JobStore.from_url(settings.resolved_database_url)
        try:
            yield f"http://127.0.0.1:{port}", store
        finally:
            store.close()


def _read_events(lines: Iterator[str]) -> Iterator[tuple[str, dict]]:
    name = None
    for line in lines:
        if line.startswith("event: "):
            name = line[len("event: ") :]
        elif line.startswith("data: ") and name is not None:
            yield name, json.loads(line[len("data: ") :])
            name = None


def test_events_stream_every_change_until_the_final_status(live) -> None:
    base, store = live
    with httpx.Client(base_url=base, timeout=20) as http:
        files = {"foreground": ("a.png", image_bytes(), "image/png")}
        job_id = http.post("/v1/jobs", files=files, data={"spec": '{"frames": 3}'}).json()["id"]
        steps = [
            lambda: store.claim(job_id, "w1", 60),
            lambda: store.heartbeat(job_id, "w1", 60, frames_done=1, frames_total=15),
            lambda: store.heartbeat(job_id, "w1", 60, frames_done=2, frames_total=15),
            lambda: store.succeed(job_id, "w1", _fake_output(), render_seconds=1.0),
        ]
        seen = []
        with http.stream("GET", f"/v1/jobs/{job_id}/events") as response:
            assert response.headers["content-type"].startswith("text/event-stream")
            for name, job in _read_events(response.iter_lines()):
                seen.append((name, job["status"], job["progress"]["frames_done"]))
                if steps:
                    # The next change happens only after this one was seen: none can be missed.
                    assert steps.pop(0)()
        # The stream ended by itself after the final status.
    assert seen == [
        ("status", "queued", 0),
        ("status", "running", 0),
        ("progress", "running", 1),
        ("progress", "running", 2),
        ("status", "succeeded", 15),
    ]


def test_idle_event_stream_sends_keep_alive_comments(live, monkeypatch) -> None:
    monkeypatch.setattr(sse, "KEEPALIVE_SECONDS", 0.3)
    base, store = live
    with httpx.Client(base_url=base, timeout=20) as http:
        files = {"foreground": ("a.png", image_bytes(), "image/png")}
        job_id = http.post("/v1/jobs", files=files).json()["id"]
        lines = []
        with http.stream("GET", f"/v1/jobs/{job_id}/events") as response:
            for line in response.iter_lines():
                lines.append(line)
                if line == ": keep-alive" and lines.count(line) == 2:
                    assert http.delete(f"/v1/jobs/{job_id}").status_code == 202
    assert lines[0] == "retry: 1000"
    assert lines.count(": keep-alive") == 2
    events = [line for line in lines if line.startswith("event: ")]
    assert events == ["event: status", "event: status"]  # queued, then canceled


def _fake_output() -> dict:
    return {
        "format": "mp4",
        "width": 32,
        "height": 24,
        "frames": 15,
        "fps": 24.0,
        "duration": 0.625,
        "bytes": 1,
        "video": "overture.mp4",
        "thumbnails": {"count": 15, "width": 32, "height": 24, "format": "jpeg"},
        "sprite": None,
    }


def test_events_stream_ends_when_the_job_is_canceled(live) -> None:
    base, store = live
    with httpx.Client(base_url=base, timeout=20) as http:
        files = {"foreground": ("a.png", image_bytes(), "image/png")}
        job_id = http.post("/v1/jobs", files=files).json()["id"]
        statuses = []
        with http.stream("GET", f"/v1/jobs/{job_id}/events") as response:
            for _, job in _read_events(response.iter_lines()):
                statuses.append(job["status"])
                if job["status"] == "queued":
                    assert http.delete(f"/v1/jobs/{job_id}").status_code == 202
    assert statuses == ["queued", "canceled"]


# -- health ---------------------------------------------------------------------------------


def test_healthz_and_readyz(client) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    assert client.get("/readyz").json() == {"status": "ready"}


def _metrics(client) -> dict[str, float]:
    response = client.get("/metrics")
    assert response.headers["content-type"].startswith("text/plain; version=0.0.4")
    samples = {}
    for line in response.text.splitlines():
        if line and not line.startswith("#"):
            name, value = line.rsplit(" ", 1)
            samples[name] = float(value)
    return samples


def test_metrics_count_jobs_render_time_and_queue_depth(client) -> None:
    ids = [submit(client, {"frames": 3, "hold": 0}).json()["id"] for _ in range(3)]
    client.delete(f"/v1/jobs/{ids[2]}")
    assert run_worker(client, ids[0]) == "succeeded"
    samples = _metrics(client)
    assert samples['overture_jobs{status="queued"}'] == 1
    assert samples['overture_jobs{status="succeeded"}'] == 1
    assert samples['overture_jobs{status="canceled"}'] == 1
    assert samples['overture_jobs{status="running"}'] == 0
    assert samples["overture_render_seconds_count"] == 1
    assert samples["overture_render_seconds_sum"] > 0
    assert samples["overture_queue_up"] == 1
    # All three were enqueued; the in-process worker ran one directly, not from the queue.
    assert samples["overture_queue_depth"] == 3


def test_metrics_give_the_autoscaler_queued_running_and_the_oldest_wait(client) -> None:
    """What KEDA or an HPA scales on, from the job table: queued and running jobs and how
    long the oldest queued one has waited since it was submitted (0 when none waits)."""
    from service.store import jobs

    ids = [submit(client, {"frames": 3, "hold": 0}).json()["id"] for _ in range(4)]
    store = worker_store(client)
    try:
        assert store.claim(ids[3], "w:1:a", 60) is not None
        # The oldest queued job was submitted two minutes ago (set in the row, as the API
        # would have written it then).
        with store.engine.begin() as conn:
            conn.execute(
                jobs.update().where(jobs.c.id == ids[1]).values(created_at=time.time() - 120)
            )
        samples = _metrics(client)
        assert samples["overture_jobs_queued"] == 3
        assert samples["overture_jobs_running"] == 1
        assert 120 <= samples["overture_oldest_queued_job_age_seconds"] < 180
        for job_id in ids[:3]:
            client.delete(f"/v1/jobs/{job_id}")
        samples = _metrics(client)
        assert samples["overture_jobs_queued"] == 0
        assert samples["overture_oldest_queued_job_age_seconds"] == 0
    finally:
        store.close()


def test_the_store_decides_whether_a_job_is_read_in_the_thread_pool(
    client, monkeypatch: pytest.MonkeyPatch
) -> None:
    from service.api import deps
    from service.store import create_db_engine

    job_id = submit(client).json()["id"]
    handed: list[object] = []

    async def run_in_threadpool(function, *args):
        handed.append(function)
        return function(*args)

    monkeypatch.setattr(deps, "run_in_threadpool", run_in_threadpool)
    assert client.get(f"/v1/jobs/{job_id}").status_code == 200
    assert handed == []  # SQLite: inline
    monkeypatch.setattr(JobStore, "reads_inline", False)
    assert client.get(f"/v1/jobs/{job_id}").status_code == 200
    assert len(handed) == 1
    monkeypatch.undo()
    networked = JobStore(create_db_engine("postgresql+psycopg://127.0.0.1:5432/test"))
    assert (client.app.state.store.reads_inline, networked.reads_inline) == (True, False)
