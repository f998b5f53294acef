"""The front end in a real browser (Debian's chromium) against the real ``overture serve``.

What a person does on the page: choose images (picker or drag and drop), set options or a
paper preset, judge the instant preview, submit, watch the progress, play the result, hover the
timeline, browse the frames, download, reopen and delete jobs; with the keyboard, on a phone.
"""

from __future__ import annotations

import base64
import io
import json
import time
import zipfile
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from engine.schedule import skew_angles
from engine.spec import OvertureSpec

pytestmark = pytest.mark.browser

FINAL = {"succeeded", "failed", "canceled"}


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


def set_angle(page, degrees: int) -> None:
    """Move the preview slider (the keyboard's way is tested on its own, and is slower)."""
    page.get_by_label("Angle φ").fill(str(degrees))
    page.wait_for_function(
        f"() => document.getElementById('preview-canvas').dataset.angle === '{degrees}'"
    )


def drop_file(page, zone_id: str, path: Path) -> None:
    """Drag and drop a file onto a drop zone (a DataTransfer holding a File, as the OS gives)."""
    page.evaluate(
        """([zoneId, b64, name]) => {
            const bytes = Uint8Array.from(atob(b64), (ch) => ch.charCodeAt(0));
            const transfer = new DataTransfer();
            transfer.items.add(new File([bytes], name, {type: 'image/png'}));
            const zone = document.getElementById(zoneId);
            for (const type of ['dragenter', 'dragover', 'drop']) {
                zone.dispatchEvent(new DragEvent(type, {dataTransfer: transfer, bubbles: true,
                                                        cancelable: true}));
            }
        }""",
        [zone_id, base64.b64encode(path.read_bytes()).decode(), path.name],
    )


def api_post(page, server_url: str, files: dict[str, Path], spec: dict):
    multipart = {
        name: {"name": path.name, "mimeType": "image/png", "buffer": path.read_bytes()}
        for name, path in files.items()
    }
    multipart["spec"] = json.dumps(spec)
    return page.request.post(f"{server_url}/v1/jobs", multipart=multipart)


def wait_job(page, server_url: str, job_id: str, timeout: float = 90) -> dict:
    deadline = time.monotonic() + timeout
    while True:
        job = page.request.get(f"{server_url}/v1/jobs/{job_id}").json()
        if job["status"] in FINAL:
            return job
        assert time.monotonic() < deadline, f"job {job_id} still {job['status']}"
        time.sleep(0.2)  # polling interval of the status condition


def wait_until_rendered(page) -> None:
    """Wait for the progress panel to show a final status; it must be success."""
    page.wait_for_function(
        "() => ['succeeded', 'failed', 'canceled']"
        ".includes(document.getElementById('progress-panel').dataset.status)",
        timeout=60_000,
    )
    assert page.locator("#progress-panel").get_attribute("data-status") == "succeeded", (
        page.locator("#general-message").text_content()
    )


def wait_for_own_preview(page) -> None:
    page.wait_for_function(
        "() => document.getElementById('preview-canvas').dataset.source === 'foreground'"
    )


def no_horizontal_scroll(page) -> None:
    widths = page.evaluate(
        "({scroll: document.documentElement.scrollWidth, view: window.innerWidth})"
    )
    assert widths["scroll"] <= widths["view"], widths


# The page as it loads.


def test_page_offers_every_option_with_the_api_defaults(page):
    values = page.evaluate(
        """() => Object.fromEntries([...document.getElementById('job-form').elements]
              .filter((el) => el.name && el.type !== 'file').map((el) => [el.name, el.value]))"""
    )
    assert values == {
        "background_color": "#000000",
        "axis": "vertical",
        "direction": "in",
        "edge": "left",
        "sign": "1",
        "easing": "linear",
        "angles": "",
        "frames": "24",
        "hold": "12",
        "lead": "0",
        "fps": "24",
        "interpolation": "nearest",
        "composite": "mask",
        "fit": "contain",
        "format": "mp4",
        "width": "",
        "height": "",
        "thumbnail_width": "160",
    }
    assert page.evaluate(
        "[...document.getElementById('f-format').options].map((o) => o.value)"
    ) == ["mp4", "webm", "avi", "gif", "zip"]
    page.get_by_label("Axis").select_option("horizontal")
    assert page.evaluate("[...document.getElementById('f-edge').options].map((o) => o.value)") == [
        "top",
        "bottom",
    ]
    assert page.get_by_label("Fixed edge").input_value() == "top"


