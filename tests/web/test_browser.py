"""The front end in a real browser (Debian's chromium) against the real ``overture serve``.

What a person does on the page (issue 14): drop, paste or choose an image, judge the live
preview of the whole overture, pick a preset card, render, trust the progress (through an
outage: the service process is really stopped and started again), play the result, browse its
frames, download it, edit its settings again, and keep a library; with the keyboard alone, on
a phone, in the dark theme; axe-core finds no serious or critical violation in each state.
One service and one browser serve every test but the outage's (which needs its own process).
"""

from __future__ import annotations

import base64
import json
import os
import re
import shutil
import time
from pathlib import Path

import numpy as np
import pytest
from axe_playwright_python.sync_playwright import Axe
from PIL import Image
from service_process import FAST_RECOVERY, REPO, ServiceProcess

from engine.frames import render_frame
from engine.schedule import skew_angles
from engine.spec import OvertureSpec

pytestmark = pytest.mark.browser

FINAL = {"succeeded", "failed", "canceled"}
OUTPUT_DIR = REPO / "test-output" / "web"


# An independent reference of the preview, from the paper's equations (docs/design.md).


def source_index(p: np.ndarray, shift: np.ndarray) -> np.ndarray:
    """round_half_away_from_zero(p - shift), the real number, not its float64 rounding:
    shift = K + F with K = floor(shift) and F = shift - K exact, so p - shift = (p - K) - F."""
    k = np.floor(shift)
    f = shift - k
    j = p - k
    return np.where(f < 0.5, j, np.where(f > 0.5, j - 1, np.where(j >= 1, j, j - 1)))


def reference_skew(image: np.ndarray, phi: float, axis: str, edge: str, sign: int):
    """Nearest-neighbour skew by inverse mapping: vertical m = m' - s (n - n0) tan(phi),
    horizontal n = n' - s (m - m0) tan(phi). Returns the pixels and the 0/1 coverage."""
    rows, cols = image.shape[:2]
    t = np.tan(np.deg2rad(phi))
    mp, npr = np.mgrid[0:rows, 0:cols]
    if axis == "vertical":
        n0 = 0 if edge == "left" else cols - 1
        m = source_index(mp, (sign * (npr - n0)).astype(np.float64) * t)
        inside = (m >= 0) & (m < rows)
        src_m, src_n = np.where(inside, m, 0).astype(int), npr
    else:
        m0 = 0 if edge == "top" else rows - 1
        n = source_index(npr, (sign * (mp - m0)).astype(np.float64) * t)
        inside = (n >= 0) & (n < cols)
        src_m, src_n = mp, np.where(inside, n, 0).astype(int)
    pixels = np.where(inside[..., None], image[src_m, src_n], 0).astype(np.uint8)
    return pixels, inside


def reference_frame(fg, phi, axis, edge, sign, *, color=None, background=None, composite="mask"):
    """The frame over a colour (fill where uncovered) or over an image (mask or the paper's
    r2 (x) xor(r2, r1) + r1, xor of non-zero values, uint8 saturation)."""
    r1, inside = reference_skew(fg, phi, axis, edge, sign)
    if background is None:
        return np.where(inside[..., None], r1, np.array(color, np.uint8))
    if composite == "mask":
        return np.where(inside[..., None], r1, background)
    r2 = background.astype(np.int32)
    xor = (r2 != 0) != (r1 != 0)
    return np.minimum(r2 * xor + r1, 255).astype(np.uint8)


def preview_settled(page) -> None:
    """Wait until the preview shows the current inputs (no decode or redraw outstanding)."""
    page.wait_for_function(
        "() => document.getElementById('preview-canvas').dataset.pending === '0'"
    )


def canvas_pixels(page) -> np.ndarray:
    preview_settled(page)
    data = page.evaluate(
        """() => {
            const c = document.getElementById('preview-canvas');
            const d = c.getContext('2d').getImageData(0, 0, c.width, c.height);
            return {w: c.width, h: c.height, px: Array.from(d.data)};
        }"""
    )
    return np.array(data["px"], np.uint8).reshape(data["h"], data["w"], 4)


def show_frame(page, k: int) -> None:
    """Pause the preview on frame k (its scrubber, as a person drags it)."""
    preview_settled(page)
    page.get_by_label("Preview frame").fill(str(k))
    page.wait_for_function(
        f"() => document.getElementById('preview-canvas').dataset.frame === '{k}'"
    )


def choose_foreground(page, path: Path) -> None:
    page.locator("#f-foreground").set_input_files(path)
    page.wait_for_function(
        "() => document.getElementById('preview-canvas').dataset.source === 'foreground'"
    )


