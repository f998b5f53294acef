"""The page in a real browser against ``overture serve`` whose outputs are objects in a bucket
(moto's S3 server): the video, thumbnails and sprite load through the API's 307 to presigned
URLs of another origin (which the page's Content-Security-Policy allows, and only that one),
the WebVTT comes by its signed link from the API, and the download is named after the
foreground. (``OVERTURE_S3_PROXY=true``, where the page is served like local files, is tested at
the API: tests/service/test_api_s3.py; here a browser would show nothing new for its time.)
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import uuid
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import pytest
from s3server import AWS_ENV, AWS_NAMES
from waiting import free_port, wait_for

from .conftest import REPO, PageErrors, _console, _healthy
from .test_browser import choose_foreground, fill, open_advanced, render_button, wait_final

pytestmark = pytest.mark.browser


@pytest.fixture(scope="module")
def s3_service(
    tmp_path_factory: pytest.TempPathFactory, s3_server: Any
) -> Iterator[Callable[[bool], str]]:
    """``s3_service(proxy)``: the base URL of an ``overture serve`` on a bucket of its own
    (started once per mode and module)."""
    started: dict[bool, str] = {}
    processes: list[subprocess.Popen[bytes]] = []

    def start(proxy: bool) -> str:
        if proxy in started:
            return started[proxy]
        data_dir = tmp_path_factory.mktemp("overture-s3")
        bucket = f"overture-web-{uuid.uuid4().hex[:12]}"
        client = s3_server.client()
        client.create_bucket(Bucket=bucket)
        client.put_bucket_cors(
            Bucket=bucket,
            CORSConfiguration={
                "CORSRules": [{"AllowedMethods": ["GET", "HEAD"], "AllowedOrigins": ["*"]}]
            },
        )
        port = free_port()
        env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
        env = {k: v for k, v in env.items() if k not in AWS_NAMES}
        env.update(
            AWS_ENV,
            OVERTURE_DATA_DIR=str(data_dir),
            OVERTURE_WORKERS="1",
            OVERTURE_STORAGE_URL=f"s3://{bucket}/jobs",
            OVERTURE_S3_ENDPOINT_URL=s3_server.endpoint,
            OVERTURE_S3_PROXY="true" if proxy else "false",
        )
        log = (data_dir / "serve.log").open("wb")
        process = subprocess.Popen(
            [sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
            cwd=REPO,
            env=env,
            stdout=log,
            stderr=subprocess.STDOUT,
            start_new_session=True,
        )
        log.close()
        processes.append(process)
        url = f"http://127.0.0.1:{port}"

        def up() -> bool:
            assert process.poll() is None, (data_dir / "serve.log").read_text()[-4000:]
            return _healthy(url)

        wait_for(up, timeout=60, interval=0.1, what="overture serve on a bucket")
        started[proxy] = url
        return url

    yield start
    for process in processes:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()


def test_a_finished_overture_plays_scrubs_and_downloads_from_the_bucket(
    browser: Any, s3_service: Callable[[bool], str], s3_server: Any, images: Any
) -> None:
    base = s3_service(False)
    context = browser.new_context(base_url=base, viewport={"width": 1280, "height": 900})
    errors = PageErrors()
    try:
        page = context.new_page()
        page.set_default_timeout(15_000)
        page.on("pageerror", lambda exc: errors.append(f"uncaught: {exc}"))
        # A CSP refusal is a console error: none may appear.
        page.on("console", lambda msg: _console(msg, errors))
        answers: list[tuple[str, int]] = []
        page.on("response", lambda r: answers.append((r.url, r.status)))
        page.goto("/")
        choose_foreground(page, images["picture"])
        open_advanced(page)
        fill(page, frames=4, hold=2, fps=12, thumbnail_width=80)
        render_button(page).click()
        assert wait_final(page) == "succeeded"

        page.wait_for_function("() => document.getElementById('result-video').readyState >= 1")
        meta = page.locator("#result-video").evaluate(
            "(v) => ({w: v.videoWidth, h: v.videoHeight, d: v.duration})"
        )
        assert (meta["w"], meta["h"]) == (192, 128)
        # The frame strip is drawn from the sprite sheet, fetched from the bucket.
        page.wait_for_function(
            "() => document.getElementById('thumb-strip').dataset.source === 'sprite'"
        )
        track = page.locator("#scrub-track")
        box = track.bounding_box()
        track.hover(position={"x": box["width"] * 0.7, "y": box["height"] / 2})
        page.locator("#scrub-tip").wait_for(state="visible")
        tile = page.locator("#scrub-tile").evaluate("(t) => t.style.backgroundImage")
        assert "sprite.jpg" in tile
        with page.expect_download() as download:
            page.get_by_role("link", name="Download").click()
        assert download.value.suggested_filename == f"{images['picture'].stem}-overture.mp4"
        assert Path(download.value.path()).stat().st_size > 0

        from_storage = [(u, s) for u, s in answers if u.startswith(s3_server.endpoint)]
        redirects = [u for u, s in answers if s == 307 and u.startswith(base)]
        # The media came from the bucket, through the API's redirects.
        assert any("/video" in u for u in redirects), redirects
        assert any("overture.mp4" in u and s in (200, 206) for u, s in from_storage)
        # The page asks for the WebVTT by its signed link, which the API writes itself (its
        # cues name the sheet's signed link of that moment), and draws the strip from it.
        assert any("/thumbnails.vtt" in u and s == 200 for u, s in answers if u.startswith(base))
        assert any("sprite.jpg" in u for u, _ in from_storage)
        assert not errors, "the page reported errors:\n" + "\n".join(errors)
    finally:
        context.close()
