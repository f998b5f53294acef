"""The client's rules that need no service: the retry policy's pauses, Retry-After in both
of its forms, the event stream's format, redirects, and each kind of input's part."""

from __future__ import annotations

import email.utils
import io
import random
from pathlib import Path

import httpx
import pytest
from PIL import Image

from overture_client._http import (
    EventStreamParser,
    RetryPolicy,
    may_retry,
    redirect_of,
    retry_after_seconds,
    submit_parts,
)
from overture_client.inputs import image_part


def test_retry_after_is_honoured_with_a_bounded_jitter_and_the_retries_are_bounded() -> None:
    policy = RetryPolicy(retries=3, rng=random.Random(1))
    waits = [policy.delay(0, 5.0) for _ in range(200)]
    assert all(w is not None and 5.0 <= w <= 5.5 for w in waits)
    assert len({round(w, 6) for w in waits if w is not None}) > 100  # jittered, not fixed
    assert policy.delay(3, 5.0) is None  # the fourth retry is not made
    assert policy.delay(0, 61.0) is None  # a Retry-After past the bound is not waited for


def test_without_retry_after_the_backoff_is_full_jitter_and_capped() -> None:
    policy = RetryPolicy(retries=10, backoff=0.5, max_backoff=8.0, rng=random.Random(2))
    for attempt in range(10):
        bound = min(8.0, 0.5 * 2**attempt)
        waits = [policy.delay(attempt, None) for _ in range(100)]
        assert all(w is not None and 0 <= w <= bound for w in waits)
        assert max(w for w in waits if w is not None) > bound / 2


def test_retry_after_in_seconds_or_as_an_http_date() -> None:
    def answer(value: str) -> httpx.Response:
        return httpx.Response(429, headers={"Retry-After": value})

    assert retry_after_seconds(answer("7")) == 7.0
    date = email.utils.formatdate(1_000_030, usegmt=True)
    assert retry_after_seconds(answer(date), now=1_000_000) == pytest.approx(30.0)
    assert retry_after_seconds(answer("soon")) is None
    assert retry_after_seconds(httpx.Response(503)) is None


def test_only_a_post_without_an_idempotency_key_is_never_retried() -> None:
    assert may_retry(httpx.Request("GET", "http://s/v1/jobs"))
    assert may_retry(httpx.Request("DELETE", "http://s/v1/jobs/x"))
    assert not may_retry(httpx.Request("POST", "http://s/v1/jobs"))
    assert may_retry(httpx.Request("POST", "http://s/v1/jobs", headers={"Idempotency-Key": "k"}))


def test_the_event_stream_format() -> None:
    parser = EventStreamParser()
    lines = [
        "retry: 1000",
        "",
        ": keep-alive",
        "",
        "event: status",
        "id: 1",
        'data: {"a":',
        "data: 1}",
        "",
    ]
    events = [e for e in map(parser.feed, lines) if e is not None]
    assert [(e.event, e.data, e.id) for e in events] == [("status", '{"a":\n1}', "1")]
    assert parser.retry_ms == 1000
    assert parser.feed("data:x") is None and parser.feed("").event == "message"  # type: ignore[union-attr]


def test_a_redirect_keeps_range_and_drops_the_key_only_off_origin() -> None:
    request = httpx.Request(
        "GET", "http://127.0.0.1:8000/v1/jobs/a/video",
        headers={"Authorization": "Bearer ov_x", "Range": "bytes=10-"},
    )  # fmt: skip
    away = redirect_of(
        request, httpx.Response(307, headers={"Location": "https://s3.example/b?sig=1"})
    )
    assert away is not None and str(away.url) == "https://s3.example/b?sig=1"
    assert "authorization" not in away.headers and away.headers["range"] == "bytes=10-"
    assert away.headers["host"] == "s3.example"
    home = redirect_of(request, httpx.Response(302, headers={"Location": "/v1/jobs/a/other"}))
    assert home is not None and home.headers["authorization"] == "Bearer ov_x"
    assert str(home.url) == "http://127.0.0.1:8000/v1/jobs/a/other"
    assert redirect_of(request, httpx.Response(200)) is None


def test_each_kind_of_input_becomes_the_same_part(tmp_path: Path) -> None:
    buffer = io.BytesIO()
    Image.new("RGB", (4, 3), "red").save(buffer, format="PNG")
    data = buffer.getvalue()
    path = tmp_path / "red.png"
    path.write_bytes(data)
    assert image_part(path, "foreground") == ("red.png", data, "image/png")
    assert image_part(str(path), "foreground") == ("red.png", data, "image/png")
    assert image_part(data, "background") == ("background.png", data, "image/png")
    assert image_part(io.BytesIO(data), "foreground") == ("foreground.png", data, "image/png")
    with path.open("rb") as file:
        assert image_part(file, "foreground") == ("red.png", data, "image/png")
    name, encoded, media_type = image_part(Image.open(path), "foreground")
    assert (name, media_type) == ("foreground.png", "image/png")
    with Image.open(io.BytesIO(encoded)) as back:
        assert (back.size, back.getpixel((0, 0))) == ((4, 3), (255, 0, 0))
    with pytest.raises(TypeError, match="binary mode"):
        image_part(io.StringIO("text"), "foreground")
    with pytest.raises(TypeError, match="must be a path"):
        image_part(42, "foreground")


def test_a_list_of_foregrounds_is_a_part_each_in_order() -> None:
    files, data = submit_parts([b"\x89PNG\r\n\x1a\n1", b"\xff\xd8\xff2"], None, {"frames": 3})
    assert [(role, part[0], part[1][-1:]) for role, part in files] == [
        ("foreground", "foreground.png", b"1"),
        ("foreground", "foreground.jpg", b"2"),
    ]
    assert data == {"spec": '{"frames":3}'}
    with pytest.raises(ValueError, match="at least one"):
        submit_parts([], None, None)