def drop_file(page, selector: str, path: Path) -> None:
    """Drag and drop a file onto an element (a DataTransfer holding a File, as the OS gives)."""
    page.evaluate(
        """([selector, b64, name]) => {
            const bytes = Uint8Array.from(atob(b64), (ch) => ch.charCodeAt(0));
            const transfer = new DataTransfer();
            transfer.items.add(new File([bytes], name, {type: 'image/png'}));
            const target = document.querySelector(selector);
            for (const type of ['dragenter', 'dragover', 'drop']) {
                target.dispatchEvent(new DragEvent(type, {dataTransfer: transfer, bubbles: true,
                                                          cancelable: true}));
            }
        }""",
        [selector, base64.b64encode(path.read_bytes()).decode(), path.name],
    )


def fill(page, **values) -> None:
    for name, value in values.items():
        control = page.locator(f"#f-{name}")
        if control.evaluate("(el) => el.tagName") == "SELECT":
            control.select_option(str(value))
        else:
            control.fill(str(value))


def open_advanced(page) -> None:
    page.evaluate("document.getElementById('advanced').open = true")


def render_button(page):
    return page.get_by_role("button", name=re.compile(r"^Render"))


def wait_final(page, timeout: float = 60_000) -> str:
    page.wait_for_function(
        "() => ['succeeded', 'failed', 'canceled']"
        ".includes(document.getElementById('progress-panel').dataset.status)",
        timeout=timeout,
    )
    return page.locator("#progress-panel").get_attribute("data-status")


def current_job_id(page) -> str:
    return page.evaluate("decodeURIComponent(location.hash.slice('#job='.length))")


def wait_job(page, server_url: str, job_id: str, timeout: float = 90) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        job = page.request.get(f"{server_url}/v1/jobs/{job_id}").json()
        if job["status"] in FINAL:
            return job
        assert time.monotonic() < deadline, f"job {job_id} still {job['status']}"
        time.sleep(0.2)  # polling interval of the status condition


def axe_check(page, state: str) -> None:
    """axe-core finds no serious or critical violation in this state of the page."""
    results = Axe().run(page)
    bad = [
        (v["id"], v["impact"], [n["target"] for n in v["nodes"]][:3])
        for v in results.response["violations"]
        if v["impact"] in ("serious", "critical")
    ]
    assert bad == [], f"{state}: {bad}"


def relative_luminance(rgb) -> float:
    def channel(c):
        c = c / 255
        return c / 12.92 if c <= 0.03928 else ((c + 0.055) / 1.055) ** 2.4

    r, g, b = (channel(c) for c in rgb)
    return 0.2126 * r + 0.7152 * g + 0.0722 * b


def contrast(a, b) -> float:
    la, lb = sorted((relative_luminance(a), relative_luminance(b)), reverse=True)
    return (la + 0.05) / (lb + 0.05)


def css_rgb(text: str) -> tuple[int, int, int]:
    return tuple(int(float(v)) for v in re.findall(r"[\d.]+", text)[:3])


@pytest.fixture
def errors_of(page_errors):
    return page_errors


def new_page(browser, server_url, page_errors, *, width=1440, height=900, **options):
    context = browser.new_context(
        base_url=server_url, viewport={"width": width, "height": height}, **options
    )
    page = context.new_page()
    page.set_default_timeout(15_000)
    page.on("pageerror", lambda exc: page_errors.append(f"uncaught: {exc}"))
    page.on(
        "console",
        lambda m: (
            page_errors.append(f"console: {m.text}")
            if m.type == "error" and not m.text.startswith("Failed to load resource")
            else None
        ),
    )
    page.goto("/")
    page.wait_for_function("() => document.getElementById('preview-canvas').dataset.frames")
    return page


# One finished render, shared by the tests of the result (a desktop page and its requests).


@pytest.fixture(scope="module")
def finished(browser, server_url, images):
    errors: list[str] = []
    page = new_page(browser, server_url, errors)
    requests: list[str] = []
    posts: list[dict] = []
    page.on("request", lambda r: requests.append(r.url))
    page.on(
        "request",
        lambda r: posts.append(r.headers) if r.method == "POST" and "/v1/jobs" in r.url else None,
    )
    choose_foreground(page, images["chelsea"])
    fill(page, background_color="#202830", frames=4, hold=2, fps=12, format="mp4")
    open_advanced(page)
    fill(page, thumbnail_width=80)
    button = render_button(page)
    assert (button.text_content() or "").startswith("Render")
    page.evaluate(
        "() => { window.focused = []; document.addEventListener('focusin',"
        " (e) => window.focused.push(e.target.id)); }"
    )
    # Three submits as fast as they come: two clicks and the form's own submit (Enter).
    page.evaluate(
        """() => { const b = document.getElementById('submit'); b.click(); b.click();
                   document.getElementById('job-form').requestSubmit(); }"""
    )
    page.get_by_role("progressbar").wait_for(state="attached")
    status = wait_final(page)
    focus_after_submit = page.evaluate("window.focused.includes('progress-panel')")
    job_id = current_job_id(page)
    page.get_by_role("option", name="Frame 6 of 6").wait_for()
    yield {
        "page": page,
        "requests": requests,
        "posts": posts,
        "job_id": job_id,
        "status": status,
        "focus_after_submit": focus_after_submit,
        "errors": errors,
    }
    page.context.close()
    assert not errors, errors


