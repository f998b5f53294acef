"""``overture submit`` and ``overture jobs`` end to end: the real command against the real
service, with the exit statuses a pipeline checks (0 done, 2 refused, 1 failed)."""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
from PIL import Image
from service_process import wait_for

pytestmark = pytest.mark.e2e
REPO = Path(__file__).resolve().parents[2]


def overture(*args: str, server: str | None = None, **popen: Any) -> Any:
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    if server is not None:
        env["OVERTURE_SERVER"] = server
    command = [sys.executable, "-m", "service.cli", *args]
    if popen.pop("background", False):
        return subprocess.Popen(command, cwd=REPO, env=env, text=True, **popen)
    return subprocess.run(command, cwd=REPO, env=env, capture_output=True, text=True, timeout=120)


@pytest.fixture
def image(tmp_path: Path, png: Any) -> Path:
    path = tmp_path / "fg.png"
    path.write_bytes(png(40, 30, 70))
    return path


def test_submit_renders_a_sequence_on_the_service_and_writes_the_output(
    service: Any, image: Path, tmp_path: Path, png: Any
) -> None:
    second = tmp_path / "second.png"
    second.write_bytes(png(40, 30, 71))
    out, poster = tmp_path / "out.gif", tmp_path / "poster.jpg"
    done = overture(
        "submit", str(image), str(second), "--frames", "4", "--hold", "1",
        "--background-color", "red", "--poster", str(poster), "--server", service.url,
        "--thumbnails", str(tmp_path / "thumbs"), "-o", str(out),
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    # Two images: two overtures of 4 + 1 frames, the second over the first.
    assert done.stdout.startswith(f"wrote {out}: 10 frames, 40x30")
    with Image.open(out) as gif:
        assert (gif.n_frames, gif.size) == (10, (40, 30))
    with Image.open(poster) as still:
        assert (still.format, still.size) == ("JPEG", (40, 30))
    names = sorted(p.name for p in (tmp_path / "thumbs").iterdir())
    assert names == [f"{k:05d}.jpg" for k in range(10)] + ["sprite.jpg"]
    # Not a terminal: one line per status for the log.
    assert "succeeded" in done.stderr.splitlines()[-1]


def test_on_a_terminal_the_progress_bar_shows_the_services_eta(
    service: Any, tmp_path: Path
) -> None:
    big = tmp_path / "big.png"
    Image.new("RGB", (320, 240), "green").save(big)
    master, slave = os.openpty()
    command = overture(
        "submit", str(big), "--frames", "1500", "--hold", "0", "-o", str(tmp_path / "bar.mp4"),
        server=service.url, background=True, stdout=subprocess.PIPE, stderr=slave,
    )  # fmt: skip
    os.close(slave)
    seen = b""
    with contextlib.suppress(OSError):  # EIO once the command has exited
        while chunk := os.read(master, 4096):
            seen += chunk
    os.close(master)
    assert command.wait(timeout=60) == 0
    text = seen.decode()
    frames = re.findall(r"\] +(\d+)/1500 frames  running  ETA (\d+) s", text)
    assert frames, text
    assert text.rstrip().endswith("1500/1500 frames  succeeded")


def in_process(capsys: Any, *args: str) -> tuple[int, str, str]:
    """The same ``main`` as the installed command, in this process (no interpreter start)."""
    from service.cli import main

    status = main(list(args))
    out, err = capsys.readouterr()
    return status, out, err


def test_no_wait_then_the_jobs_commands(
    service: Any, image: Path, tmp_path: Path, capsys: Any, monkeypatch: Any
) -> None:
    queued = overture(
        "submit", str(image), "--frames", "3", "--crf", "30", "--preset", "ultrafast",
        "--no-wait", server=service.url,
    )  # fmt: skip
    assert queued.returncode == 0, queued.stderr
    job_id = queued.stdout.strip()
    assert len(job_id) == 32
    wait_for(lambda: service.job(job_id)["status"] == "succeeded", timeout=60)

    monkeypatch.setenv("OVERTURE_SERVER", service.url)
    status, out, _ = in_process(capsys, "jobs", "get", job_id)
    assert status == 0
    spec = json.loads(out)["spec"]
    assert (spec["frames"], spec["crf"], spec["preset"], spec["format"]) == (
        3,
        30,
        "ultrafast",
        "mp4",
    )
    status, out, _ = in_process(capsys, "jobs", "list", "--limit", "100", "--status", "succeeded")
    assert status == 0 and any(line.startswith(job_id) for line in out.splitlines())
    target = tmp_path / "again.mp4"
    assert in_process(capsys, "jobs", "download", job_id, "-o", str(target))[0] == 0
    assert target.stat().st_size == service.job(job_id)["output"]["bytes"]
    assert in_process(capsys, "jobs", "delete", job_id)[:2] == (0, f"deleted {job_id}\n")
    status, _, err = in_process(capsys, "jobs", "get", job_id)
    assert status == 2
    assert err.strip() == f"overture jobs get: error: no job {job_id!r}"
    running = service.submit(image.read_bytes(), {"frames": 1500, "hold": 0})
    status, out, _ = in_process(capsys, "jobs", "cancel", running["id"])
    assert status == 0 and out.split()[:2] == [running["id"], "canceled"]


def test_a_refused_request_prints_the_problems_detail_and_exits_2(
    service: Any, image: Path, tmp_path: Path, capsys: Any, monkeypatch: Any
) -> None:
    refused = overture(
        "submit", str(image), "--frames", "1", "-o", str(tmp_path / "x.mp4"), server=service.url
    )
    assert refused.returncode == 2
    assert refused.stderr.strip() == "overture submit: error: frames must be an integer >= 2, got 1"
    assert not (tmp_path / "x.mp4").exists()
    # Mistakes found before any request: the usage, then one line.
    for args, message in [
        (["-o", str(tmp_path / "x.mp4")], "no service given"),
        (["-o", str(tmp_path / "frames")], "a service writes one file"),
        (["--server", service.url], "-o/--output"),
    ]:
        monkeypatch.delenv("OVERTURE_SERVER", raising=False)
        status, _, err = in_process(capsys, "submit", str(image), *args)
        assert status == 2
        assert err.startswith("usage: overture submit")
        assert message in err.splitlines()[-1]


def test_a_failed_job_exits_1_with_its_error(
    limited_service: Any, image: Path, tmp_path: Path
) -> None:
    # One attempt only (OVERTURE_MAX_ATTEMPTS=1): a job whose worker dies fails worker-lost.
    big = tmp_path / "big.png"
    Image.new("RGB", (320, 240), "blue").save(big)
    command = overture(
        "submit", str(big), "--frames", "1500", "--hold", "0", "-o", str(tmp_path / "y.mp4"),
        server=limited_service.url, background=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:

        def rendering() -> str | None:
            jobs = limited_service.client.get("/v1/jobs?status=running").json()["items"]
            return jobs[0]["id"] if jobs and jobs[0]["progress"]["frames_done"] > 0 else None

        job_id = wait_for(rendering, timeout=60, what="the submitted job to render")
        owner = limited_service.store().get(job_id).lease_owner
        os.kill(int(owner.split(":")[1]), signal.SIGKILL)
        stdout, stderr = command.communicate(timeout=60)
    finally:
        if command.poll() is None:
            command.kill()
    assert command.returncode == 1, stderr
    assert stderr.splitlines()[-1] == (
        f"overture submit: error: job {job_id} failed: worker-lost: "
        + limited_service.job(job_id)["error"]["detail"]
    )
    assert not (tmp_path / "y.mp4").exists()


def test_ctrl_c_leaves_the_job_running_and_says_how_to_stop_it(
    limited_service: Any, tmp_path: Path
) -> None:
    big = tmp_path / "big.png"
    Image.new("RGB", (320, 240), "navy").save(big)
    command = overture(
        "submit", str(big), "--frames", "1500", "--hold", "0", "-o", str(tmp_path / "z.mp4"),
        server=limited_service.url, background=True,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    try:

        def running() -> str | None:
            jobs = limited_service.client.get("/v1/jobs?status=running").json()["items"]
            return jobs[0]["id"] if jobs else None

        job_id = wait_for(running, timeout=60, what="the submitted job to run")
        command.send_signal(signal.SIGINT)
        _, stderr = command.communicate(timeout=60)
    finally:
        if command.poll() is None:
            command.kill()
    assert command.returncode == 130
    assert stderr.splitlines()[-1] == (
        f"overture submit: interrupted; job {job_id} goes on "
        f"(overture jobs cancel {job_id} stops it)"
    )
    assert limited_service.job(job_id)["status"] in ("running", "succeeded")
    limited_service.client.delete(f"/v1/jobs/{job_id}")
