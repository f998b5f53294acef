"""Fixtures of the client's tests: the REAL ``overture serve`` (one for the whole folder, and
one with tight limits), a fault proxy in front of it, and small images.

``service``
    A :class:`ServiceProcess` (auth off, one worker, the short lease settings), started once
    for every test of ``tests/client``; tests only add jobs to it and never count what others
    left, except through the jobs they made.
``limited_service``
    The same with ``OVERTURE_MAX_QUEUED_JOBS=1`` (a second queued job gets the service's own
    429 ``queue-full``) and ``OVERTURE_MAX_ATTEMPTS=1`` (a job whose worker is killed fails
    ``worker-lost`` at once).
``auth_service``
    The same with ``OVERTURE_AUTH=required`` (every request needs a key), at most 2 active
    jobs and 120 requests a minute per key, and webhooks allowed to loopback receivers.
``new_key(name)``
    A key made with ``overture keys create`` on ``auth_service``: ``(key, webhook secret)``.
``proxy``
    A :class:`FaultProxy` in front of ``service`` (closed at teardown).
``png``
    ``png(width, height, seed=0)``: PNG bytes of noise with a red band (noise, so that an mp4
    of it is large enough to cut in the middle).
"""

from __future__ import annotations

import io
import subprocess
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np
import pytest
from fault_proxy import FaultProxy
from PIL import Image
from service_process import FAST_RECOVERY, OVERTURE, REPO, ServiceProcess


def _start(root: Path, env: dict[str, str]) -> ServiceProcess:
    (root / "logs").mkdir(parents=True)
    return ServiceProcess(root / "data", {**FAST_RECOVERY, **env}, root / "logs")


@pytest.fixture(scope="session")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceProcess]:
    process = _start(tmp_path_factory.mktemp("client-service"), {})
    try:
        yield process.start()
    finally:
        process.close()


@pytest.fixture(scope="session")
def limited_service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceProcess]:
    env = {"OVERTURE_MAX_QUEUED_JOBS": "1", "OVERTURE_MAX_ATTEMPTS": "1"}
    process = _start(tmp_path_factory.mktemp("client-limited"), env)
    try:
        yield process.start()
    finally:
        process.close()


@pytest.fixture(scope="session")
def auth_service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[ServiceProcess]:
    env = {
        "OVERTURE_AUTH": "required",
        "OVERTURE_MAX_ACTIVE_JOBS_PER_KEY": "2",
        "OVERTURE_RATE_LIMIT_PER_MINUTE": "120",
        "OVERTURE_WEBHOOK_ALLOW_PRIVATE": "true",
        "OVERTURE_WEBHOOK_RETRY_SECONDS": "0.5",
    }
    process = _start(tmp_path_factory.mktemp("client-auth"), env)
    try:
        yield process.start()
    finally:
        process.close()


@pytest.fixture
def new_key(auth_service: ServiceProcess) -> Callable[[str], tuple[str, str]]:
    def create(name: str) -> tuple[str, str]:
        done = subprocess.run(
            [*OVERTURE, "keys", "create", "--name", name],
            cwd=REPO,
            env=auth_service.env,
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert done.returncode == 0, done.stderr
        key_line, secret_line = done.stdout.splitlines()[-2:]
        assert key_line.startswith("key: ov_") and secret_line.startswith("webhook-secret: whsec_")
        return key_line.split(": ", 1)[1], secret_line.split(": ", 1)[1]

    return create


@pytest.fixture
def proxy(service: ServiceProcess) -> Iterator[FaultProxy]:
    fault_proxy = FaultProxy(service.port)
    yield fault_proxy
    fault_proxy.close()


def png_bytes(width: int, height: int, seed: int = 0) -> bytes:
    pixels = np.random.default_rng(seed).integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    pixels[:, : width // 4] = (250, 20, 20)
    buffer = io.BytesIO()
    Image.fromarray(pixels).save(buffer, format="PNG")
    return buffer.getvalue()


@pytest.fixture
def png() -> Callable[..., bytes]:
    return png_bytes