# Defect 8 (and what should be: one job per submit, with an Idempotency-Key).


def test_fast_clicks_make_one_job_with_an_idempotency_key(finished, server_url):
    assert finished["status"] == "succeeded"
    assert len(finished["posts"]) == 1, finished["posts"]
    assert finished["posts"][0].get("idempotency-key")
    page = finished["page"]
    listed = page.request.get(f"{server_url}/v1/jobs?limit=100").json()["items"]
    assert [j["id"] for j in listed if j["foreground_name"] == "chelsea.png"] == [
        finished["job_id"]
    ]


# Defect 3: focus moves to the progress on submit and to the result at the end; the strip is
# one Tab stop with the arrow keys inside.


def test_focus_follows_the_render_and_the_strip_is_one_tab_stop(finished):
    page = finished["page"]
    assert finished["focus_after_submit"]
    assert page.evaluate("document.activeElement.id") == "result-panel"
    strip = page.locator("#thumb-strip")
    tabbable = page.evaluate(
        """() => [...document.querySelectorAll('#thumb-strip, #thumb-strip *')]
              .filter((el) => el.tabIndex >= 0).length"""
    )
    assert tabbable == 1
    strip.focus()
    strip.press("Home")
    strip.press("ArrowRight")
    strip.press("ArrowRight")
    assert page.get_by_role("option", name="Frame 3 of 6").get_attribute("aria-selected") == "true"
    page.wait_for_function(
        "() => Math.abs(document.getElementById('result-video').currentTime - 2.5 / 12) < 0.01"
    )
    strip.press("End")
    assert page.get_by_role("option", name="Frame 6 of 6").get_attribute("aria-selected") == "true"


# Defect 4 and the result: the poster frame at rest, the controls, the download's name.


def test_the_result_rests_on_the_poster_frame_and_has_its_controls(finished, server_url):
    page = finished["page"]
    page.locator(f"#job-list [data-job-id='{finished['job_id']}'] [data-action='open']").click()
    page.wait_for_function("() => document.getElementById('result-video').readyState >= 2")
    # frames 4, hold 2, in: frame 3 (the skew at 0 degrees) shows the whole picture.
    page.wait_for_function(
        "() => Math.abs(document.getElementById('result-video').currentTime - 3.5 / 12) < 0.01"
    )
    video = page.locator("#result-video")
    assert video.evaluate("(v) => v.paused && v.loop")
    # The job's poster (links.poster): the whole picture, never the background alone.
    # (its signed link: the page uses the job's signed_links for every medium)
    poster = video.get_attribute("poster")
    assert poster.split("?")[0].endswith(f"/v1/jobs/{finished['job_id']}/poster")
    page.get_by_role("button", name="Previous frame").click()
    page.wait_for_function(
        "() => Math.abs(document.getElementById('result-video').currentTime - 2.5 / 12) < 0.01"
    )
    page.get_by_role("button", name="Next frame").click()
    page.get_by_label("Playback speed").select_option("0.5")
    assert video.evaluate("(v) => v.playbackRate") == 0.5
    page.get_by_role("button", name="Loop").click()
    assert not video.evaluate("(v) => v.loop")
    page.get_by_role("button", name="Loop").click()
    assert page.get_by_role("button", name="Full screen").is_enabled()
    with page.expect_download() as download:
        page.get_by_role("link", name=re.compile("^Download")).click()
    assert download.value.suggested_filename == "chelsea-overture.mp4"
    assert Path(download.value.path()).stat().st_size > 0


# Defect 9: the strip is drawn from the sprite sheet, not one request per frame.


def test_the_strip_comes_from_the_sprite_sheet(finished):
    page = finished["page"]
    thumbs = [u for u in finished["requests"] if re.search(r"/thumbnails/\d+$", u)]
    assert thumbs == [], thumbs  # the poster has its own link
    page.wait_for_function(
        "() => performance.getEntriesByType('resource').some((e) => e.name.includes('/sprite.jpg'))"
    )
    assert page.locator("#thumb-strip").get_attribute("data-source") == "sprite"
    tile = page.get_by_role("option", name="Frame 2 of 6")
    assert "sprite.jpg" in tile.evaluate("(t) => t.style.backgroundImage")