def test_every_control_has_a_label_and_is_reachable_by_keyboard(page):
    unlabelled = page.evaluate(
        """() => [...document.querySelectorAll('input, select, textarea, button, [role=slider]')]
              .filter((el) => !(el.labels && el.labels.length) && !el.getAttribute('aria-label')
                              && !el.textContent.trim())
              .map((el) => el.id || el.outerHTML.slice(0, 80))"""
    )
    assert unlabelled == []
    reached = set()
    page.locator("body").focus()
    for _ in range(60):
        page.keyboard.press("Tab")
        reached.add(page.evaluate("document.activeElement.id || document.activeElement.innerText"))
    for wanted in [
        "f-foreground",
        "f-background",
        "f-background_color",
        "f-axis",
        "f-frames",
        "f-format",
        "f-thumbnail_width",
        "submit",
        "preview-angle",
        "Paper movie 1",
    ]:
        assert wanted in reached, wanted
    # The slider moves by the arrow keys, and the preview follows.
    slider = page.get_by_label("Angle φ")
    slider.focus()
    slider.press("ArrowLeft")
    slider.press("ArrowLeft")
    page.wait_for_function("() => document.getElementById('preview-canvas').dataset.angle === '58'")
    # The focused control shows a ring.
    page.get_by_role("button", name="Paper movie 1").focus()
    page.keyboard.press("Shift+Tab")
    page.keyboard.press("Tab")
    outline = page.evaluate("getComputedStyle(document.activeElement).outlineStyle")
    assert outline == "solid"


def test_paper_presets_fill_the_form_by_keyboard(page):
    page.get_by_role("button", name="Paper movie 1").focus()
    page.keyboard.press("Enter")
    form = page.locator("#job-form")
    assert form.get_by_label("Axis").input_value() == "vertical"
    assert form.get_by_label("Direction").input_value() == "in"
    assert form.get_by_label("Skew frames (N1)").input_value() == "7"
    assert form.get_by_label("Hold frames (N2)").input_value() == "3"
    assert form.get_by_label("Lead frames").input_value() == "0"
    assert form.get_by_label("Background colour").input_value() == "#ff0000"
    assert "= 10 frames" in page.locator("#frame-summary").text_content()

    page.get_by_role("button", name="Paper movie 2").focus()
    page.keyboard.press(" ")
    assert form.get_by_label("Lead frames").input_value() == "3"
    assert form.get_by_label("Skew frames (N1)").input_value() == "7"
    assert form.get_by_label("Hold frames (N2)").input_value() == "3"
    assert form.get_by_label("Composite").input_value() == "paper-xor"
    assert "= 13 frames" in page.locator("#frame-summary").text_content()
    assert "needs a background image" in page.locator("#preset-note").text_content()


# The instant preview against the paper's equations.


@pytest.mark.parametrize(
    ("axis", "edge", "sign", "phi"),
    [("vertical", "left", 1, 30), ("horizontal", "bottom", -1, 20), ("vertical", "right", -1, 75)],
)
def test_preview_is_the_papers_shear_over_the_colour(page, images, axis, edge, sign, phi):
    fg = np.asarray(Image.open(images["foreground"]).convert("RGB"))
    page.get_by_label("Foreground image").set_input_files(images["foreground"])
    wait_for_own_preview(page)
    page.get_by_label("Background colour").fill("#ff0000")
    page.get_by_label("Axis").select_option(axis)
    page.get_by_label("Fixed edge").select_option(edge)
    page.get_by_label("Sign").select_option(str(sign))
    set_angle(page, phi)
    shown = canvas_pixels(page)
    expected = reference_frame(fg, phi, axis, edge, sign, color=(255, 0, 0))
    assert shown.shape == (64, 96, 4)
    np.testing.assert_array_equal(shown[..., :3], expected)
    assert (shown[..., 3] == 255).all()


