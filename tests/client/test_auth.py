"""The client against a service that asks for keys (``OVERTURE_AUTH=required``): every call
with a key, the 401 without one, another key's job not found, the per-key quota's 429
retried, and ``overture submit`` with ``--key`` / ``OVERTURE_API_KEY``."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from service_process import REPO, wait_for

from overture_client import (
    AsyncClient,
    AuthenticationError,
    Client,
    NotFoundError,
    RateLimitedError,
    RetryPolicy,
)

pytestmark = pytest.mark.e2e
SMALL = {"frames": 3, "hold": 1, "format": "gif", "thumbnail_width": 16}
LONG = {"frames": 1500, "hold": 0, "format": "mp4"}


def test_without_a_key_every_call_is_401_carrying_the_problem(auth_service: Any, png: Any) -> None:
    with Client(auth_service.url) as anonymous:
        for call in (
            lambda: anonymous.submit(png(16, 16), spec=SMALL),
            lambda: anonymous.get("0" * 32),
            lambda: list(anonymous.list()),
            lambda: anonymous.me(),
        ):
            with pytest.raises(AuthenticationError) as refused:
                call()
            assert (refused.value.status, refused.value.slug) == (401, "unauthorized")
    with (
        Client(auth_service.url, api_key="ov_not-a-key") as unknown,
        pytest.raises(AuthenticationError),
    ):
        unknown.get("0" * 32)


def test_every_call_with_a_key(auth_service: Any, new_key: Any, png: Any, tmp_path: Path) -> None:
    key, _ = new_key("every-call")
    with Client(auth_service.url, api_key=key) as client:
        me = client.me()
        assert me.auth == "on" and me.key is not None and me.key.name == "every-call"
        job = client.submit(png(48, 32, 80), spec={"frames": 4, "hold": 1, "format": "mp4"})
        assert job.wait(timeout=60).status == "succeeded"  # the event stream, with the key
        assert job.info.signed_links is not None and job.info.expires_at is not None
        assert job.download(tmp_path / "a.mp4").stat().st_size == job.output.bytes  # type: ignore[union-attr]
        assert len(job.thumbnails()) == 5
        assert job.sprite()[:3] == job.poster()[:3] == b"\xff\xd8\xff"
        assert job.vtt().startswith("WEBVTT")
        assert [j.id for j in client.list(limit=10)] == [job.id]  # this key's jobs only
        long = client.submit(png(160, 120, 81), spec=LONG)
        assert client.cancel(long.id).status == "canceled"
        client.delete(long.id)
        job.delete()
        with pytest.raises(NotFoundError):
            client.get(job.id)


def test_another_keys_job_is_not_found(auth_service: Any, new_key: Any, png: Any) -> None:
    alice, _ = new_key("alice")
    bob, _ = new_key("bob")
    with (
        Client(auth_service.url, api_key=alice) as mine,
        Client(auth_service.url, api_key=bob) as theirs,
    ):
        job = mine.submit(png(16, 16, 82), spec=SMALL)
        with pytest.raises(NotFoundError):
            theirs.get(job.id)
        with pytest.raises(NotFoundError):
            theirs.cancel(job.id)
        with pytest.raises(NotFoundError):
            theirs.delete(job.id)
        assert job.id not in {j.id for j in theirs.list()}
        assert mine.get(job.id).wait(timeout=60).status == "succeeded"


def test_the_per_key_quota_429_is_retried_after_its_retry_after(
    auth_service: Any, new_key: Any, png: Any
) -> None:
    key, _ = new_key("quota")
    causes: list[Any] = []
    with Client(auth_service.url, api_key=key) as client:
        active = [client.submit(png(160, 120, seed), spec=LONG) for seed in (83, 84)]

        def on_retry(attempt: int, delay: float, cause: Any) -> None:
            causes.append(cause)
            client.cancel(active[0].id)  # the quota (2 active jobs) has room again

        retrying = Client(auth_service.url, api_key=key, on_retry=on_retry)
        with retrying:
            third = retrying.submit(png(16, 16, 85), spec=SMALL)
        [refused] = causes
        assert refused.status_code == 429
        assert refused.json()["type"].endswith("/too-many-active-jobs")
        assert float(refused.headers["retry-after"]) > 0
        assert client.get(third.id).status in ("queued", "running", "succeeded")
        for job in [*active, third]:
            client.delete(job.id)


def test_the_async_client_with_a_key(auth_service: Any, new_key: Any, png: Any) -> None:
    import asyncio

    key, _ = new_key("async")

    async def run() -> str:
        async with AsyncClient(auth_service.url, api_key=key) as client:
            job = await client.submit(png(16, 16, 86), spec=SMALL)
            await job.wait(timeout=60)
            assert (await client.me()).key is not None
            return job.status

    assert asyncio.run(run()) == "succeeded"


def test_overture_submit_with_a_key_and_without(
    auth_service: Any, new_key: Any, png: Any, tmp_path: Path
) -> None:
    key, _ = new_key("command")
    image = tmp_path / "fg.png"
    image.write_bytes(png(24, 16, 87))
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env["OVERTURE_SERVER"] = auth_service.url
    command = [sys.executable, "-m", "service.cli", "submit", str(image), "--frames", "2"]

    def run(*extra: str, **more: str) -> Any:
        return subprocess.run(
            [*command, *extra], cwd=REPO, env={**env, **more}, capture_output=True, text=True
        )

    refused = run("-o", str(tmp_path / "none.gif"))
    assert refused.returncode == 2
    assert refused.stderr.startswith("overture submit: error: ") and "key" in refused.stderr
    assert len(refused.stderr.strip().splitlines()) == 1
    with_option = run("--key", key, "-o", str(tmp_path / "a.gif"))
    assert with_option.returncode == 0, with_option.stderr
    with_env = run("--no-wait", OVERTURE_API_KEY=key)
    assert with_env.returncode == 0, with_env.stderr
    job_id = with_env.stdout.strip()
    with Client(auth_service.url, api_key=key) as client:
        wait_for(lambda: client.get(job_id).status == "succeeded", timeout=60)


def test_the_request_rate_limit_is_a_429_carrying_its_limit(
    auth_service: Any, new_key: Any
) -> None:
    key, _ = new_key("rate")
    # Retry-After is the rest of the minute's window: this client does not wait for it.
    with Client(auth_service.url, api_key=key, retry=RetryPolicy(retries=0)) as client:
        answered = 0
        with pytest.raises(RateLimitedError) as limited:
            for _ in range(400):
                client.me()
                answered += 1
    assert answered >= 120
    assert (limited.value.slug, limited.value.limit, limited.value.limit_value) == (
        "rate-limited",
        "rate_limit_per_minute",
        120,
    )
    assert limited.value.retry_after is not None and 1 <= limited.value.retry_after <= 60
    # The retry policy would wait for it, up to its bound, with a jitter of at most 10 %.
    wait = RetryPolicy().delay(0, limited.value.retry_after)
    assert wait is not None and limited.value.retry_after <= wait <= 1.1 * limited.value.retry_after