# Defect 5: the percentage (progressbar, title) and no "about less than a second".


def test_progress_has_a_percentage_in_the_bar_and_the_title(finished):
    page = finished["page"]
    page.wait_for_function("() => document.title.startsWith('Done')")
    bar = page.locator("#progress-bar[role=progressbar]")
    assert bar.get_attribute("aria-valuenow") == "100"
    assert page.locator("#progress-percent").text_content() == "100%"
    assert "less than a second" not in page.content()


# Defect 10: the library shows a picture, the file name, a status of its own colour; "Edit
# these settings" restores the spec and the images.


def test_library_items_and_edit_these_settings(finished):
    page = finished["page"]
    item = page.locator(f"#job-list [data-job-id='{finished['job_id']}']")
    item.wait_for()
    assert item.locator(".job-name").text_content() == "chelsea.png"
    picture = item.locator(".job-picture img")
    picture.scroll_into_view_if_needed()  # loaded lazily, when in view
    picture.evaluate(
        "(i) => i.complete && i.naturalWidth ? true"
        " : new Promise((ok, no) => { i.onload = () => ok(true); i.onerror = no; })"
    )
    assert picture.evaluate("(i) => i.naturalWidth > 0")
    assert item.locator(".status").text_content() == "Done"
    colours = page.evaluate(
        """() => Object.fromEntries(['queued', 'running', 'succeeded', 'failed', 'canceled']
              .map((s) => { const e = document.createElement('span');
                  e.className = `status status-${s}`; document.body.append(e);
                  const c = getComputedStyle(e).color; e.remove(); return [s, c]; }))"""
    )
    assert len(set(colours.values())) == 5, colours
    fill(page, frames=9)
    page.get_by_role("button", name="Edit these settings").click()
    assert page.locator("#f-frames").input_value() == "4"
    assert page.locator("#f-hold").input_value() == "2"
    assert page.locator("#f-fps").input_value() == "12"
    assert page.locator("#f-background_color").input_value() == "#202830"
    assert page.locator("#foreground-name").text_content() == "chelsea.png"


def test_axe_finished(finished):
    axe_check(finished["page"], "finished")


# Defect 6: every invalid field at once, in the browser before any upload; a sane summary.


def test_every_invalid_field_is_reported_at_once_without_an_upload(make_page, images):
    page = make_page(1440, 900)
    posts = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    choose_foreground(page, images["foreground"])
    fill(page, frames=1, hold=-1, fps=0)
    assert "-1" not in page.locator("#frame-summary").text_content()
    render_button(page).click()
    summary = page.locator("#error-summary")
    summary.wait_for()
    assert page.evaluate("document.activeElement.id") == "error-summary"
    texts = {f: page.locator(f"#error-{f}").text_content() for f in ("frames", "hold", "fps")}
    assert "Skew frames must be a whole number from 2 to 2000" in texts["frames"]
    assert "Held frames must be a whole number from 0" in texts["hold"]
    assert "Frames per second must be a number from 0.01 to 240" in texts["fps"]
    for field in ("frames", "hold", "fps"):
        assert page.locator(f"#f-{field}").get_attribute("aria-invalid") == "true"
    assert summary.locator("li").count() == 3
    assert posts == []
    axe_check(page, "error")


def test_the_service_reports_every_invalid_field_at_once(page, images, server_url):
    answer = page.request.post(
        f"{server_url}/v1/jobs",
        multipart={
            "foreground": {
                "name": "f.png",
                "mimeType": "image/png",
                "buffer": images["foreground"].read_bytes(),
            },
            "spec": json.dumps({"frames": 1, "hold": -1, "fps": 0}),
        },
    )
    assert answer.status == 422
    assert {e["field"] for e in answer.json()["errors"]} == {"frames", "hold", "fps"}


# Defect 7: the service's refusals in plain words, at the field.


def test_service_refusals_are_shown_in_plain_words(make_page, images):
    page = make_page(1440, 900)
    page.locator("#f-foreground").set_input_files(images["bad"])
    render_button(page).click()
    page.wait_for_function(
        "() => document.getElementById('error-foreground').textContent.includes('not a picture')"
    )
    error = page.locator("#error-foreground")
    assert "is not a picture the service can read" in error.text_content()
    page.locator("#f-foreground").set_input_files(images["huge"])
    choose_wait = "() => document.getElementById('foreground-name').textContent === 'huge.png'"
    page.wait_for_function(choose_wait)
    render_button(page).click()
    page.wait_for_function(
        "() => document.getElementById('error-foreground').textContent.includes('megapixels')"
    )
    text = page.locator("#error-foreground").text_content()
    assert "The video would be 4000 × 2100 pixels" in text and "pixels is over" not in text
    assert page.locator("#progress-panel").is_hidden()