def test_preview_changes_with_the_slider_and_composites_a_dropped_background(page, images):
    fg = np.asarray(Image.open(images["foreground"]).convert("RGB"))
    bg = np.asarray(Image.open(images["background"]).convert("RGB"))
    page.get_by_label("Foreground image").set_input_files(images["foreground"])
    drop_file(page, "background-zone", images["background"])
    page.wait_for_function("() => document.getElementById('background-preview').complete")
    assert page.locator("#background-preview").is_visible()
    assert page.get_by_role("button", name="Remove background image").is_visible()

    set_angle(page, 60)
    at_60 = canvas_pixels(page)
    np.testing.assert_array_equal(
        at_60[..., :3], reference_frame(fg, 60, "vertical", "left", 1, background=bg)
    )
    set_angle(page, 45)
    at_45 = canvas_pixels(page)
    assert (at_45 != at_60).any()
    np.testing.assert_array_equal(
        at_45[..., :3], reference_frame(fg, 45, "vertical", "left", 1, background=bg)
    )
    page.get_by_label("Composite").select_option("paper-xor")
    page.wait_for_function(
        "() => document.getElementById('preview-canvas').dataset.composite === 'paper-xor'"
    )
    xor = canvas_pixels(page)
    np.testing.assert_array_equal(
        xor[..., :3],
        reference_frame(fg, 45, "vertical", "left", 1, background=bg, composite="paper-xor"),
    )
    # The paper's artefact: a zero channel of the foreground lets the background through.
    assert (xor != at_45).any()


@pytest.mark.parametrize(
    ("frames", "direction", "easing"), [(4, "in", "linear"), (5, "out", "ease-in")]
)
def test_playing_the_preview_steps_through_the_engines_skew_angles(page, frames, direction, easing):
    form = page.locator("#job-form")
    form.get_by_label("Skew frames (N1)").fill(str(frames))
    form.get_by_label("Direction").select_option(direction)
    form.get_by_label("Easing").select_option(easing)
    play = page.get_by_role("button", name="Play the skew frames")
    play.focus()  # the edit's change event fires here
    # Let the redraws the edit asked for happen, then record every angle drawn from now on.
    page.evaluate(
        """async () => {
            await new Promise((r) => requestAnimationFrame(() => requestAnimationFrame(r)));
            const canvas = document.getElementById('preview-canvas');
            window.shownAngles = [];
            new MutationObserver(() => window.shownAngles.push(Number(canvas.dataset.angle)))
                .observe(canvas, {attributes: true, attributeFilter: ['data-angle']});
        }"""
    )
    play.press("Enter")
    page.get_by_role("button", name="Stop").wait_for()
    play.wait_for()
    spec = OvertureSpec(frames=frames, direction=direction, easing=easing)
    np.testing.assert_allclose(page.evaluate("window.shownAngles"), skew_angles(spec), atol=0.01)


# Refusals, shown next to the field concerned.


def test_submitting_without_a_foreground_asks_for_one_without_a_request(page):
    posts = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    page.get_by_role("button", name="Render overture").click()
    error = page.locator("#error-foreground")
    error.wait_for(state="visible")
    assert "foreground" in error.text_content()
    assert posts == []


