"""Fixtures of the browser tests: the real ``overture serve`` and Debian's chromium.

The service runs as a subprocess on a free loopback port with its data in a temporary folder;
the page is driven through Playwright's sync API with ``/usr/bin/chromium`` (no browser is ever
downloaded). ``OVERTURE_TEST_BASE_URL`` points the tests at a service already running instead.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
import urllib.error
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from waiting import free_port

CHROMIUM = Path("/usr/bin/chromium")
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--no-first-run",
]
REPO = Path(__file__).resolve().parents[2]
OUTPUT_DIR = REPO / "test-output" / "web"


def _healthy(url: str) -> bool:
    try:
        with urllib.request.urlopen(f"{url}/healthz", timeout=2) as response:
            return response.status == 200
    except (urllib.error.URLError, ConnectionError, TimeoutError):
        return False


@pytest.fixture(scope="session")
def server_url(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    """Base URL of a running ``overture serve`` (API and workers) with a fresh data folder."""
    given = os.environ.get("OVERTURE_TEST_BASE_URL")
    if given:
        yield given.rstrip("/")
        return
    data_dir = tmp_path_factory.mktemp("overture-data")
    port = free_port()
    url = f"http://127.0.0.1:{port}"
    env = {
        **os.environ,
        "OVERTURE_DATA_DIR": str(data_dir),
        "OVERTURE_HOST": "127.0.0.1",
        "OVERTURE_PORT": str(port),
        "OVERTURE_WORKERS": "1",  # the machine has two cores; one render at a time is plenty
    }
    log = (data_dir / "serve.log").open("wb")
    process = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not _healthy(url):
            if process.poll() is not None:
                pytest.fail(
                    f"overture serve exited with {process.returncode}:\n"
                    + (data_dir / "serve.log").read_text(errors="replace")[-4000:]
                )
            if time.monotonic() > deadline:
                pytest.fail("overture serve did not answer /healthz within 60 s")
            time.sleep(0.1)  # polling interval of the /healthz condition, not a synchronisation
        yield url
    finally:
        process.send_signal(signal.SIGTERM)
        try:
            process.wait(timeout=20)
        except subprocess.TimeoutExpired:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait()
        log.close()


@pytest.fixture(scope="session")
def browser() -> Iterator[object]:
    if not CHROMIUM.exists():
        pytest.skip("Debian's chromium is not installed (scripts/setup.sh test installs it)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as playwright:
        instance = playwright.chromium.launch(
            executable_path=str(CHROMIUM), headless=True, args=CHROMIUM_ARGS
        )
        yield instance
        instance.close()


class PageErrors(list):
    """Uncaught exceptions and console errors of the page, checked after each test."""


@pytest.fixture
def page_errors() -> PageErrors:
    return PageErrors()


@pytest.fixture
def make_page(browser, server_url: str, page_errors: PageErrors):
    """Open the front end in a fresh browser context of a given viewport size."""
    contexts = []

    def open_page(width: int = 1280, height: int = 900):
        context = browser.new_context(
            base_url=server_url, viewport={"width": width, "height": height}
        )
        contexts.append(context)
        page = context.new_page()
        page.set_default_timeout(15_000)
        page.on("pageerror", lambda exc: page_errors.append(f"uncaught: {exc}"))
        page.on("console", lambda msg: _console(msg, page_errors))
        page.goto("/")
        # Ready once the script has drawn the preview once (the old page, f622176, marks no frames).
        page.wait_for_function(
            "() => document.getElementById('preview-canvas')?.dataset.source !== undefined"
        )
        return page

    yield open_page
    for context in contexts:
        context.close()
    assert not page_errors, "the page reported errors:\n" + "\n".join(page_errors)


def _console(message, errors: PageErrors) -> None:
    # The browser logs every 4xx answer as a console error; the tests that provoke one (a bad
    # file) check the page's handling of it themselves.
    if message.type == "error" and not message.text.startswith("Failed to load resource"):
        errors.append(f"console: {message.text}")


@pytest.fixture
def page(make_page):
    return make_page()


def _pattern(width: int, height: int, seed: int, floor: int = 0) -> np.ndarray:
    """A picture whose every column and row differs, so any misplaced pixel shows."""
    m, n = np.mgrid[0:height, 0:width]
    rng = np.random.default_rng(seed)
    noise = rng.integers(1, 256, (height, width))
    image = np.stack([(n * 255) // (width - 1), (m * 255) // (height - 1), noise], axis=-1)
    return np.maximum(image, floor).astype(np.uint8)


@pytest.fixture(scope="session")
def images(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Input files: two 96x64 RGB PNGs, a 192x128 picture (also as chelsea.png), a 4000x2100
    one (huge.png), an HTML page named bad.png."""
    folder = tmp_path_factory.mktemp("web-images")
    paths = {
        "foreground": folder / "foreground.png",
        "background": folder / "background.png",
        "bad": folder / "bad.png",
    }
    Image.fromarray(_pattern(96, 64, seed=1)).save(paths["foreground"])
    # The foreground has zero channels (row 0, column 0), where paper-xor shows the background;
    # the background has none.
    Image.fromarray(_pattern(96, 64, seed=2, floor=1)[::-1, ::-1].copy()).save(paths["background"])
    paths["bad"].write_text("<!doctype html><html><body>not an image</body></html>\n")
    paths["picture"] = folder / "picture.png"
    _picture(192, 128).save(paths["picture"])
    paths["chelsea"] = folder / "chelsea.png"  # a name the download is named after
    _picture(192, 128).save(paths["chelsea"])
    # Over the default max_output_pixels (8294400) by itself: the service refuses it.
    paths["huge"] = folder / "huge.png"
    Image.new("RGB", (4000, 2100), (40, 90, 160)).save(paths["huge"])
    return paths


def _picture(width: int, height: int) -> Image.Image:
    """A small landscape (sky, sun, hills), kinder to the README's screenshot than noise."""
    m, n = np.mgrid[0:height, 0:width]
    sky = np.stack([70 + 120 * m / height, 140 + 90 * m / height, 235 + 0 * m], axis=-1)
    hills = m > height * (0.62 + 0.12 * np.sin(n / width * 2 * np.pi * 1.3))
    image = np.where(hills[..., None], np.array([60, 140, 70]), sky)
    sun = (m - height * 0.3) ** 2 + (n - width * 0.75) ** 2 < (height * 0.14) ** 2
    image = np.where(sun[..., None], np.array([250, 200, 60]), image)
    return Image.fromarray(image.astype(np.uint8))
