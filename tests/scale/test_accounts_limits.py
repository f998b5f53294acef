"""The request rate and the active-jobs quota of an API key, held across two real API
processes under concurrency: counted in Redis (the queue is Redis: the ``limits`` library) or
in the PostgreSQL job table (the queue is PostgreSQL), never in one process's memory."""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import httpx
import pytest
from waiting import wait_for

from service.keys import KeyStore
from service.store import create_db_engine

from .conftest import SMALL_SPEC, Cluster, png_bytes

pytestmark = pytest.mark.scale

RATE = 40  # requests per minute and key
ACTIVE = 3  # queued + running jobs per key
PROBLEMS = "https://overture.dev/problems/"


def _keys(cluster: Cluster) -> KeyStore:
    return KeyStore(create_db_engine(cluster.env["OVERTURE_DATABASE_URL"]))


def _bearer(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def test_rate_and_quota_hold_across_two_api_processes(make_cluster, scaled_env) -> None:
    cluster = make_cluster(
        **scaled_env,
        OVERTURE_AUTH="required",
        OVERTURE_RATE_LIMIT_PER_MINUTE=str(RATE),
        OVERTURE_MAX_ACTIVE_JOBS_PER_KEY=str(ACTIVE),
    )
    cluster.migrate()
    apis = [cluster.api("api-1"), cluster.api("api-2")]  # no workers: jobs stay queued
    keys = _keys(cluster)
    reader, submitter, bystander = (keys.create(name).key for name in ("r", "s", "b"))
    if "postgresql" in cluster.env["OVERTURE_QUEUE_URL"]:
        # The database's windows are whole minutes: start well inside one.
        wait_for(lambda: time.time() % 60 < 52, timeout=10, what="room left in the minute")

    # Rate: 1.5 times the limit at once, alternating between the two API processes.
    with ThreadPoolExecutor(8) as pool:
        answers = list(
            pool.map(
                lambda i: httpx.get(
                    f"{apis[i % 2].url}/v1/me", headers=_bearer(reader), timeout=30
                ),
                range(RATE * 3 // 2),
            )
        )
    statuses = [a.status_code for a in answers]
    assert statuses.count(200) == RATE and statuses.count(429) == RATE // 2, statuses
    for answer in answers:
        assert answer.headers["ratelimit-policy"] == f'"default";q={RATE};w=60'
        remaining = int(answer.headers["ratelimit"].split("r=")[1].split(";")[0])
        assert 0 <= remaining < RATE
        if answer.status_code == 429:
            assert answer.json()["type"] == PROBLEMS + "rate-limited"
            assert 1 <= int(answer.headers["retry-after"]) <= 60
    # Another key has its own budget.
    assert httpx.get(f"{apis[0].url}/v1/me", headers=_bearer(bystander)).status_code == 200

    # Quota: ten submits at once of one key, over both processes: exactly ACTIVE admitted.
    def post(i: int) -> httpx.Response:
        return httpx.post(
            f"{apis[i % 2].url}/v1/jobs",
            headers=_bearer(submitter),
            files={"foreground": ("fg.png", png_bytes(24, 16, seed=i), "image/png")},
            data={"spec": '{"frames": 4, "hold": 1, "fps": 12, "format": "gif"}'},
            timeout=60,
        )

    with ThreadPoolExecutor(10) as pool:
        submitted = list(pool.map(post, range(10)))
    codes = [r.status_code for r in submitted]
    assert codes.count(202) == ACTIVE and codes.count(429) == 10 - ACTIVE, codes
    refused = next(r for r in submitted if r.status_code == 429)
    assert refused.json()["type"] == PROBLEMS + "too-many-active-jobs"
    assert refused.json()["limit"] == "max_active_jobs_per_key"
    assert "retry-after" in refused.headers
    # Other keys are not held up by it; a canceled job frees a place.
    other = httpx.post(
        f"{apis[1].url}/v1/jobs",
        headers=_bearer(bystander),
        files={"foreground": ("fg.png", png_bytes(24, 16), "image/png")},
        data={"spec": str(SMALL_SPEC).replace("'", '"')},
        timeout=60,
    )
    assert other.status_code == 202, other.text
    first = next(r for r in submitted if r.status_code == 202).json()["id"]
    canceled = httpx.delete(f"{apis[0].url}/v1/jobs/{first}", headers=_bearer(submitter))
    assert canceled.status_code == 202
    assert post(99).status_code == 202
    assert post(100).status_code == 429
