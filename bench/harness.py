"""What the service benchmarks share: a free port, a test picture, a real ``overture serve``
waited for until ready and stopped gracefully, and the API's timestamps as seconds.

The scripts run as ``python bench/<name>.py``, so this folder is on ``sys.path`` and they
import it as ``harness`` (a name no package of the project has).
"""

from __future__ import annotations

import datetime as dt
import io
import signal
import socket
import subprocess
import time
from pathlib import Path

import httpx
import numpy as np
from PIL import Image


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def png(width: int, height: int, seed: int) -> bytes:
    pixels = np.random.default_rng(seed).integers(0, 256, size=(height, width, 3), dtype=np.uint8)
    out = io.BytesIO()
    Image.fromarray(pixels).save(out, format="PNG")
    return out.getvalue()


def wait_ready(
    proc: subprocess.Popen[bytes], port: int, log: Path, *, timeout: float = 120.0
) -> subprocess.Popen[bytes]:
    """Wait until the service on ``port`` answers ``/readyz`` with 200; a process that exits
    or is not ready within ``timeout`` ends the benchmark with the tail of its ``log``."""
    deadline = time.monotonic() + timeout
    while True:
        try:
            if httpx.get(f"http://127.0.0.1:{port}/readyz", timeout=2).status_code == 200:
                return proc
        except httpx.HTTPError:
            pass
        if proc.poll() is not None:
            raise SystemExit(f"overture serve exited:\n{log.read_text()[-4000:]}")
        if time.monotonic() > deadline:
            proc.kill()
            raise SystemExit(
                f"overture serve was not ready in {timeout:g} s:\n{log.read_text()[-4000:]}"
            )
        time.sleep(0.1)  # polling interval of the readiness check


def stop_service(proc: subprocess.Popen[bytes]) -> None:
    """SIGTERM (the graceful shutdown), then a kill after a minute."""
    proc.send_signal(signal.SIGTERM)
    try:
        proc.wait(timeout=60)
    except subprocess.TimeoutExpired:
        proc.kill()


def iso_seconds(text: str) -> float:
    """An API timestamp (ISO 8601, ``Z`` or an offset) as Unix seconds."""
    return dt.datetime.fromisoformat(text.replace("Z", "+00:00")).timestamp()
