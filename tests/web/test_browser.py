"""The front end in a real browser (Debian's chromium) against the real ``overture serve``.

What a person does on the page (issue 14): drop, paste or choose an image, judge the live
preview of the whole overture, pick a preset card, render, trust the progress (through an
outage: the service process is really stopped and started again), play the result, browse its
frames, download it, edit its settings again, and keep a library; with the keyboard alone, on
a phone, in the dark theme; axe-core finds no serious or critical violation in each state.
One service and one browser serve every test but the outages' (each needs its own process).

The helpers find what a person finds: the file inputs (``input[type=file]``), the fields by
their labels (FIELD_LABELS: the new words, then the old page's), the Render button by its role
and a name starting with "Render", the progress bar by its role; a control a page lacks fails
an explicit check naming it (``present``, ``check``), not a locator's timeout.

Each defect of issue 14 and its test. "Old" is the page before the fix (service/static of
f622176, copied over service/static and served by today's service: the page's routes, / and
/static/{name}, are the same, and so is the JSON API it uses; the old page has no auth.js).
Every test passes on the new page (2ba59c0 and later). Run:
``.venv/bin/python -m pytest tests/web/test_browser.py -q -p no:cacheprovider``.

=====  ====================================================================================
Part   Test: what it checks; old page: FAILED on
=====  ====================================================================================
1      A server outage is invisible ("Queued: 0 of 1510 frames", its Cancel kept, never
       "connection lost")
       test_an_outage_is_said_within_5_s: role=alert "Connection lost, retrying" within 5 s
       of the stop, "Connection back" after; old: "no alert within 5 s of the outage"
1      The job re-renders from frame 0 after the restart with no notice
       test_the_reconnection_says_what_happened_to_the_render: once the service is back the
       page says "queued again" or "started again from frame 0"; old: "the page does not say
       what happened to the render in the outage"
1      A cancel pressed during the outage is silently dropped
       test_a_cancel_pressed_in_an_outage_is_sent_when_the_service_is_back: the job is
       canceled at the service after the restart; old: "the cancel was dropped: the job is
       running"
1      The recent-jobs list shows "Could not list the jobs" until Refresh is clicked
       test_the_library_lists_its_jobs_again_by_itself_after_an_outage: no failure words and
       the job listed, within 30 s of the restart, no Refresh; old: "the library still cannot
       list the jobs with the service back" (shows "Could not list the jobs: ...")
2      On a phone the progress panel is below the screen after Render
       test_phone_progress_in_view_after_render (375 x 812): the progressbar in the viewport,
       above the Render button; old: "the progress bar is not in view" (top 1033 px)
2      On a phone the preview sits under the whole form
       test_phone_shows_the_preview_first_and_render_in_reach: the preview above the form;
       old: "the preview (y 2426) is under the form"
3      Focus falls to <body> when Render is pressed
       test_focus_follows_the_render: focus lands on what holds the progressbar; old: "focus
       did not move to the progress on Render"
3      Nothing takes focus when the job ends
       test_keyboard_only_flow (and test_focus_follows_the_render after its first check):
       focus on the result panel; old: "focus at the end of the render: BODY#"
3      The frame strip has one Tab stop per frame
       test_the_frame_strip_is_one_tab_stop_with_arrow_keys: one tabbable element, Home /
       ArrowRight / End select frames; old: "the frame strip has 6 Tab stops"
4      The finished video shows the background alone at rest (frame 0 of an in overture)
       test_the_result_rests_on_the_poster_frame_and_has_its_controls: currentTime in frame
       4 of 6 (0 degrees); old: "the video at rest is not on the poster frame" (currentTime 0)
4      The first thumbnails look blank
       test_the_video_poster_is_the_whole_picture: a poster, the job's, under half of it the
       background colour; test_library_items_show_a_picture_and_the_file_name: the entry's
       picture (the poster); old: "the video has no poster"
5      The ETA underestimates by about two times and stalls
       the service's: tests/service/test_eta.py (weights per format, the exact ETA of a
       render costing what the weights say); no page test
5      No percentage anywhere
       test_progress_has_a_percentage_in_the_bar_and_the_title: aria-valuenow 100 and
       "100%" at the end; old: "the progress bar gives no percentage" (aria-valuenow None);
       test_the_progress_shows_a_percentage_and_the_time_left (a watched 480-frame render);
       old: "no percentage shown"
5      "about less than a second left"
       test_the_eta_never_says_about_less_than_a_second: no progress text of the watched
       render says it; old: the list held "Rendering: 204 of 240 frames, about less than a
       second left." (it needs an update in the last second of the render: one came in each
       of the three runs on the old page)
5      The tab title never shows progress
       test_the_tab_title_shows_the_progress: a title "NN% · ..." while rendering (and
       "Done" at the end, test_progress_has_a_percentage_in_the_bar_and_the_title); old:
       "tab titles: ['Overture: skew transition videos']"
6      Only the first invalid field is reported (frames=1, hold=-1, fps=0)
       test_the_service_reports_every_invalid_field_at_once (the service's part: a 422 with
       three errors; page-independent, passes with either page) and
       test_every_invalid_field_is_reported_at_once_without_an_upload (three errors, each at
       its field, a summary of three); old: fails first on "no check in the browser" below
6      There is no check in the browser
       test_every_invalid_field_is_reported_at_once_without_an_upload: no POST before the
       fields are marked; old: "the page uploaded before checking the fields"
6      The summary reads "0 lead + 1 skew + -1 hold = 0 frames"
       test_the_frame_summary_never_adds_up_invalid_numbers; old: "the frame summary adds
       up the invalid numbers" (it shows "0 lead + 1 skew + -1 hold = 0 frames.")
7      "thumbnail_width must be an integer 16..1024"
       test_a_field_out_of_range_is_refused_in_plain_words: "Thumbnail width must be a whole
       number of pixels from 16 to 1024"; old: shows "thumbnail_width 8 is outside the limits
       16..1024"
7      "10000000000 pixels is over the limit of 8294400"
       test_a_picture_too_large_is_refused_in_plain_words: "The video would be 4000 x 2100
       pixels ... megapixels"; old: "a picture over the size limit is not refused in plain
       words" (the service's "... pixels is over the limit ...")
7      (the same for a file that is not a picture)
       test_a_file_that_is_not_a_picture_is_refused_in_plain_words; old: shows "the
       foreground is not a usable image: not a supported image (JPEG, ...): cannot identify
       image file"
8      Two quick clicks made two identical jobs
       test_fast_clicks_make_one_job_with_an_idempotency_key (two clicks and a submit); old:
       "2 jobs sent for one render"
8      Delete has no confirmation or undo
       test_delete_can_be_undone_then_happens; old: "the page has no Undo after Delete"
8      Cancelling the current job from the recent list leaves "Job ... queued." on screen
       test_axe_empty_and_rendering_states_and_a_cancel_from_the_library: no "queued" words
       on the page, the progress stays and says canceled; old: "words of a queued job after
       its cancel: ['Job ... queued.']" when the DELETE's answer comes before the stream's
       canceled update, else (a race of the old page; each happened once in three runs) "the
       progress does not say the render was canceled" (the old page hides the progress)
9      Every thumbnail is requested at once although a sprite sheet exists
       test_the_strip_comes_from_the_sprite_sheet: no /thumbnails/{k} request, the tiles
       from sprite.jpg; old: "6 thumbnails requested one by one"
10     Reopening a job doesn't restore its settings
       test_edit_these_settings_restores_the_job: frames, hold, fps, colour and the image
       back; old: "the page has no Edit these settings button"
10     Recent jobs are hard to tell apart (no picture, no file name)
       test_library_items_show_a_picture_and_the_file_name; old: "the library's entry does
       not name the file" (it reads "succeeded mp4 · vertical · in · 6 frames (...)")
10     Canceled and queued look alike
       test_each_status_has_its_own_colour: five statuses, five colours; old: "statuses that
       look alike" (queued and canceled the same)
10     (paging: "A library, not a log")
       test_the_library_pages: six a page, Older / Newer; old: "the library does not show a
       page of six" (13 entries)
11     Menu labels are cut off ("vertical (m' = m ·")
       test_menu_labels_fit; old: "menu labels cut off: axis: vertical (m' = m + n tan φ),
       ..."
11     The focus ring is about 2:1 against white
       test_the_focus_ring_has_3_to_1_contrast; old: "the focus ring is 1.88:1 against --bg"
11     The skip link goes nowhere
       test_the_skip_link_moves_focus_to_the_preview: Enter on it focuses the preview's
       section; old: "the skip link goes nowhere (BODY#)"
11     aria-live announces twice a second
       test_live_regions_are_the_announcer_and_the_banner; old: "live regions:
       [preset-note, frame-summary, general-message, progress-text, jobs-message]";
       test_announcements_at_milestones_only (the watched render, at most 5); old: "13
       announcements in 4.5 s (2.9 a second)" (19 in 7.6 s in another run)
11     A file dropped outside the two drop zones makes the browser leave the page
       test_a_file_dropped_or_pasted_anywhere_is_taken (dropped on the header; then on the
       background's place; then pasted); old: "a file dropped on the page's header (outside
       the drop zones) is not taken"
=====  ====================================================================================

The tests of "What it should be" (no numbered defect) fail on the old page too, each on its
first check: test_preview_frame_equals_the_engines (3 cases: "the page has no scrubber of the
preview's frames"), test_preview_plays_lead_skew_and_hold_at_the_frame_rate_and_loops ("the
preview plays None frames"), test_presets_are_cards_with_a_selected_state ("0 preset cards"),
test_no_layout_shift_at_820_px (0.078, over 0.05), test_dark_theme_and_reduced_motion ("no
dark theme: the screen is mostly (245, 246, 255)"), test_screenshots_of_a_finished_render
("the page has no Smooth slide"), tests/web/test_auth_page.py ("the page does not ask for an
API key"). Two pass on the old page: test_axe_finished (the issue: axe found nothing on it) and
test_the_service_reports_every_invalid_field_at_once (the service's, not the page's).
"""