def test_a_file_that_is_no_image_shows_the_services_error_at_the_foreground(page, images):
    page.get_by_label("Foreground image").set_input_files(images["bad"])
    with page.expect_response(
        lambda r: r.url.endswith("/v1/jobs") and r.request.method == "POST"
    ) as answer:
        page.get_by_role("button", name="Render overture").click()
    assert answer.value.status == 422
    assert answer.value.headers["content-type"].startswith("application/problem+json")
    problem = answer.value.json()
    assert problem["type"].endswith("/invalid-image")

    error = page.locator("#error-foreground")
    error.wait_for(state="visible")
    shown = error.text_content()
    assert problem["detail"] in shown or any(
        e["message"] in shown for e in problem.get("errors", []) if e["field"] == "foreground"
    )
    assert page.get_by_label("Foreground image").get_attribute("aria-invalid") == "true"
    assert page.locator("#progress-panel").is_hidden()


def test_a_bad_spec_value_shows_the_services_error_at_its_field(page, images, server_url):
    page.get_by_label("Foreground image").set_input_files(images["foreground"])
    page.get_by_label("Skew frames (N1)").fill("1")
    page.get_by_role("button", name="Render overture").click()
    error = page.locator("#error-frames")
    error.wait_for(state="visible")
    assert "frames" in error.text_content()
    assert page.get_by_label("Skew frames (N1)").get_attribute("aria-invalid") == "true"
    assert page.locator("#error-foreground").is_hidden()


# A render from start to finish.


def test_render_progress_player_frames_sprite_hover_and_download(
    page, images, server_url, screenshot
):
    requests = []
    page.on("request", lambda request: requests.append(request.url))
    page.get_by_label("Foreground image").set_input_files(images["picture"])
    page.get_by_label("Background colour").fill("#202830")
    form = page.locator("#job-form")
    form.get_by_label("Skew frames (N1)").fill("4")
    form.get_by_label("Hold frames (N2)").fill("2")
    form.get_by_label("Frames per second").fill("12")
    form.get_by_label("Thumbnail width").fill("80")
    set_angle(page, 40)
    page.get_by_role("button", name="Render overture").click()

    wait_until_rendered(page)
    bar = page.locator("#progress-bar")
    assert bar.evaluate("(b) => [b.value, b.max]") == [6, 6]
    assert "6 of 6 frames" in page.locator("#progress-text").text_content()
    assert any(url.endswith("/events") for url in requests), "the event stream was not used"

    video = page.locator("#result-video")
    page.wait_for_function("() => document.getElementById('result-video').readyState >= 1")
    meta = video.evaluate("(v) => ({d: v.duration, w: v.videoWidth, h: v.videoHeight})")
    assert abs(meta["d"] - 6 / 12) <= 1 / 12 + 1e-3, meta
    assert (meta["w"], meta["h"]) == (192, 128)
    assert video.evaluate("(v) => v.currentSrc").endswith("/video?inline=1")

    strip = page.locator("#thumb-strip .strip-frame img")
    page.wait_for_function(
        "() => [...document.querySelectorAll('#thumb-strip img')]"
        ".filter((i) => i.naturalWidth).length === 6"
    )
    assert strip.count() == 6
    page.get_by_role("button", name="Frame 3 of 6").click()
    assert page.locator("#frame-large").is_visible()
    assert page.locator("#frame-large figcaption").text_content().startswith("Frame 3 of 6")
    page.wait_for_function(
        "() => { const v = document.getElementById('result-video');"
        " return Math.abs(v.currentTime - 2.5 / 12) < 0.01 && !v.seeking && v.readyState >= 2; }"
    )

    job_id = page.evaluate("decodeURIComponent(location.hash.slice('#job='.length))")
    vtt = page.request.get(f"{server_url}/v1/jobs/{job_id}/thumbnails.vtt").text()
    cues = [line for line in vtt.splitlines() if "#xywh=" in line]
    assert len(cues) == 6
    track = page.locator("#scrub-track")
    box = track.bounding_box()
    track.hover(position={"x": box["width"] * 0.7, "y": box["height"] / 2})  # t = 0.35 s: frame 4
    tip = page.locator("#scrub-tip")
    tip.wait_for(state="visible")
    x, y, w, h = (int(v) for v in cues[4].split("#xywh=")[1].split(","))
    tile = page.locator("#scrub-tile").evaluate(
        "(t) => ({img: t.style.backgroundImage, pos: t.style.backgroundPosition,"
        " w: t.style.width, h: t.style.height})"
    )
    assert "sprite.jpg" in tile["img"]
    assert tile["pos"] == f"{-x}px {-y}px"
    assert (tile["w"], tile["h"]) == (f"{w}px", f"{h}px")
    screenshot(page, "finished.png", readme=True)

    page.get_by_role("button", name="Play", exact=True).click()
    page.wait_for_function("() => document.getElementById('result-video').ended")
    assert page.get_by_role("button", name="Play", exact=True).is_visible()

    # The timeline by keyboard: Home, then one frame on; its tile shows as on hover.
    track.focus()
    track.press("Home")
    track.press("ArrowRight")
    page.wait_for_function(
        "() => Math.abs(document.getElementById('result-video').currentTime - 1.5 / 12) < 0.01"
    )
    assert "frame 2 of 6" in track.get_attribute("aria-valuetext")
    x, y, _, _ = (int(v) for v in cues[1].split("#xywh=")[1].split(","))
    assert page.locator("#scrub-tile").evaluate("(t) => t.style.backgroundPosition") == (
        f"{-x}px {-y}px"
    )

    with page.expect_download() as download:
        page.get_by_role("link", name="Download").click()
    assert download.value.suggested_filename == f"overture-{job_id}.mp4"
    saved = download.value.path()
    assert Path(saved).stat().st_size > 0

    item = page.locator(f"#job-list [data-job-id='{job_id}']")
    item.wait_for()
    assert item.get_attribute("data-status") == "succeeded"


