"""API keys across two real ``overture api`` processes sharing one job database: the first
key created with ``overture keys create`` turns ``auto`` auth on in both within 5 s, and a key
revoked with ``overture keys revoke`` stops working in both within 5 s."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from service_process import REPO, wait_for
from waiting import free_port

OVERTURE = [sys.executable, "-m", "service.cli"]
WITHIN = 5.0  # the bound for every API process


def _env(data_dir: Path) -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    return {**env, "PYTHONUNBUFFERED": "1", "OVERTURE_DATA_DIR": str(data_dir)}


def overture(data_dir: Path, *args: str) -> str:
    result = subprocess.run(
        [*OVERTURE, *args], env=_env(data_dir), cwd=REPO, capture_output=True, timeout=60
    )
    assert result.returncode == 0, result.stderr.decode(errors="replace")
    return result.stdout.decode()


@pytest.fixture
def two_apis(tmp_path: Path) -> Iterator[list[str]]:
    data_dir = tmp_path / "data"
    overture(data_dir, "migrate")
    procs, urls = [], []
    for index in range(2):
        port = free_port()
        log = (tmp_path / f"api-{index}.log").open("wb")
        procs.append(
            subprocess.Popen(
                [*OVERTURE, "api", "--port", str(port), "--no-migrate"],
                env=_env(data_dir),
                cwd=REPO,
                stdout=log,
                stderr=subprocess.STDOUT,
                start_new_session=True,
            )
        )
        urls.append(f"http://127.0.0.1:{port}")
    for url in urls:
        wait_for(
            lambda url=url: httpx.get(f"{url}/healthz", timeout=2).status_code == 200,
            timeout=60,
            what=f"{url} to start",
        )
    try:
        yield urls
    finally:
        for proc in procs:
            with contextlib.suppress(ProcessLookupError):
                os.killpg(proc.pid, signal.SIGTERM)
        for proc in procs:
            proc.wait(timeout=30)


def test_first_key_and_revocation_reach_every_api_process(two_apis, tmp_path: Path) -> None:
    data_dir = tmp_path / "data"
    for url in two_apis:
        assert httpx.get(f"{url}/v1/me").json() == {"auth": "off", "key": None}
    printed = overture(data_dir, "keys", "create", "--name", "pipeline").strip().splitlines()
    assert printed[-2].startswith("key: ov_") and printed[-1].startswith("webhook-secret: whsec_")
    key = printed[-2].removeprefix("key: ")
    headers = {"Authorization": f"Bearer {key}"}
    for url in two_apis:
        wait_for(
            lambda url=url: httpx.get(f"{url}/v1/jobs").status_code == 401,
            timeout=WITHIN,
            what=f"auth to turn on at {url}",
        )
        assert httpx.get(f"{url}/v1/jobs", headers=headers).status_code == 200
    listed = overture(data_dir, "keys", "list")
    assert "pipeline" in listed and key not in listed  # the key itself is never shown again
    key_id = printed[0].removeprefix("id: ")
    assert overture(data_dir, "keys", "revoke", key_id).strip() == f"revoked {key_id}"
    for url in two_apis:
        refused = wait_for(
            lambda url=url: (
                (r := httpx.get(f"{url}/v1/jobs", headers=headers)).status_code == 401 and r
            ),
            timeout=WITHIN,
            what=f"the revoked key to be refused at {url}",
        )
        assert refused.headers["www-authenticate"].startswith("Bearer")
        assert refused.json()["type"] == "https://overture.dev/problems/unauthorized"
