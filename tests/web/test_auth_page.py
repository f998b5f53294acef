"""The page with auth on: it asks for a key once, keeps it for the tab (or, remembered, in
local storage), sends it as a Bearer header, and plays the video, shows the thumbnails and
follows the event stream through the job's signed links (an element sends no header)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import httpx
import pytest
from playwright.sync_api import expect
from waiting import free_port, wait_for

from .test_browser import SHORT, choose_foreground, fill, open_advanced, render_button, wait_final

pytestmark = pytest.mark.browser
REPO = Path(__file__).resolve().parents[2]


@pytest.fixture
def guarded(tmp_path: Path) -> Iterator[tuple[str, str]]:
    """``overture serve`` with OVERTURE_AUTH=required and one key: (url, key)."""
    env = {k: v for k, v in os.environ.items() if not k.startswith("OVERTURE_")}
    env.update({"OVERTURE_DATA_DIR": str(tmp_path / "data"), "OVERTURE_WORKERS": "1"})
    env["OVERTURE_AUTH"] = "required"
    made = subprocess.run(
        [sys.executable, "-m", "service.cli", "keys", "create", "--name", "browser"],
        env=env,
        cwd=REPO,
        capture_output=True,
        check=True,
        timeout=60,
    )
    key = made.stdout.decode().strip().splitlines()[-2].removeprefix("key: ")
    port = free_port()
    log = (tmp_path / "serve.log").open("wb")
    process = subprocess.Popen(
        [sys.executable, "-m", "service.cli", "serve", "--port", str(port)],
        cwd=REPO,
        env=env,
        stdout=log,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    url = f"http://127.0.0.1:{port}"
    try:
        wait_for(lambda: httpx.get(f"{url}/healthz").status_code == 200, timeout=60)
        yield url, key
    finally:
        os.killpg(process.pid, signal.SIGTERM)
        process.wait(timeout=30)
        log.close()


def test_the_page_asks_for_a_key_once_and_plays_through_signed_links(
    browser, guarded, images
) -> None:
    url, key = guarded
    context = browser.new_context(base_url=url)
    try:
        page = context.new_page()
        page.set_default_timeout(20_000)
        authorized = []
        page.on(
            "request",
            lambda r: (
                authorized.append(r.url)
                if r.headers.get("authorization") == f"Bearer {key}"
                else None
            ),
        )
        page.goto("/")
        dialog = page.get_by_role("dialog", name="API key")
        expect(dialog, "the page does not ask for an API key").to_be_visible(timeout=SHORT)
        dialog.get_by_label("Key").fill(key)
        dialog.get_by_label("Remember on this device").check()
        dialog.get_by_role("button", name="Use this key").click()
        dialog.wait_for(state="detached")
        assert page.evaluate("() => localStorage.getItem('overture-api-key')") == key
        choose_foreground(page, images["picture"])
        fill(page, frames=3, hold=1)
        open_advanced(page)
        fill(page, thumbnail_width=48)
        render_button(page).click()
        assert wait_final(page) == "succeeded"
        page.wait_for_function("() => document.getElementById('result-video').readyState >= 1")
        src = page.locator("#result-video").evaluate("(v) => v.currentSrc")
        assert "signature=" in src and src.endswith("&inline=1")
        # The frame strip is drawn from the sprite sheet, through its signed link too.
        page.wait_for_function(
            "() => document.getElementById('thumb-strip').dataset.source === 'sprite'"
        )
        tile = page.get_by_role("option", name="Frame 1 of 4")
        assert "signature=" in tile.evaluate("(t) => t.style.backgroundImage")
        assert any(u.endswith("/v1/jobs") for u in authorized)  # the submit carried the key
        page.reload()
        # The recent jobs come through the API: the remembered key was used, no question.
        page.wait_for_function("() => document.getElementById('job-list').children.length > 0")
        assert page.get_by_role("dialog", name="API key").count() == 0
    finally:
        context.close()