@pytest.mark.parametrize(
    ("preset", "background", "total", "index"),
    [("Paper movie 1", False, 10, 2), ("Paper movie 2", True, 13, 5)],
)
def test_paper_movie_renders_the_frame_the_preview_showed(
    page, images, server_url, preset, background, total, index
):
    """The presets end to end, and the preview's shear and composite equal to the engine's,
    pixel for pixel: the paper's figures 6 and 8 are the 60 degree frames, the 3rd of movie 1
    (over red) and the 6th of movie 2 (paper-xor over an image)."""
    page.get_by_label("Foreground image").set_input_files(images["foreground"])
    if background:
        page.get_by_label("Background image").set_input_files(images["background"])
        page.locator("#background-preview").wait_for()
    page.get_by_role("button", name=preset).click()
    page.get_by_label("Format").select_option("zip")  # PNG frames: lossless, comparable
    set_angle(page, 60)
    shown = canvas_pixels(page)[..., :3]
    page.get_by_role("button", name="Render overture").click()
    wait_until_rendered(page)
    assert f"{total} of {total} frames" in page.locator("#progress-text").text_content()
    page.locator("#thumb-strip .strip-frame").nth(total - 1).wait_for()
    assert page.locator("#thumb-strip .strip-frame").count() == total
    assert "zip" in page.locator("#player-note").text_content()

    href = page.get_by_role("link", name="Download").get_attribute("href")
    archive = zipfile.ZipFile(io.BytesIO(page.request.get(f"{server_url}{href}").body()))
    names = sorted(archive.namelist())
    assert len(names) == total
    frame = np.asarray(Image.open(io.BytesIO(archive.read(names[index]))).convert("RGB"))
    np.testing.assert_array_equal(frame, shown)


