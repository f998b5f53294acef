"""Helpers of the in-process API tests: an app on a temporary data folder, real images.

Test modules import what they use (``from api_helpers import ...``); the fixtures built on
these (``client``, ``client_with``) are in ``conftest.py``.
"""

from __future__ import annotations

import io
import json
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np
import uvicorn
from fastapi.testclient import TestClient
from PIL import Image
from waiting import wait_for

from service.api.app import create_app
from service.settings import Settings
from service.worker import JobRunner

PROBLEM = "application/problem+json"
PROBLEMS = "https://overture.dev/problems/"
# Where the in-process clients send their requests (the Host the app sees).
BASE_URL = "http://localhost"


def image_bytes(
    width: int = 32, height: int = 24, format: str = "PNG", *, seed: int = 0, mode: str = "RGB"
) -> bytes:
    """A real image, noise so that it compresses like a photo, encoded by Pillow."""
    rng = np.random.default_rng(seed)
    channels = {"RGB": 3, "RGBA": 4, "L": 1}[mode]
    pixels = rng.integers(0, 256, size=(height, width, channels), dtype=np.uint8)
    image = Image.fromarray(pixels.squeeze(axis=2) if channels == 1 else pixels, mode=mode)
    buffer = io.BytesIO()
    image.save(buffer, format=format)
    return buffer.getvalue()


@contextmanager
def served_in_thread(settings: Settings) -> Iterator[int]:
    """The app under a real uvicorn on a free loopback port, in a thread; yields the port."""
    config = uvicorn.Config(create_app(settings), host="127.0.0.1", port=0, log_level="warning")
    server = uvicorn.Server(config)
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    try:
        wait_for(lambda: server.started, timeout=20, interval=0.01, what="uvicorn to start")
        yield server.servers[0].sockets[0].getsockname()[1]
    finally:
        server.should_exit = True
        thread.join(timeout=10)


def make_settings(tmp_path: Path, **overrides: Any) -> Settings:
    return Settings(data_dir=tmp_path / "data", **overrides)


@contextmanager
def api_client(settings: Settings) -> Iterator[TestClient]:
    """A client of ``create_app(settings)`` with its lifespan running (store and queue open)."""
    # A loopback Host (TestClient's default is "testserver"): the app's guards accept only the
    # loopback names when Settings.host is a loopback address, as it is by default.
    with TestClient(
        create_app(settings), base_url=BASE_URL, raise_server_exceptions=False
    ) as client:
        client.settings = settings  # type: ignore[attr-defined]
        yield client


def submit(
    client: TestClient,
    spec: dict[str, Any] | str | None = None,
    *,
    foreground: bytes | None = None,
    background: bytes | None = None,
    filename: str = "foreground.png",
    headers: dict[str, str] | None = None,
) -> Any:
    """POST /v1/jobs with the given parts (a small PNG foreground by default)."""
    files: dict[str, Any] = {
        "foreground": (filename, image_bytes() if foreground is None else foreground, "image/png")
    }
    if background is not None:
        files["background"] = ("background.png", background, "image/png")
    data = {}
    if spec is not None:
        data["spec"] = spec if isinstance(spec, str) else json.dumps(spec)
    return client.post("/v1/jobs", files=files, data=data, headers=headers or {})


def run_worker(client: TestClient, job_id: str) -> str:
    """Run the real worker function on one job, in this process."""
    runner = JobRunner(client.settings)  # type: ignore[attr-defined]
    try:
        return runner.run(job_id)
    finally:
        runner.store.close()


def assert_problem(response: Any, status: int, slug: str) -> dict[str, Any]:
    assert response.status_code == status, response.text
    assert response.headers["content-type"].startswith(PROBLEM), response.headers
    body = response.json()
    assert body["type"] == PROBLEMS + slug, body
    assert body["status"] == status
    assert body["title"] and body["detail"]
    return body