# Defect 11: labels that fit, a visible focus ring, a skip link that goes somewhere, quiet
# announcements, and a file dropped anywhere is taken.


def test_labels_fit_focus_ring_contrast_skip_link_and_drop_anywhere(make_page, images):
    page = make_page(1440, 900)
    open_advanced(page)
    cut = page.evaluate(
        """() => { const c = document.createElement('canvas').getContext('2d');
            return [...document.querySelectorAll('#job-form select')].flatMap((s) => {
              c.font = getComputedStyle(s).font;
              const room = s.clientWidth - 34;  // padding and the arrow
              return [...s.options].filter((o) => c.measureText(o.text).width > room)
                                   .map((o) => `${s.id}: ${o.text}`); }); }"""
    )
    assert cut == []
    page.keyboard.press("Tab")
    assert page.evaluate("document.activeElement.className") == "skip-link"
    page.keyboard.press("Enter")
    assert page.evaluate("document.activeElement.id") == "stage"
    page.keyboard.press("Tab")
    ring = page.evaluate(
        "() => { const s = getComputedStyle(document.activeElement);"
        " return [s.outlineStyle, s.outlineWidth, s.outlineColor]; }"
    )
    assert ring[0] == "solid" and float(ring[1].rstrip("px")) >= 2
    # The ring is drawn 2 px outside the control: over the page or a panel.
    for background in ("--bg", "--panel"):
        colour = page.evaluate(
            f"getComputedStyle(document.documentElement).getPropertyValue('{background}')"
        )
        assert contrast(css_rgb(ring[2]), hex_rgb(colour)) >= 3, background
    live = page.evaluate(
        "[...document.querySelectorAll('[aria-live], [role=status], [role=alert]')]"
        ".map((e) => e.id)"
    )
    assert set(live) <= {"announcer", "connection-banner"}, live
    drop_file(page, ".site-header", images["foreground"])
    page.wait_for_function(
        "() => document.getElementById('preview-canvas').dataset.source === 'foreground'"
    )
    assert page.url.split("#")[0].endswith("/")  # still the page, not the dropped file
    assert page.locator("#foreground-name").text_content() == "foreground.png"
    drop_file(page, "#background-source", images["background"])
    page.wait_for_function(
        "() => document.getElementById('background-name').textContent === 'background.png'"
    )
    # A picture pasted (from the clipboard) becomes the image.
    page.evaluate(
        """([b64, name]) => {
            const bytes = Uint8Array.from(atob(b64), (ch) => ch.charCodeAt(0));
            const data = new DataTransfer();
            data.items.add(new File([bytes], name, {type: 'image/png'}));
            document.dispatchEvent(new ClipboardEvent('paste', {clipboardData: data,
                                                               bubbles: true, cancelable: true}));
        }""",
        [base64.b64encode(images["picture"].read_bytes()).decode(), "pasted.png"],
    )
    page.wait_for_function(
        "() => document.getElementById('foreground-name').textContent === 'pasted.png'"
    )


def hex_rgb(text: str) -> tuple[int, int, int]:
    text = text.strip().lstrip("#")
    return tuple(int(text[i : i + 2], 16) for i in (0, 2, 4))


# What it should be: the preview plays the whole overture, follows every control, with the
# engine's interpolation.


@pytest.mark.parametrize(
    ("axis", "edge", "sign", "interpolation", "k"),
    [
        ("vertical", "left", 1, "nearest", 2),
        ("horizontal", "bottom", -1, "bilinear", 3),
        ("vertical", "right", -1, "bicubic", 1),
    ],
)
def test_preview_frame_equals_the_engines(page, images, axis, edge, sign, interpolation, k):
    fg = np.asarray(Image.open(images["foreground"]).convert("RGB"))
    choose_foreground(page, images["foreground"])
    open_advanced(page)
    fill(
        page,
        background_color="#ff0000",
        axis=axis,
        edge=edge,
        sign=sign,
        interpolation=interpolation,
        frames=6,
        hold=2,
        lead=1,
    )
    show_frame(page, k + 1)  # after the one lead frame
    shown = canvas_pixels(page)[..., :3].astype(int)
    spec = OvertureSpec(
        axis=axis,
        edge=edge,
        sign=sign,
        interpolation=interpolation,
        frames=6,
        hold=2,
        lead=1,
        background_color="#ff0000",
    )
    expected = np.asarray(render_frame(fg, None, spec, float(skew_angles(spec)[k]))).astype(int)
    assert shown.shape == expected.shape
    assert np.abs(shown - expected).max() <= (0 if interpolation == "nearest" else 2)