def test_progress_falls_back_to_polling_when_the_event_stream_fails(page, images):
    page.route("**/events", lambda route: route.abort())  # a proxy that refuses streams
    polls = []
    page.on(
        "request",
        lambda r: polls.append(r.url) if r.method == "GET" and "/v1/jobs/" in r.url else None,
    )
    page.get_by_label("Foreground image").set_input_files(images["foreground"])
    form = page.locator("#job-form")
    form.get_by_label("Skew frames (N1)").fill("2")
    form.get_by_label("Hold frames (N2)").fill("0")
    page.get_by_role("button", name="Render overture").click()
    wait_until_rendered(page)
    job_id = page.evaluate("decodeURIComponent(location.hash.slice('#job='.length))")
    assert any(url.endswith(f"/v1/jobs/{job_id}") for url in polls)
    assert page.locator("#progress-bar").evaluate("(b) => [b.value, b.max]") == [2, 2]


def test_cancel_a_running_job_from_the_progress_panel(page, images):
    # Long enough (1900 frames of 1280 x 720) that it is still running when the button is
    # pressed; the worker stops between frames.
    page.get_by_label("Foreground image").set_input_files(images["foreground"])
    form = page.locator("#job-form")
    form.get_by_label("Skew frames (N1)").fill("1900")
    form.get_by_label("Hold frames (N2)").fill("0")
    form.get_by_role("spinbutton", name="Width (px, optional)").fill("1280")
    form.get_by_role("spinbutton", name="Height (px, optional)").fill("720")
    page.get_by_role("button", name="Render overture").click()
    page.wait_for_function(
        "() => document.getElementById('progress-panel').dataset.status === 'running'",
        timeout=60_000,
    )
    page.get_by_role("button", name="Cancel this job").click()
    page.wait_for_function(
        "() => ['succeeded', 'failed', 'canceled']"
        ".includes(document.getElementById('progress-panel').dataset.status)",
        timeout=60_000,
    )
    assert page.locator("#progress-panel").get_attribute("data-status") == "canceled"
    assert "canceled" in page.locator("#general-message").text_content()
    assert page.get_by_role("button", name="Cancel this job").is_hidden()
    assert page.locator("#result-panel").is_hidden()


def test_reopen_and_delete_a_job_on_a_phone(make_page, images, server_url, screenshot):
    page = make_page(375, 740)
    answer = api_post(
        page,
        server_url,
        {"foreground": images["foreground"]},
        {"frames": 2, "hold": 0, "fps": 24, "thumbnail_width": 32},
    )
    assert answer.status == 202, answer.text()
    job_id = answer.json()["id"]
    job = wait_job(page, server_url, job_id)
    assert job["status"] == "succeeded", job["error"]

    page.get_by_role("button", name="Refresh").click()
    page.get_by_role("button", name=f"Open job {job_id}").click()
    page.wait_for_function("() => document.getElementById('result-video').readyState >= 1")
    duration = page.locator("#result-video").evaluate("(v) => v.duration")
    assert abs(duration - 2 / 24) <= 1 / 24 + 1e-3
    page.wait_for_function("() => document.querySelectorAll('#thumb-strip img').length === 2")
    no_horizontal_scroll(page)
    screenshot(page, "phone.png")

    page.get_by_role("button", name=f"Delete job {job_id}").click()
    page.locator(f"#job-list [data-job-id='{job_id}']").wait_for(state="detached")
    assert page.request.get(f"{server_url}/v1/jobs/{job_id}").status == 404
    assert page.locator("#result-panel").is_hidden()


def test_narrow_phone_screen_has_no_horizontal_scroll(make_page, images):
    page = make_page(375, 740)
    no_horizontal_scroll(page)
    page.get_by_label("Foreground image").set_input_files(images["foreground"])
    page.get_by_role("button", name="Paper movie 2").click()
    wait_for_own_preview(page)
    no_horizontal_scroll(page)
    outside = page.evaluate(
        """() => [...document.querySelectorAll('input, select, button, canvas')]
              .filter((el) => el.offsetParent
                              && el.getBoundingClientRect().right > innerWidth + 0.5)
              .map((el) => el.id || el.textContent)"""
    )
    assert outside == []