from __future__ import annotations

import base64
import contextlib
import io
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
from playwright.sync_api import TimeoutError as PlaywrightTimeoutError
from playwright.sync_api import expect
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


# Helpers: they find what a person finds on the page (a file input, a field by its label, the
# Render button by its role and name, the progress bar by its role), so that a page without a
# control fails on an assertion naming it, not on a locator's timeout.

SHORT = 5_000  # ms: how long an explicit check waits for what it looks for

# Each field by the words of its label: the new page's first, then the old page's
# (f622176: "Skew frames (N1)", "Hold frames (N2)", "Axis", "Interpolation"...), so the old page
# can be driven to the check of its defect.
FIELD_LABELS = {
    "frames": r"^Skew frames",
    "hold": r"^(Held|Hold) frames",
    "lead": r"^(Background-only|Lead) frames",
    "fps": r"^Frames per second",
    "background_color": r"^Background colou?r",
    "axis": r"^(Skew|Axis)$",
    "direction": r"^(Motion|Direction)$",
    "edge": r"^Fixed edge",
    "sign": r"^(Lean|Sign)$",
    "easing": r"^(Pace|Easing)$",
    "interpolation": r"^(Edges|Interpolation)$",
    "composite": r"^(Blend|Composite)",
    "fit": r"^Fit$",
    "format": r"^Format$",
    "width": r"^Width\b",
    "height": r"^Height\b",
    "thumbnail_width": r"^Thumbnail width",
    "angles": r"^Angles",
    "transparent": r"^Transparent",
    "codec": r"^Codec$",
    "crf": r"^Quality",
    "preset": r"^Encoding speed",
}