def test_preview_plays_lead_skew_and_hold_at_the_frame_rate_and_loops(page, images):
    choose_foreground(page, images["foreground"])
    fill(page, frames=3, hold=2, lead=2, fps=20)
    preview_settled(page)
    assert page.locator("#preview-canvas").get_attribute("data-frames") == "7"
    seen = page.evaluate(
        """() => new Promise((done) => {
            const c = document.getElementById('preview-canvas'); const seen = [];
            const t0 = performance.now();
            new MutationObserver(() => {
                seen.push([Number(c.dataset.frame), performance.now() - t0]);
                if (seen.length >= 12) done(seen); })
              .observe(c, {attributes: true, attributeFilter: ['data-frame']}); })"""
    )
    order = [k for k, _ in seen]
    assert any(a > b for a, b in zip(order, order[1:], strict=False)), order  # it loops
    assert set(order) == set(range(7)), order
    elapsed = (seen[-1][1] - seen[0][1]) / (len(seen) - 1)
    # 50 ms a frame at 20 fps; wide bounds: a loaded machine delays animation frames.
    assert 25 <= elapsed <= 150, elapsed


def test_presets_are_cards_with_a_selected_state(page):
    cards = page.locator("#preset-cards .card")
    assert cards.count() >= 4
    assert (
        page.get_by_role("button", name=re.compile("^Skew in")).get_attribute("aria-pressed")
        == "true"
    )
    page.get_by_role("button", name=re.compile("^Paper movie 1")).click()
    assert (
        page.get_by_role("button", name=re.compile("^Paper movie 1")).get_attribute("aria-pressed")
        == "true"
    )
    assert (
        page.get_by_role("button", name=re.compile("^Skew in")).get_attribute("aria-pressed")
        == "false"
    )
    assert page.locator("#f-frames").input_value() == "7"
    assert "10 frames in all" in page.locator("#frame-summary").text_content()
    assert not page.locator("#advanced").evaluate("(d) => d.open")
    assert page.locator("#f-sign").is_hidden()
    # Render is in reach wherever the page is scrolled to, the Advanced fold open or not.
    page.locator("#advanced summary").click()
    for y in (0, 10_000):
        page.evaluate(f"window.scrollTo(0, {y})")
        box = render_button(page).bounding_box()
        assert box and box["y"] >= 0 and box["y"] + box["height"] <= 900, (y, box)


# Defect 2 and the phone: the preview first, Render in reach, the progress in view after it.


def test_phone_preview_first_and_progress_in_view_after_render(
    browser, server_url, images, page_errors
):
    page = new_page(browser, server_url, page_errors, width=375, height=812)
    stage, form = (page.locator(s).bounding_box() for s in ("#stage", "#job-form"))
    assert stage["y"] < form["y"]
    choose_foreground(page, images["foreground"])
    fill(page, frames=2, hold=0)
    page.mouse.wheel(0, 2000)
    box = page.locator("#submit").bounding_box()
    assert box["y"] >= 0 and box["y"] + box["height"] <= 812
    render_button(page).click()
    page.get_by_role("progressbar").wait_for()
    page.wait_for_function(
        """() => { const r = document.getElementById('progress-bar').getBoundingClientRect();
                   const bar = document.getElementById('render-bar').getBoundingClientRect();
                   return r.top >= 0 && r.bottom <= bar.top; }"""
    )
    assert wait_final(page) == "succeeded"
    widths = page.evaluate("({s: document.documentElement.scrollWidth, v: innerWidth})")
    assert widths["s"] <= widths["v"], widths
    page.context.close()


def test_no_layout_shift_at_820_px(browser, server_url, images, page_errors):
    page = new_page(browser, server_url, page_errors, width=820, height=1000)
    page.evaluate(
        """() => { window.shift = 0; new PerformanceObserver((list) => {
              for (const e of list.getEntries()) window.shift += e.value; })
            .observe({type: 'layout-shift', buffered: true}); }"""
    )
    choose_foreground(page, images["picture"])
    preview_settled(page)
    page.evaluate("() => new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)))")
    assert page.evaluate("window.shift") < 0.05
    page.context.close()


def test_dark_theme_and_reduced_motion(browser, server_url, page_errors):
    page = new_page(browser, server_url, page_errors, color_scheme="dark", reduced_motion="reduce")
    bg = css_rgb(page.evaluate("getComputedStyle(document.body).backgroundColor"))
    assert relative_luminance(bg) < 0.05, bg
    assert page.locator("#preview-canvas").get_attribute("data-playing") == "false"
    axe_check(page, "empty (dark)")
    page.context.close()


