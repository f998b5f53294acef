"""``python -m service.cli worker`` restarted by SIGHUP, as huey's consumer does it: it
re-executes ``python .../service/cli/__main__.py`` (a file, not ``-m``), and must come back up."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest
from waiting import wait_for

REPO = Path(__file__).resolve().parents[2]


@pytest.mark.e2e
def test_sighup_restarts_a_worker_started_with_python_m(tmp_path: Path) -> None:
    log = tmp_path / "worker.log"
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env.update(PYTHONUNBUFFERED="1", OVERTURE_DATA_DIR=str(tmp_path / "data"), OVERTURE_WORKERS="1")
    with log.open("wb") as out:
        worker = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "worker"],
            cwd=REPO, env=env, stdin=subprocess.DEVNULL, stdout=out, stderr=subprocess.STDOUT,
        )  # fmt: skip
    try:
        ready = "ready (engine warmed up"
        wait_for(lambda: log.read_text().count(ready) == 1, timeout=60, what="the worker")
        worker.send_signal(signal.SIGHUP)
        # The same process (huey execs in place) comes back with a fresh worker process.
        wait_for(lambda: log.read_text().count(ready) == 2, timeout=60, what="the restart")
        text = log.read_text()
        assert "Consumer will restart" in text
        assert text.count("aot kernels") == 2, "workers run the ahead-of-time kernels"
        assert "Traceback" not in text, text
        assert worker.poll() is None
    finally:
        worker.send_signal(signal.SIGTERM)
        worker.wait(timeout=30)
