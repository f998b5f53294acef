"""The page's form takes every output option and sequences, and "Edit these settings" brings
a job's images back from the service (issue 14), in Debian's chromium against the real
``overture serve``.

- Codec, quality (CRF) and encoding speed sit in the Advanced fold, offering only what the
  chosen format allows (GET /v1/formats, the engine's table); the job's stored spec has the
  choice and the video decodes with that codec; a bad CRF is reported in the label's words,
  in the browser and from the service alike.
- Several images make a sequence (chosen at once, added, reordered, removed); the preview
  plays the whole of it and the video has its frame count.
- A fresh tab that reopens a finished job from the library gets its spec AND its images back.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from decoded import decode_rgba, probe
from PIL import Image

from .test_browser import (
    axe_check,
    choose_foreground,
    current_job_id,
    fill,
    new_page,
    open_advanced,
    preview_settled,
    render_button,
    wait_final,
)

pytestmark = pytest.mark.browser


def options_of(page, name: str) -> list[str]:
    return page.locator(f"#f-{name} option").evaluate_all("(os) => os.map((o) => o.value)")


def field_shown(page, name: str) -> bool:
    return page.locator(f"#f-{name}").is_visible() and page.locator(f"#f-{name}").is_enabled()


def cut_options(page, *names: str) -> list[str]:
    """Options of the selects whose words do not fit their control (as test_browser checks
    every select of the form at rest)."""
    return page.evaluate(
        """(ids) => { const c = document.createElement('canvas').getContext('2d');
            return ids.flatMap((id) => { const s = document.getElementById(id);
              c.font = getComputedStyle(s).font;
              const room = s.clientWidth - 34;
              return [...s.options].filter((o) => c.measureText(o.text).width > room)
                                   .map((o) => `${id}: ${o.text}`); }); }""",
        [f"f-{name}" for name in names],
    )


def formats_loaded(page) -> None:
    page.wait_for_function("() => document.querySelectorAll('#f-codec option').length > 0")


def posts_of(page) -> list[str]:
    posts: list[str] = []
    page.on(
        "request",
        lambda r: posts.append(r.url) if r.method == "POST" and "/v1/jobs" in r.url else None,
    )
    return posts


def download(page, server_url: str, job: dict, path: Path) -> Path:
    answer = page.request.get(f"{server_url}{job['links']['video']}")
    assert answer.status == 200
    path.write_bytes(answer.body())
    return path


def test_codec_quality_and_speed_follow_the_format_and_reach_the_video(
    page, images, server_url, tmp_path
):
    open_advanced(page)
    formats_loaded(page)
    listed = {f["name"]: f for f in page.request.get(f"{server_url}/v1/formats").json()["items"]}
    # mp4: three codecs, a crf and presets.
    assert options_of(page, "codec") == [c["name"] for c in listed["mp4"]["codecs"]]
    assert page.locator("#f-codec").is_enabled()
    assert field_shown(page, "crf") and field_shown(page, "preset")
    assert page.locator("#hint-crf").text_content() == "0 to 51; empty for the default (20)"
    # webm: VP9 alone (offered, not to choose), a crf of 0..63, no presets.
    fill(page, format="webm")
    assert options_of(page, "codec") == ["vp9"]
    assert not page.locator("#f-codec").is_enabled()
    assert field_shown(page, "crf") and not field_shown(page, "preset")
    assert page.locator("#f-crf").get_attribute("max") == "63"
    # gif: neither crf nor preset.
    fill(page, format="gif")
    assert not field_shown(page, "crf") and not field_shown(page, "preset")
    axe_check(page, "gif: the encoding fields hidden")
    # mp4 again, with av1: its own crf range and numbered presets.
    fill(page, format="mp4", codec="av1")
    assert page.locator("#f-crf").get_attribute("max") == "63"
    assert options_of(page, "preset") == ["", *[str(p) for p in range(14)]]
    assert cut_options(page, "codec", "preset") == []
    fill(page, codec="hevc", crf=30, preset="ultrafast")
    assert cut_options(page, "codec", "preset") == []
    axe_check(page, "mp4 with hevc, a crf and a preset")

    choose_foreground(page, images["foreground"])
    fill(page, frames=3, hold=1, fps=12)
    render_button(page).click()
    assert wait_final(page, timeout=90_000) == "succeeded"
    job = page.request.get(f"{server_url}/v1/jobs/{current_job_id(page)}").json()
    assert (job["spec"]["codec"], job["spec"]["crf"], job["spec"]["preset"]) == (
        "hevc",
        30,
        "ultrafast",
    )
    video = download(page, server_url, job, tmp_path / "hevc.mp4")
    stream = probe(video)
    assert (stream.codec, stream.tag) == ("hevc", "hvc1")
    assert len(decode_rgba(video)) == 4


def test_a_bad_crf_is_reported_in_the_labels_words_in_the_browser_and_from_the_service(
    page, images
):
    posts = posts_of(page)
    open_advanced(page)
    formats_loaded(page)
    choose_foreground(page, images["foreground"])
    fill(page, crf=70, frames=1)
    render_button(page).click()
    summary = page.locator("#error-summary")
    summary.wait_for()
    texts = summary.locator("li").all_text_contents()
    crf_text = (
        "Quality (CRF, lower is better) must be a whole number from 0 to 51 for H.264, "
        "or empty for the default (20)."
    )
    assert crf_text in texts
    assert any(t.startswith("Skew frames must be") for t in texts)  # every field at once
    assert page.locator("#error-crf").text_content() == crf_text
    assert page.locator("#f-crf").get_attribute("aria-invalid") == "true"
    assert posts == []  # checked before any upload
    axe_check(page, "a bad crf")
    # The service's refusal of the same field reads the same (its problem+json mapped).
    mapped = page.evaluate(
        """async () => {
            const form = await import('/static/form.js');
            return form.plainMessage(
                {field: 'crf', message: 'crf for libsvtav1 must be an integer 0..63'},
                {type: 'https://overture.dev/problems/validation-error', status: 422},
                {format: 'mp4', codec: 'av1'});
        }"""
    )
    assert mapped == (
        "Quality (CRF, lower is better) must be a whole number from 0 to 63 for AV1, "
        "or empty for the default (32)."
    )


def sequence_names(page) -> list[str]:
    return [
        re.sub(r"^\d+\. ", "", t)
        for t in page.locator("#sequence-list .source-name").all_text_contents()
    ]


def test_a_sequence_from_the_form_renders_every_image(page, images, server_url, tmp_path):
    red, green, blue = (tmp_path / f"{c}.png" for c in ("red", "green", "blue"))
    for path, colour in ((red, (220, 30, 30)), (green, (30, 200, 60)), (blue, (40, 60, 220))):
        Image.new("RGB", (48, 32), colour).save(path)
    page.locator("#f-foreground").set_input_files([red, green])
    page.locator("#sequence-list li").nth(1).wait_for()
    page.locator("#f-more").set_input_files([blue, images["foreground"]])
    page.locator("#sequence-list li").nth(3).wait_for()
    assert sequence_names(page) == ["red.png", "green.png", "blue.png", "foreground.png"]
    assert "at most 20" in page.locator("#sequence-title").text_content()
    page.get_by_role("button", name="Remove foreground.png from the sequence").click()
    page.get_by_role("button", name="Move green.png later").click()
    assert sequence_names(page) == ["red.png", "blue.png", "green.png"]
    # Focus stays with the image moved (now last: its Earlier button).
    assert page.evaluate("document.activeElement.getAttribute('aria-label')") == (
        "Move green.png earlier"
    )
    assert page.locator("#foreground-name").text_content() == "red.png"
    fill(page, frames=3, hold=2, lead=1, fps=12)
    preview_settled(page)
    canvas = page.locator("#preview-canvas")
    assert canvas.get_attribute("data-frames") == str(1 + 3 * (3 + 2))
    assert canvas.get_attribute("data-images") == "3"
    assert "16 frames in all (3 images" in page.locator("#frame-summary").text_content()
    # The preview plays the whole sequence: the last frame is the last image, held.
    page.get_by_label("Preview frame").fill("15")
    page.wait_for_function("() => document.getElementById('preview-canvas').dataset.frame === '15'")
    last = np.array(
        page.evaluate(
            """() => { const c = document.getElementById('preview-canvas');
                return Array.from(c.getContext('2d').getImageData(c.width >> 1, c.height >> 1,
                                                                  1, 1).data); }"""
        )
    )
    assert np.abs(last[:3] - np.array([30, 200, 60])).max() <= 2, last
    axe_check(page, "a sequence of three")
    render_button(page).click()
    assert wait_final(page, timeout=90_000) == "succeeded"
    job = page.request.get(f"{server_url}/v1/jobs/{current_job_id(page)}").json()
    assert [i["name"] for i in job["inputs"]] == ["red.png", "blue.png", "green.png"]
    assert job["progress"]["frames_total"] == 16
    frames = decode_rgba(download(page, server_url, job, tmp_path / "sequence.mp4"))
    assert len(frames) == 16
    # The held frames of each step show its image (the middle pixel), in the chosen order.
    for k, colour in ((4, (220, 30, 30)), (9, (40, 60, 220)), (15, (30, 200, 60))):
        middle = frames[k][16, 24, :3].astype(int)
        assert np.abs(middle - np.array(colour)).max() <= 12, (k, middle)


def test_a_fresh_tab_reopening_a_job_gets_its_spec_and_images_back(
    browser, server_url, images, page_errors
):
    first = new_page(browser, server_url, page_errors)
    choose_foreground(first, images["picture"])
    first.locator("#f-background").set_input_files(images["background"])
    first.wait_for_function("() => document.getElementById('preview-canvas').dataset.composite")
    open_advanced(first)
    fill(first, frames=3, hold=1, fps=12, composite="paper-xor")
    render_button(first).click()
    assert wait_final(first, timeout=90_000) == "succeeded"
    job_id = current_job_id(first)
    first.context.close()

    page = new_page(browser, server_url, page_errors)  # a fresh tab: nothing kept in memory
    item = page.locator(f"#job-list [data-job-id='{job_id}']")
    item.get_by_role("button", name=re.compile(r"^Open picture\.png")).click()
    page.locator("#result-panel").wait_for()
    page.get_by_role("button", name="Edit these settings").click()
    page.wait_for_function(
        "() => document.getElementById('background-name').textContent === 'background.png'"
    )
    assert page.locator("#foreground-name").text_content() == "picture.png"
    assert page.locator("#f-frames").input_value() == "3"
    assert page.locator("#f-composite").input_value() == "paper-xor"
    assert "images of that render are back" in page.locator("#preset-note").text_content()
    page.wait_for_function(
        "() => document.getElementById('preview-canvas').dataset.source === 'foreground'"
        " && document.getElementById('preview-canvas').dataset.composite === 'paper-xor'"
    )
    preview_settled(page)
    # The images are the uploaded bytes: the foreground shown beside the preview decodes to
    # the file's pixels.
    shown = page.evaluate(
        """async () => {
            const img = document.getElementById('foreground-preview');
            await img.decode();
            const c = new OffscreenCanvas(img.naturalWidth, img.naturalHeight);
            const ctx = c.getContext('2d');
            ctx.drawImage(img, 0, 0);
            return [img.naturalWidth, img.naturalHeight,
                    Array.from(ctx.getImageData(100, 20, 1, 1).data)];
        }"""
    )
    expected = np.asarray(Image.open(images["picture"]).convert("RGB"))
    assert shown[:2] == [192, 128]
    assert np.abs(np.array(shown[2][:3]) - expected[20, 100]).max() <= 2
    axe_check(page, "edited from a fresh tab")
    # Rendering again sends both images (a new job with the same inputs).
    render_button(page).click()
    page.wait_for_function(f"() => !location.hash.endsWith('{job_id}')")
    assert wait_final(page, timeout=90_000) == "succeeded"
    again = page.request.get(f"{server_url}/v1/jobs/{current_job_id(page)}").json()
    assert again["id"] != job_id
    assert (again["foreground_name"], again["background_name"]) == (
        "picture.png",
        "background.png",
    )
    assert again["spec"]["composite"] == "paper-xor"
    for role, name in (("foreground", "picture"), ("background", "background")):
        sent = page.request.get(f"{server_url}/v1/jobs/{again['id']}/inputs/{role}")
        assert sent.body() == images[name].read_bytes(), role