def test_axe_empty_and_rendering_states(page, images):
    axe_check(page, "empty")
    choose_foreground(page, images["foreground"])
    open_advanced(page)
    fill(page, frames=1900, hold=0, width=1280, height=720)
    render_button(page).click()
    page.wait_for_function(
        "() => document.getElementById('progress-panel').dataset.status === 'running'",
        timeout=60_000,
    )
    axe_check(page, "rendering")
    assert "%" in page.title()
    # Defect 8: cancelling the current job from the library leaves no stale "queued" words.
    job_id = current_job_id(page)
    page.locator(f"#job-list [data-job-id='{job_id}'] [data-action='cancel']").click()
    assert wait_final(page) == "canceled"
    assert "canceled" in page.locator("#progress-note").text_content()
    assert "queued" not in page.locator("#progress-panel").text_content().lower()


def test_delete_can_be_undone_then_happens(page, images, server_url):
    answer = page.request.post(
        f"{server_url}/v1/jobs",
        multipart={
            "foreground": {
                "name": "undo-me.png",
                "mimeType": "image/png",
                "buffer": images["foreground"].read_bytes(),
            },
            "spec": json.dumps({"frames": 2, "hold": 0, "thumbnail_width": 32}),
        },
    )
    job_id = answer.json()["id"]
    assert wait_job(page, server_url, job_id)["status"] == "succeeded"
    page.reload()
    item = page.locator(f"#job-list [data-job-id='{job_id}']")
    item.locator("[data-action='delete']").click()
    item.wait_for(state="detached")
    page.get_by_role("button", name="Undo").click()
    item.wait_for()
    assert page.request.get(f"{server_url}/v1/jobs/{job_id}").status == 200
    item.locator("[data-action='delete']").click()
    page.wait_for_function("() => !document.getElementById('toast').hidden")
    deadline = time.monotonic() + 15
    while page.request.get(f"{server_url}/v1/jobs/{job_id}").status != 404:
        assert time.monotonic() < deadline, "the delete was never sent"
        time.sleep(0.25)  # polling interval of the 404 condition


def test_keyboard_only_flow(page, images):
    """Tab and Enter alone: choose a preset, set the frames, render, reach the result."""
    page.locator("#f-foreground").set_input_files(images["foreground"])  # the OS picker's part
    page.locator("body").focus()

    def tab_to(predicate: str, limit: int = 80) -> None:
        for _ in range(limit):
            page.keyboard.press("Tab")
            if page.evaluate(
                f"(() => {{ const el = document.activeElement; return {predicate}; }})()"
            ):
                return
        raise AssertionError(f"never reached {predicate}")

    tab_to("el.dataset.preset === 'paper1'")
    page.keyboard.press("Enter")
    tab_to("el.id === 'f-frames'")
    page.keyboard.press("Control+A")
    page.keyboard.type("3")
    tab_to("el.id === 'submit'")
    page.keyboard.press("Enter")
    assert wait_final(page) == "succeeded"
    assert page.evaluate("document.activeElement.id") == "result-panel"
    tab_to("el.id === 'play-toggle'")
    tab_to("el.id === 'thumb-strip'")
    page.keyboard.press("Home")
    page.keyboard.press("ArrowRight")
    assert (
        page.get_by_role("option", name=re.compile("Frame 2 of")).get_attribute("aria-selected")
        == "true"
    )


# Defect 1: an outage is said, a cancel in it is kept and sent, the library comes back.


