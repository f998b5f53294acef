"""Retention: a job's files are kept ``retention_seconds`` after it finishes (the spec may ask
less than OVERTURE_RETENTION_SECONDS, never more); then its outputs answer 410 ``expired``,
the sweeper deletes its files, and its row stays for ``expired_row_seconds``."""

from __future__ import annotations

from datetime import datetime

from api_helpers import assert_problem, image_bytes, run_worker, submit
from waiting import wait_for

from service.files import JobFiles
from service.store import JobStore
from service.sweeper import expire_jobs

OUTPUTS = ("video", "thumbnails", "thumbnails/0", "sprite.jpg", "thumbnails.vtt")


def test_a_short_retention_answers_410_and_its_files_are_gone(client) -> None:
    job_id = submit(client, {"frames": 3, "retention_seconds": 1}, foreground=image_bytes()).json()[
        "id"
    ]
    assert client.get(f"/v1/jobs/{job_id}").json()["expires_at"] is None  # until it finishes
    assert run_worker(client, job_id) == "succeeded"
    job = client.get(f"/v1/jobs/{job_id}").json()
    finished = datetime.fromisoformat(job["finished_at"])
    expires = datetime.fromisoformat(job["expires_at"])
    assert abs((expires - finished).total_seconds() - 1) < 0.01
    assert client.get(f"/v1/jobs/{job_id}/video").status_code == 200
    # Past expires_at the outputs are 410 at once, before any sweeper ran.
    wait_for(
        lambda: client.get(f"/v1/jobs/{job_id}/video").status_code == 410,
        timeout=10,
        what="the video to expire",
    )
    folder = JobFiles(client.settings.files_path, job_id).folder
    assert folder.exists()
    store = JobStore.from_url(client.settings.resolved_database_url)
    assert expire_jobs(store, client.settings) == [job_id]
    assert not folder.exists()  # inputs, video and thumbnails
    for output in OUTPUTS:
        assert_problem(client.get(f"/v1/jobs/{job_id}/{output}"), 410, "expired")
    kept = client.get(f"/v1/jobs/{job_id}")
    assert kept.status_code == 200 and kept.json()["status"] == "succeeded"
    assert kept.json()["signed_links"]["video"] is None
    assert expire_jobs(store, client.settings) == []  # once
    # The row goes after expired_row_seconds.
    short = client.settings.model_copy(update={"expired_row_seconds": 1e-6})
    wait_for(lambda: store.purge_expired(short.expired_row_seconds) == 1, timeout=5)
    assert_problem(client.get(f"/v1/jobs/{job_id}"), 404, "not-found")


def test_a_job_may_ask_less_retention_never_more(client_with) -> None:
    client = client_with(retention_seconds=100)
    longer = submit(client, {"retention_seconds": 10**9}).json()
    shorter = submit(client, {"retention_seconds": 5}).json()
    store = JobStore.from_url(client.settings.resolved_database_url)
    assert store.get(longer["id"]).retention_seconds == 100
    assert store.get(shorter["id"]).retention_seconds == 5
    assert client.delete(f"/v1/jobs/{shorter['id']}").status_code == 202  # canceled: final
    canceled = client.get(f"/v1/jobs/{shorter['id']}").json()
    gap = datetime.fromisoformat(canceled["expires_at"]) - datetime.fromisoformat(
        canceled["finished_at"]
    )
    assert abs(gap.total_seconds() - 5) < 0.01
    bad = assert_problem(submit(client, {"retention_seconds": 0}), 422, "validation-error")
    assert bad["field"] == "retention_seconds"