def check(page, script: str, message: str, *, timeout: float = SHORT, actual: str = "") -> None:
    """Wait up to ``timeout`` ms for a condition of the page (a JS function); when it never
    holds, fail with ``message`` (and what ``actual``, a JS expression, says the page shows)."""
    try:
        page.wait_for_function(script, timeout=timeout)
    except PlaywrightTimeoutError:
        shown = f" (the page shows: {page.evaluate(actual)!r})" if actual else ""
        raise AssertionError(message + shown) from None


def present(locator, what: str, *, timeout: float = SHORT):
    """The first element of ``locator``, or an assertion that the page has no ``what``."""
    expect(locator.first, f"the page has no {what}").to_be_attached(timeout=timeout)
    return locator.first


def field(page, name: str):
    """The form control of the spec field ``name``, found by its label."""
    label = FIELD_LABELS[name]
    return present(page.get_by_label(re.compile(label)), f"field labelled {label!r} ({name})")


def file_input(page, which: int = 0):
    """The page's file inputs in their order: 0 the foreground (the picture), 1 the background."""
    return present(page.locator("input[type=file]").nth(which), f"file input {which + 1}")


def preview_settled(page) -> None:
    """Wait until the preview shows the current inputs (no decode or redraw outstanding). The
    old page marks nothing (no data-pending): there, once it has drawn at all."""
    page.wait_for_function(
        """() => { const c = document.getElementById('preview-canvas');
                   return c.dataset.pending === '0'
                       || (c.dataset.pending === undefined && c.dataset.source !== undefined); }"""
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
    present(page.get_by_label("Preview frame"), "scrubber of the preview's frames").fill(str(k))
    check(
        page,
        f"() => document.getElementById('preview-canvas').dataset.frame === '{k}'",
        f"the preview does not show frame {k} from its scrubber",
    )


def choose_foreground(page, path: Path) -> None:
    file_input(page, 0).set_input_files(path)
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
    """Set fields by their labels: a menu's option by value, a box's text."""
    for name, value in values.items():
        control = field(page, name)
        if control.evaluate("(el) => el.tagName") == "SELECT":
            control.select_option(str(value))
        else:
            control.fill(str(value))


def open_advanced(page) -> None:
    """Open the "Advanced" fold where the page has one (the old page shows every option)."""
    summary = page.locator("details > summary", has_text=re.compile(r"^\s*Advanced"))
    if summary.count():
        summary.first.evaluate("(s) => { s.parentElement.open = true; }")


def render_button(page):
    return page.get_by_role("button", name=re.compile(r"^Render"))


def progress_bar(page):
    """The progress bar by its role (hidden or not: the new page hides it once done)."""
    return page.get_by_role("progressbar", include_hidden=True)


def wait_final(page, timeout: float = 60_000) -> str:
    page.wait_for_function(
        "() => ['succeeded', 'failed', 'canceled']"
        ".includes(document.getElementById('progress-panel').dataset.status)",
        timeout=timeout,
    )
    return page.locator("#progress-panel").get_attribute("data-status")


def library_item(page, job_id: str):
    """The library's entry of a job (both pages mark it with its id)."""
    return page.locator(f"#job-list [data-job-id='{job_id}']")


def item_button(item, name: str):
    """An entry's button by the start of its name (Open, Cancel, Delete)."""
    return present(item.get_by_role("button", name=re.compile(f"^{name}")), f"{name} button")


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


# The page is ready once its script has drawn the preview once (both pages mark the source).
READY = "() => document.getElementById('preview-canvas')?.dataset.source !== undefined"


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
    page.wait_for_function(READY)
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
    # Where focus goes: does it land on (or in) what holds the progress bar?
    page.evaluate(
        """() => { window.focused = []; document.addEventListener('focusin', (e) =>
              window.focused.push(e.target.matches('[role=progressbar], progress')
                  || !!e.target.querySelector('[role=progressbar], progress'))); }"""
    )
    # Three submits as fast as they come: two clicks and the form's own submit (Enter).
    button.evaluate("(b) => { b.click(); b.click(); b.form.requestSubmit(); }")
    progress_bar(page).first.wait_for(state="attached")
    status = wait_final(page)
    focus_after_submit = page.evaluate("window.focused.some(Boolean)")
    job_id = current_job_id(page)
    page.get_by_label("Frame 6 of 6").wait_for()  # the strip's last frame, by its name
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
    assert len(finished["posts"]) == 1, f"{len(finished['posts'])} jobs sent for one render"
    assert finished["posts"][0].get("idempotency-key")
    page = finished["page"]
    listed = page.request.get(f"{server_url}/v1/jobs?limit=100").json()["items"]
    assert [j["id"] for j in listed if j["foreground_name"] == "chelsea.png"] == [
        finished["job_id"]
    ]


# Defect 3: focus moves to the progress on submit and to the result at the end; the strip is
# one Tab stop with the arrow keys inside.


def test_focus_follows_the_render(finished):
    page = finished["page"]
    assert finished["focus_after_submit"], "focus did not move to the progress on Render"
    assert page.evaluate("document.activeElement.id") == "result-panel", (
        "focus is not on the result at the end: "
        + page.evaluate("document.activeElement.tagName + '#' + document.activeElement.id")
    )


def test_the_frame_strip_is_one_tab_stop_with_arrow_keys(finished):
    page = finished["page"]
    strip = page.locator("#thumb-strip")
    tabbable = page.evaluate(
        """() => [...document.querySelectorAll('#thumb-strip, #thumb-strip *')]
              .filter((el) => el.tabIndex >= 0).length"""
    )
    assert tabbable == 1, f"the frame strip has {tabbable} Tab stops"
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
    item_button(library_item(page, finished["job_id"]), "Open").click()
    page.wait_for_function("() => document.getElementById('result-video').readyState >= 2")
    # frames 4, hold 2, in: frame 3 (the skew at 0 degrees) shows the whole picture.
    check(
        page,
        "() => Math.abs(document.getElementById('result-video').currentTime - 3.5 / 12) < 0.01",
        "the video at rest is not on the poster frame (frame 4 of 6, t = 3.5 / 12 s)",
        actual="'currentTime ' + document.getElementById('result-video').currentTime",
    )
    video = page.locator("#result-video")
    assert video.evaluate("(v) => v.paused && v.loop")
    present(page.get_by_role("button", name="Previous frame"), "Previous frame button").click()
    page.wait_for_function(
        "() => Math.abs(document.getElementById('result-video').currentTime - 2.5 / 12) < 0.01"
    )
    present(page.get_by_role("button", name="Next frame"), "Next frame button").click()
    present(page.get_by_label("Playback speed"), "playback speed").select_option("0.5")
    assert video.evaluate("(v) => v.playbackRate") == 0.5
    loop = present(page.get_by_role("button", name="Loop"), "Loop button")
    loop.click()
    assert not video.evaluate("(v) => v.loop")
    loop.click()
    assert present(page.get_by_role("button", name="Full screen"), "Full screen").is_enabled()
    with page.expect_download() as download:
        page.get_by_role("link", name=re.compile("^Download")).click()
    assert download.value.suggested_filename == "chelsea-overture.mp4"
    assert Path(download.value.path()).stat().st_size > 0


def test_the_video_poster_is_the_whole_picture(finished):
    """The job's poster (links.poster, by its signed link: the page uses the job's
    signed_links for every medium): the whole picture, never the background alone."""
    page = finished["page"]
    poster = page.locator("#result-video").get_attribute("poster")
    assert poster, "the video has no poster"
    assert poster.split("?")[0].endswith(f"/v1/jobs/{finished['job_id']}/poster")
    picture = np.asarray(
        Image.open(io.BytesIO(page.request.get(poster).body())).convert("RGB")
    ).astype(int)
    background = np.abs(picture - np.array([0x20, 0x28, 0x30])).sum(axis=-1) < 24
    assert background.mean() < 0.5, f"the poster is {background.mean():.0%} background"


# Defect 9: the strip is drawn from the sprite sheet, not one request per frame.


def test_the_strip_comes_from_the_sprite_sheet(finished):
    page = finished["page"]
    thumbs = [u for u in finished["requests"] if re.search(r"/thumbnails/\d+$", u)]
    # (the poster has its own link)
    assert thumbs == [], f"{len(thumbs)} thumbnails requested one by one"
    assert page.locator("#thumb-strip").get_attribute("data-source") == "sprite"
    # The sheet itself was fetched (the page's requests, seen by the browser's network; the
    # resource timing buffer of a long-lived page may be full).
    deadline = time.monotonic() + 15
    while not any("/sprite.jpg" in u for u in finished["requests"]):
        assert time.monotonic() < deadline, "the sprite sheet was never fetched"
        time.sleep(0.2)  # polling interval of the request condition
    tile = page.get_by_role("option", name="Frame 2 of 6")
    assert "sprite.jpg" in tile.evaluate("(t) => t.style.backgroundImage")


# Defect 5: the percentage (progressbar, title) at the end.


def test_progress_has_a_percentage_in_the_bar_and_the_title(finished):
    page = finished["page"]
    bar = progress_bar(page)
    assert bar.count() == 1, "the page has no progress bar"
    assert bar.get_attribute("aria-valuenow") == "100", "the progress bar gives no percentage"
    check(
        page,
        "() => document.title.startsWith('Done')",
        "the tab title does not say the render is done",
        actual="document.title",
    )
    assert page.locator("#progress-percent").text_content() == "100%"


# Defect 10: the library shows a picture, the file name, a status of its own colour; "Edit
# these settings" restores the spec and the images.


def test_library_items_show_a_picture_and_the_file_name(finished):
    page = finished["page"]
    item = library_item(page, finished["job_id"])
    item.wait_for()
    expect(item, "the library's entry does not name the file").to_contain_text(
        "chelsea.png", timeout=SHORT
    )
    assert item.locator(".job-name").text_content() == "chelsea.png"
    picture = present(item.locator("img"), "picture in the library's entry")
    picture.scroll_into_view_if_needed()  # loaded lazily, when in view
    picture.evaluate(
        "(i) => i.complete && i.naturalWidth ? true"
        " : new Promise((ok, no) => { i.onload = () => ok(true); i.onerror = no; })"
    )
    assert picture.evaluate("(i) => i.naturalWidth > 0")
    assert item.locator(".status").text_content() == "Done"


def test_each_status_has_its_own_colour(page):
    colours = page.evaluate(
        """() => Object.fromEntries(['queued', 'running', 'succeeded', 'failed', 'canceled']
              .map((s) => { const e = document.createElement('span');
                  e.className = `status status-${s}`; document.body.append(e);
                  const c = getComputedStyle(e).color; e.remove(); return [s, c]; }))"""
    )
    assert len(set(colours.values())) == 5, f"statuses that look alike: {colours}"


def test_edit_these_settings_restores_the_job(finished):
    page = finished["page"]
    fill(page, frames=9)
    present(
        page.get_by_role("button", name="Edit these settings"), "Edit these settings button"
    ).click()
    assert field(page, "frames").input_value() == "4"
    assert field(page, "hold").input_value() == "2"
    assert field(page, "fps").input_value() == "12"
    assert field(page, "background_color").input_value() == "#202830"
    assert page.locator("#foreground-name").text_content() == "chelsea.png"


def test_axe_finished(finished):
    axe_check(finished["page"], "finished")


# Defect 6: every invalid field at once, in the browser before any upload; a sane summary.


def test_the_frame_summary_never_adds_up_invalid_numbers(page, images):
    choose_foreground(page, images["foreground"])
    fill(page, frames=1, hold=-1, fps=0)
    summary = page.locator("#frame-summary")
    check(
        page,
        "() => !document.getElementById('frame-summary').textContent.includes('-1')",
        "the frame summary adds up the invalid numbers",
        actual="document.getElementById('frame-summary').textContent",
    )
    assert "need" in summary.text_content()


def test_every_invalid_field_is_reported_at_once_without_an_upload(make_page, images):
    page = make_page(1440, 900)
    posts = []
    page.on("request", lambda r: posts.append(r.url) if r.method == "POST" else None)
    choose_foreground(page, images["foreground"])
    fill(page, frames=1, hold=-1, fps=0)
    render_button(page).click()
    check(
        page,
        "() => document.querySelectorAll('[aria-invalid=true]').length > 0",
        "no field is marked invalid",
    )
    assert posts == [], "the page uploaded before checking the fields"
    summary = present(page.locator("#error-summary"), "summary of the errors")
    summary.wait_for()
    assert page.evaluate("document.activeElement.id") == "error-summary"
    texts = {f: page.locator(f"#error-{f}").text_content() for f in ("frames", "hold", "fps")}
    assert "Skew frames must be a whole number from 2 to 2000" in texts["frames"]
    assert "Held frames must be a whole number from 0" in texts["hold"]
    assert "Frames per second must be a number from 0.01 to 240" in texts["fps"]
    for name in ("frames", "hold", "fps"):
        assert field(page, name).get_attribute("aria-invalid") == "true"
    assert summary.locator("li").count() == 3
    axe_check(page, "error")


def post_job(page, server_url: str, foreground: Path, name: str, spec: dict):
    """POST /v1/jobs from the page's context (its cookies and origin): ``foreground``'s
    bytes under the file name ``name``, and the spec; the answer."""
    return page.request.post(
        f"{server_url}/v1/jobs",
        multipart={
            "foreground": {
                "name": name,
                "mimeType": "image/png",
                "buffer": foreground.read_bytes(),
            },
            "spec": json.dumps(spec),
        },
    )


def test_the_service_reports_every_invalid_field_at_once(page, images, server_url):
    answer = post_job(
        page, server_url, images["foreground"], "f.png", {"frames": 1, "hold": -1, "fps": 0}
    )
    assert answer.status == 422
    assert {e["field"] for e in answer.json()["errors"]} == {"frames", "hold", "fps"}


# Defect 7: the service's refusals in plain words, at the field.


def test_a_field_out_of_range_is_refused_in_plain_words(make_page, images):
    page = make_page(1440, 900)
    choose_foreground(page, images["foreground"])
    open_advanced(page)
    fill(page, thumbnail_width=8)
    render_button(page).click()
    check(
        page,
        "() => document.getElementById('error-thumbnail_width').textContent.trim() !== ''",
        "the thumbnail width of 8 is not refused at its field",
    )
    text = page.locator("#error-thumbnail_width").text_content()
    assert "Thumbnail width must be a whole number of pixels from 16 to 1024" in text, text
    assert "thumbnail_width" not in text and "integer" not in text, text


def test_a_file_that_is_not_a_picture_is_refused_in_plain_words(make_page, images):
    page = make_page(1440, 900)
    file_input(page, 0).set_input_files(images["bad"])
    render_button(page).click()
    words = "() => document.getElementById('error-foreground').textContent"
    check(
        page,
        "() => document.getElementById('error-foreground').textContent.includes('not a picture')",
        "a file that is not a picture is not refused in plain words",
        actual=f"({words})()",
    )
    error = page.locator("#error-foreground")
    assert "is not a picture the service can read" in error.text_content()


def test_a_picture_too_large_is_refused_in_plain_words(make_page, images):
    page = make_page(1440, 900)
    choose_foreground(page, images["huge"])
    render_button(page).click()
    words = "() => document.getElementById('error-foreground').textContent"
    check(
        page,
        "() => document.getElementById('error-foreground').textContent.includes('megapixels')",
        "a picture over the size limit is not refused in plain words",
        timeout=30_000,  # the upload of 4000 x 2100 pixels
        actual=f"({words})()",
    )
    text = page.locator("#error-foreground").text_content()
    assert "The video would be 4000 × 2100 pixels" in text and "pixels is over" not in text
    assert page.locator("#progress-panel").is_hidden()


# Defect 11: labels that fit, a visible focus ring, a skip link that goes somewhere, quiet
# announcements (also the watched render's), and a file dropped anywhere is taken.


def test_menu_labels_fit(make_page):
    page = make_page(1440, 900)
    open_advanced(page)
    cut = page.evaluate(
        """() => { const c = document.createElement('canvas').getContext('2d');
            return [...document.querySelectorAll('form select')].flatMap((s) => {
              c.font = getComputedStyle(s).font;
              const room = s.clientWidth - 34;  // padding and the arrow
              return [...s.options].filter((o) => c.measureText(o.text).width > room)
                                   .map((o) => `${s.name}: ${o.text}`); }); }"""
    )
    assert cut == [], f"menu labels cut off: {cut}"


def test_the_skip_link_moves_focus_to_the_preview(make_page):
    page = make_page(1440, 900)
    page.keyboard.press("Tab")
    link = page.evaluate(
        "() => { const el = document.activeElement;"
        " return el.tagName === 'A' ? el.textContent.trim() : el.tagName; }"
    )
    assert link.startswith("Skip"), f"the first Tab stop is not a skip link: {link}"
    page.keyboard.press("Enter")
    landed = page.evaluate(
        "() => { const el = document.activeElement; return el.tagName + '#' + el.id; }"
    )
    assert not landed.startswith("A#") and landed != "BODY#", (
        f"the skip link goes nowhere ({landed})"
    )
    assert landed == "SECTION#stage", landed


def test_the_focus_ring_has_3_to_1_contrast(make_page):
    page = make_page(1440, 900)
    page.keyboard.press("Tab")  # the skip link
    page.keyboard.press("Tab")
    ring = page.evaluate(
        "() => { const s = getComputedStyle(document.activeElement);"
        " return [s.outlineStyle, s.outlineWidth, s.outlineColor]; }"
    )
    assert ring[0] == "solid" and float(ring[1].rstrip("px")) >= 2, ring
    # The ring is drawn 2 px outside the control: over the page or a panel.
    for background in ("--bg", "--panel"):
        colour = page.evaluate(
            f"getComputedStyle(document.documentElement).getPropertyValue('{background}')"
        )
        ratio = contrast(css_rgb(ring[2]), hex_rgb(colour))
        assert ratio >= 3, f"the focus ring is {ratio:.2f}:1 against {background} {colour}"


def test_live_regions_are_the_announcer_and_the_banner(make_page):
    page = make_page(1440, 900)
    live = page.evaluate(
        "[...document.querySelectorAll('[aria-live], [role=status], [role=alert]')]"
        ".map((e) => e.id)"
    )
    assert set(live) <= {"announcer", "connection-banner"}, f"live regions: {live}"


def test_a_file_dropped_or_pasted_anywhere_is_taken(make_page, images):
    page = make_page(1440, 900)
    drop_file(page, "header", images["foreground"])
    check(
        page,
        "() => document.getElementById('preview-canvas').dataset.source === 'foreground'",
        "a file dropped on the page's header (outside the drop zones) is not taken",
    )
    assert page.url.split("#")[0].endswith("/")  # still the page, not the dropped file
    assert page.locator("#foreground-name").text_content() == "foreground.png"
    drop_file(page, "div:has(> input[type=file][name=background])", images["background"])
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


@pytest.mark.exclusive  # the frame rate is the page's, with no other test running beside it
def test_preview_plays_lead_skew_and_hold_at_the_frame_rate_and_loops(page, images):
    choose_foreground(page, images["foreground"])
    fill(page, frames=3, hold=2, lead=2, fps=20)
    preview_settled(page)
    frames = page.locator("#preview-canvas").get_attribute("data-frames")
    assert frames == "7", f"the preview plays {frames} frames, not lead 2 + skew 3 + hold 2"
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
    assert cards.count() >= 4, f"{cards.count()} preset cards"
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
    assert field(page, "frames").input_value() == "7"
    assert "10 frames in all" in page.locator("#frame-summary").text_content()
    assert not page.locator("#advanced").evaluate("(d) => d.open")
    assert field(page, "sign").is_hidden()
    # Render is in reach wherever the page is scrolled to, the Advanced fold open or not.
    page.locator("#advanced summary").click()
    for y in (0, 10_000):
        page.evaluate(f"window.scrollTo(0, {y})")
        box = render_button(page).bounding_box()
        assert box and box["y"] >= 0 and box["y"] + box["height"] <= 900, (y, box)


# Defect 2 and the phone: the preview first, Render in reach, the progress in view after it.


def test_phone_shows_the_preview_first_and_render_in_reach(browser, server_url, page_errors):
    page = new_page(browser, server_url, page_errors, width=375, height=812)
    preview = page.locator("#preview-canvas").bounding_box()
    form = page.locator("form").first.bounding_box()
    assert preview["y"] < form["y"], f"the preview (y {preview['y']}) is under the form ({form})"
    page.mouse.wheel(0, 2000)
    box = render_button(page).bounding_box()
    assert box["y"] >= 0 and box["y"] + box["height"] <= 812, box
    page.context.close()


def test_phone_progress_in_view_after_render(browser, server_url, images, page_errors):
    page = new_page(browser, server_url, page_errors, width=375, height=812)
    choose_foreground(page, images["foreground"])
    # a render that lasts while the bar is looked at: a 2-frame one could finish (and the bar
    # give way to the result) before the check, and failed so under load
    fill(page, frames=WATCHED_FRAMES, hold=0)
    render_button(page).click()
    expect(progress_bar(page).first, "no progress bar after Render").to_be_visible()
    check(
        page,
        """() => { const bar = document.querySelector('[role=progressbar], progress')
                       .getBoundingClientRect();
                   const render = [...document.querySelectorAll('button')]
                       .find((b) => b.textContent.startsWith('Render')).getBoundingClientRect();
                   return bar.top >= 0 && bar.bottom <= Math.min(innerHeight, render.top); }""",
        "the progress bar is not in view (above the Render button) after Render",
        actual="JSON.stringify(document.querySelector('[role=progressbar], progress')"
        ".getBoundingClientRect())",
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
    # What the eye sees: most of the screen is dark (a transparent body is not black).
    shot = np.asarray(Image.open(io.BytesIO(page.screenshot())).convert("RGB"))
    median = tuple(int(v) for v in np.median(shot.reshape(-1, 3), axis=0))
    assert relative_luminance(median) < 0.05, f"no dark theme: the screen is mostly {median}"
    assert page.locator("#preview-canvas").get_attribute("data-playing") == "false"
    axe_check(page, "empty (dark)")
    page.context.close()


# Defect 8: cancelling the current job from the library leaves no stale "queued" words.


def test_axe_empty_and_rendering_states_and_a_cancel_from_the_library(page, images, server_url):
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
    job_id = current_job_id(page)
    item_button(library_item(page, job_id), "Cancel").click()
    assert wait_job(page, server_url, job_id, timeout=30)["status"] == "canceled"
    # The library shows it canceled: the page has taken the cancel in.
    library_item(page, job_id).locator(".status-canceled").wait_for()
    shown = page.locator("body").inner_text()
    stale = re.findall(r"[^\n]*\bqueued\b[^\n]*", shown, flags=re.IGNORECASE)
    assert stale == [], f"words of a queued job after its cancel: {stale}"
    # One consistent cancel: the progress (where the bar is) stays and says it, as its own
    # Cancel button does.
    check(
        page,
        """() => { const panel = document.querySelector('[role=progressbar], progress')
                       ?.closest('section');
                   return !!panel && !panel.hidden && /canceled/i.test(panel.innerText); }""",
        "the progress does not say the render was canceled",
    )


# Defects 5 and 11: a render of a few seconds, watched from the submit to the end: what the
# progress said, what the live regions announced, what the tab title was.

WATCH = """() => {
    const seen = {texts: [], live: [], titles: [document.title]};
    window.seen = seen;
    const last = new Map();
    const record = () => {
        if (document.title !== seen.titles.at(-1)) seen.titles.push(document.title);
        const bar = document.querySelector('[role=progressbar], progress');
        const panel = bar?.closest('section');
        const text = panel && !panel.hidden ? panel.innerText.replace(/\\s+/g, ' ').trim() : '';
        if (text && text !== seen.texts.at(-1)) seen.texts.push(text);
        const live = '[aria-live]:not([aria-live=off]), [role=status], [role=alert]';
        for (const region of document.querySelectorAll(live)) {
            const words = region.hidden ? '' : region.textContent.replace(/\\s+/g, ' ').trim();
            if (words && words !== last.get(region)) seen.live.push([region.id, words]);
            last.set(region, words);
        }
    };
    new MutationObserver(record).observe(document.documentElement,
        {subtree: true, childList: true, characterData: true, attributes: true});
}"""


@pytest.fixture(scope="module")
def watched(browser, server_url, images):
    errors: list[str] = []
    page = new_page(browser, server_url, errors)
    choose_foreground(page, images["picture"])
    open_advanced(page)
    fill(page, frames=WATCHED_FRAMES, hold=0, width=640, height=426, format="mp4")
    page.evaluate(WATCH)
    started = time.monotonic()
    render_button(page).click()
    status = wait_final(page, 120_000)
    seconds = time.monotonic() - started
    seen = page.evaluate("window.seen")
    yield {"page": page, "status": status, "seconds": seconds, **seen}
    page.context.close()
    assert not errors, errors


WATCHED_FRAMES = 480  # a few seconds of rendering: several progress updates (one each 0.5 s)


def test_the_eta_never_says_about_less_than_a_second(watched):
    assert watched["status"] == "succeeded"
    assert watched["seconds"] >= 2, f"the render took {watched['seconds']:.1f} s: too short"
    texts = watched["texts"]
    assert [t for t in texts if "less than a second" in t] == [], texts


def test_the_progress_shows_a_percentage_and_the_time_left(watched):
    texts = watched["texts"]
    assert any(re.search(r"\b\d{1,3}%", t) for t in texts), f"no percentage shown: {texts}"
    assert any(" left" in t for t in texts), f"no time left shown: {texts}"


def test_the_tab_title_shows_the_progress(watched):
    titles = watched["titles"]
    assert any(re.match(r"\d{1,3}% ", t) for t in titles), f"tab titles: {titles}"


def test_announcements_at_milestones_only(watched):
    live = watched["live"]
    rate = len(live) / watched["seconds"]
    said = f"{len(live)} announcements in {watched['seconds']:.1f} s ({rate:.1f} a second)"
    assert len(live) <= 5, f"{said}: {live}"


def test_delete_can_be_undone_then_happens(page, images, server_url):
    answer = post_job(
        page,
        server_url,
        images["foreground"],
        "undo-me.png",
        {"frames": 2, "hold": 0, "thumbnail_width": 32},
    )
    job_id = answer.json()["id"]
    assert wait_job(page, server_url, job_id)["status"] == "succeeded"
    page.reload()
    item = library_item(page, job_id)
    item_button(item, "Delete").click()
    item.wait_for(state="detached")
    present(page.get_by_role("button", name="Undo"), "Undo after Delete").click()
    item.wait_for()
    assert page.request.get(f"{server_url}/v1/jobs/{job_id}").status == 200
    item_button(item, "Delete").click()
    page.wait_for_function("() => !document.getElementById('toast').hidden")
    deadline = time.monotonic() + 15
    while page.request.get(f"{server_url}/v1/jobs/{job_id}").status != 404:
        assert time.monotonic() < deadline, "the delete was never sent"
        time.sleep(0.25)  # polling interval of the 404 condition


def test_keyboard_only_flow(page, images):
    """Tab and Enter alone: choose a preset, set the frames, render, reach the result."""
    file_input(page, 0).set_input_files(images["foreground"])  # the OS picker's part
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
    tab_to("el.name === 'frames'")
    page.keyboard.press("Control+A")
    page.keyboard.type("3")
    tab_to("el.type === 'submit'")
    page.keyboard.press("Enter")
    assert wait_final(page) == "succeeded"
    focused = page.evaluate("document.activeElement.tagName + '#' + document.activeElement.id")
    assert focused == "SECTION#result-panel", f"focus at the end of the render: {focused}"
    tab_to("el.id === 'play-toggle'")
    tab_to("el.id === 'thumb-strip'")
    page.keyboard.press("Home")
    page.keyboard.press("ArrowRight")
    assert (
        page.get_by_role("option", name=re.compile("Frame 2 of")).get_attribute("aria-selected")
        == "true"
    )


# Defect 1: an outage is said, the reconnection says what happened, the library comes back by
# itself; a cancel pressed in it is kept and sent. (The service process is really stopped.)


def start_long_render(page) -> str:
    """Render 1900 frames of 1280 x 720 (minutes of work) and wait for it to run; its id."""
    open_advanced(page)
    fill(page, frames=1900, hold=0, width=1280, height=720)
    render_button(page).click()
    page.wait_for_function(
        "() => document.getElementById('progress-panel').dataset.status === 'running'",
        timeout=60_000,
    )
    return current_job_id(page)


@contextlib.contextmanager
def long_render_on_its_own_service(browser, images, tmp_path, page_errors):
    """A service of this test's own (it is really stopped and started again) and a page
    rendering :func:`start_long_render` on it: ``(service, page, job_id)``."""
    service = ServiceProcess(tmp_path / "data", dict(FAST_RECOVERY), tmp_path)
    service.start()
    try:
        page = new_page(browser, service.url, page_errors)
        choose_foreground(page, images["foreground"])
        yield service, page, start_long_render(page)
        page.context.close()
    finally:
        service.stop()


@pytest.mark.exclusive  # the 5 s are the page's, not those of a machine running other tests
def test_an_outage_is_said_within_5_s(browser, images, tmp_path, page_errors):
    with long_render_on_its_own_service(browser, images, tmp_path, page_errors) as (
        service,
        page,
        job_id,
    ):
        service.stop()
        stopped = time.monotonic()
        banner = page.get_by_role("alert")
        expect(banner, "no alert within 5 s of the outage").to_be_visible(timeout=5_000)
        assert time.monotonic() - stopped < 5
        assert "Connection lost, retrying" in banner.text_content()
        service.start()
        check(
            page,
            "() => document.getElementById('connection-text').textContent"
            ".startsWith('Connection back')",
            "the page does not say the connection is back",
            timeout=30_000,
        )
        # The library lists the job again by itself (no Refresh pressed).
        check(
            page,
            f"""() => !/could not|cannot be reached/i.test(
                          document.getElementById('jobs-message').textContent)
                      && !!document.querySelector("#job-list [data-job-id='{job_id}']")""",
            "the library does not list the jobs again by itself",
            timeout=15_000,
        )
        item_button(library_item(page, job_id), "Cancel").click()
        assert wait_final(page, 30_000) == "canceled"


def test_the_reconnection_says_what_happened_to_the_render(browser, images, tmp_path, page_errors):
    with long_render_on_its_own_service(browser, images, tmp_path, page_errors) as (
        service,
        page,
        job_id,
    ):
        failed: list[str] = []
        page.on("requestfailed", lambda r: failed.append(r.url))
        # The service stops (its worker gives the job back) and, once the page has met the
        # outage (a request of its failed), comes back.
        service.stop()
        deadline = time.monotonic() + 15
        while not failed:
            assert time.monotonic() < deadline, "the page asked nothing of the stopped service"
            page.wait_for_timeout(200)  # polling interval of the failed-request condition
        service.start()
        check(
            page,
            "() => /queued again|started again from frame 0/.test(document.body.innerText)",
            "the page does not say what happened to the render in the outage (queued again, "
            "started again from frame 0)",
            timeout=30_000,
        )
        service.client.delete(f"/v1/jobs/{job_id}")  # the worker is free for the next test


def test_a_cancel_pressed_in_an_outage_is_sent_when_the_service_is_back(
    browser, images, tmp_path, page_errors
):
    with long_render_on_its_own_service(browser, images, tmp_path, page_errors) as (
        service,
        page,
        job_id,
    ):
        service.stop()
        # The progress's own Cancel button, pressed while the service is away.
        cancel = page.get_by_role("button", name=re.compile(r"^Cancel this"))
        present(cancel, "Cancel button in the progress").click()
        service.start()
        # Sent when the service answers again: the job ends canceled, not rendered again.
        deadline = time.monotonic() + 30
        while (job := service.job(job_id))["status"] not in FINAL:
            if time.monotonic() > deadline:
                break
            time.sleep(0.25)  # polling interval of the status condition
        assert job["status"] == "canceled", f"the cancel was dropped: the job is {job['status']}"
        assert wait_final(page, 30_000) == "canceled"
        assert "cancel was sent" in page.locator("#connection-text").text_content()
        axe_check(page, "after the outage")


def test_the_library_lists_its_jobs_again_by_itself_after_an_outage(
    browser, images, tmp_path, page_errors
):
    with long_render_on_its_own_service(browser, images, tmp_path, page_errors) as (
        service,
        page,
        job_id,
    ):
        service.stop()
        # The library's Cancel, pressed while the service is away, has the list asked for.
        item_button(library_item(page, job_id), "Cancel").click()
        message = "() => document.getElementById('jobs-message').textContent"
        check(
            page,
            f"() => /could not|cannot be reached/i.test(({message})())",
            "the library does not say it cannot list the jobs while the service is away",
            timeout=10_000,
            actual=f"({message})()",
        )
        service.start()
        check(
            page,
            f"""() => !/could not|cannot be reached/i.test(({message})())
                      && !!document.querySelector("#job-list [data-job-id='{job_id}']")""",
            "the library still cannot list the jobs with the service back (no Refresh pressed)",
            timeout=30_000,
            actual=f"({message})()",
        )


def test_screenshots_of_a_finished_render(browser, server_url, images, page_errors):
    """The README's pictures: a finished render at 1440 x 900 and on a 375 x 812 phone
    (test-output/web/; with OVERTURE_UPDATE_SCREENSHOT=1 also docs/screenshots/)."""
    page = new_page(browser, server_url, page_errors)
    choose_foreground(page, REPO / "examples" / "garden.jpg")
    present(page.get_by_role("button", name=re.compile("^Smooth slide")), "Smooth slide").click()
    fill(page, frames=12, hold=6, fps=12, background_color="#1d2733")
    render_button(page).click()
    assert wait_final(page) == "succeeded"
    page.wait_for_function("() => document.getElementById('result-video').readyState >= 2")
    job_id = current_job_id(page)
    page.get_by_label("Frame 18 of 18").wait_for()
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


# Defect 10: the library pages (six at a time), with the file names.


def test_the_library_pages(page, images, server_url):
    for k in range(7):
        answer = post_job(
            page,
            server_url,
            images["foreground"],
            f"page-{k}.png",
            {"frames": 2, "hold": 0, "thumbnail_width": 16},
        )
        assert answer.status == 202, answer.text()
    page.reload()
    check(
        page,
        "() => document.querySelectorAll('#job-list > li').length === 6",
        "the library does not show a page of six",
        actual="document.querySelectorAll('#job-list > li').length + ' entries'",
    )
    first = page.locator("#job-list .job-name").all_text_contents()
    assert first[:6] == [f"page-{k}.png" for k in range(6, 0, -1)], first
    assert page.get_by_role("button", name="Newer").is_hidden()
    page.get_by_role("button", name="Older").click()
    page.wait_for_function("() => document.getElementById('library').dataset.page === '2'")
    page.wait_for_function("() => document.querySelectorAll('#job-list .job-name').length > 0")
    second = page.locator("#job-list .job-name").all_text_contents()
    assert second[0] == "page-0.png" and not set(first) & set(second)
    page.get_by_role("button", name="Newer").click()
    page.wait_for_function("() => document.getElementById('library').dataset.page === '1'")
    assert page.locator("#job-list .job-name").all_text_contents()[:6] == first[:6]
