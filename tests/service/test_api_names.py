"""The upload's file name (kept for display, never as a path) and every invalid field at once
(issue 14)."""

from __future__ import annotations

import pytest
from api_helpers import assert_problem, submit

from service.media_types import video_filename
from service.submit import MAX_NAME_CHARS, display_name


@pytest.mark.parametrize(
    ("given", "shown"),
    [
        ("chelsea.jpg", "chelsea.jpg"),
        ("../../etc/passwd", "passwd"),
        ("C:\\Users\\me\\chelsea.jpg", "chelsea.jpg"),
        ("bad\x00na\x1bme\n.png", "badname.png"),
        ("", None),
        (None, None),
        ("..", None),
        ("/", None),
    ],
)
def test_display_name_is_a_label_never_a_path(given, shown):
    assert display_name(given) == shown


def test_a_long_name_keeps_its_end():
    name = display_name("x" * 500 + ".png")
    assert len(name) == MAX_NAME_CHARS and name.endswith("x.png") and name.startswith("…")


def test_the_download_is_named_after_the_foreground():
    assert video_filename("abc", "mp4", "chelsea.jpg") == "chelsea-overture.mp4"
    assert video_filename("abc", "webm", 'we"ird\\.png') == "weird-overture.webm"
    assert video_filename("abc", "gif", None) == "overture-abc.gif"
    assert video_filename("abc", "mp4", "...") == "overture-abc.mp4"


def test_the_job_keeps_the_names_for_display(client):
    job = submit(client, {"frames": 2}, filename="../holiday/chelsea.png").json()
    assert job["foreground_name"] == "chelsea.png"
    assert job["background_name"] is None
    again = client.get(f"/v1/jobs/{job['id']}").json()
    assert again["foreground_name"] == "chelsea.png"


def test_every_invalid_field_is_named_at_once(client):
    body = assert_problem(
        submit(client, {"frames": 1, "hold": -1, "fps": 0, "lead": 2}), 422, "validation-error"
    )
    assert [e["field"] for e in body["errors"]] == ["frames", "hold", "fps"]
    assert body["field"] == "frames"  # the first, as before


def test_width_without_height_is_one_error_on_width(client):
    body = assert_problem(submit(client, {"width": 100}), 422, "validation-error")
    assert [e["field"] for e in body["errors"]] == ["width"]