def test_outage_banner_cancel_kept_and_reconnection(browser, images, tmp_path, page_errors):
    service = ServiceProcess(tmp_path / "data", dict(FAST_RECOVERY), tmp_path)
    service.start()
    try:
        page = new_page(browser, service.url, page_errors)
        choose_foreground(page, images["foreground"])
        open_advanced(page)
        fill(page, frames=1900, hold=0, width=1280, height=720)
        render_button(page).click()
        page.wait_for_function(
            "() => document.getElementById('progress-panel').dataset.status === 'running'",
            timeout=60_000,
        )
        job_id = current_job_id(page)
        # A first outage: the service stops (its worker gives the job back) and comes back;
        # the page says the render went back to the queue or started again.
        service.stop()
        stopped = time.monotonic()
        banner = page.get_by_role("alert")
        banner.wait_for(timeout=5_000)
        assert time.monotonic() - stopped < 5
        assert "Connection lost, retrying" in banner.text_content()
        service.start()
        page.wait_for_function(
            "() => document.getElementById('connection-text').textContent"
            ".startsWith('Connection back')",
            timeout=30_000,
        )
        back = page.locator("#connection-text").text_content()
        assert "queued again" in back or "started again from frame 0" in back, back
        page.wait_for_function(
            "() => document.getElementById('progress-panel').dataset.status === 'running'",
            timeout=60_000,
        )
        # A second one, with a cancel pressed while the service is away.
        service.stop()
        page.get_by_text("Connection lost, retrying").wait_for(timeout=5_000)
        axe_check(page, "outage")
        page.get_by_role("button", name="Cancel this render").click()
        page.wait_for_function(
            "() => document.getElementById('progress-note').textContent"
            ".includes('Cancel requested')"
        )
        service.start()
        page.wait_for_function(
            "() => document.getElementById('connection-text').textContent"
            ".startsWith('Connection back')",
            timeout=30_000,
        )
        assert "cancel was sent" in page.locator("#connection-text").text_content()
        assert wait_final(page, 30_000) == "canceled"
        assert service.job(job_id)["status"] == "canceled"
        page.locator(f"#job-list [data-job-id='{job_id}']").wait_for()
        assert "cannot be reached" not in page.locator("#jobs-message").text_content()
        page.context.close()
    finally:
        service.stop()


def test_screenshots_of_a_finished_render(browser, server_url, images, page_errors):
    """The README's pictures: a finished render at 1440 x 900 and on a 375 x 812 phone
    (test-output/web/; with OVERTURE_UPDATE_SCREENSHOT=1 also docs/screenshots/)."""
    page = new_page(browser, server_url, page_errors)
    choose_foreground(page, REPO / "examples" / "garden.jpg")
    page.get_by_role("button", name=re.compile("^Smooth slide")).click()
    fill(page, frames=12, hold=6, fps=12, background_color="#1d2733")
    render_button(page).click()
    assert wait_final(page) == "succeeded"
    page.wait_for_function("() => document.getElementById('result-video').readyState >= 2")
    job_id = current_job_id(page)
    page.get_by_role("option", name="Frame 18 of 18").wait_for()
    page.evaluate("() => document.activeElement.blur()")
    shots = {"desktop.png": page}
    phone = new_page(browser, server_url, page_errors, width=375, height=812)
    phone.goto(f"/#job={job_id}")
    phone.reload()  # a new hash alone does not load the page again
    phone.wait_for_function("() => document.getElementById('result-video').readyState >= 2")
    phone.evaluate("document.getElementById('result-panel').scrollIntoView({block: 'start'})")
    widths = phone.evaluate("({s: document.documentElement.scrollWidth, v: innerWidth})")
    assert widths["s"] <= widths["v"], widths
    shots["phone.png"] = phone
    OUTPUT_DIR.mkdir(parents=True, exist_ok=True)
    for name, shown in shots.items():
        path = OUTPUT_DIR / name
        shown.screenshot(path=str(path))
        if os.environ.get("OVERTURE_UPDATE_SCREENSHOT") == "1":
            (REPO / "docs" / "screenshots").mkdir(exist_ok=True)
            shutil.copyfile(path, REPO / "docs" / "screenshots" / name)
        assert Image.open(path).size == ((1440, 900) if name == "desktop.png" else (375, 812))
    phone.context.close()
    page.context.close()


def test_the_library_pages(page, images, server_url):
    for k in range(7):
        answer = page.request.post(
            f"{server_url}/v1/jobs",
            multipart={
                "foreground": {
                    "name": f"page-{k}.png",
                    "mimeType": "image/png",
                    "buffer": images["foreground"].read_bytes(),
                },
                "spec": json.dumps({"frames": 2, "hold": 0, "thumbnail_width": 16}),
            },
        )
        assert answer.status == 202, answer.text()
    page.reload()
    page.wait_for_function("() => document.querySelectorAll('#job-list .job-name').length === 6")
    first = page.locator("#job-list .job-name").all_text_contents()
    assert first[:6] == [f"page-{k}.png" for k in range(6, 0, -1)]
    assert page.get_by_role("button", name="Newer").is_hidden()
    page.get_by_role("button", name="Older").click()
    page.wait_for_function("() => document.getElementById('library').dataset.page === '2'")
    page.wait_for_function("() => document.querySelectorAll('#job-list .job-name').length > 0")
    second = page.locator("#job-list .job-name").all_text_contents()
    assert second[0] == "page-0.png" and not set(first) & set(second)
    page.get_by_role("button", name="Newer").click()
    page.wait_for_function("() => document.getElementById('library').dataset.page === '1'")
    assert page.locator("#job-list .job-name").all_text_contents()[:6] == first[:6]
