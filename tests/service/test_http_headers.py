"""The Range and If-None-Match parsing of the file answers, pinned: the one adapter over
Starlette's private range parser must keep accepting and refusing what it does today."""

from __future__ import annotations

import pytest

from service.api.http_headers import RANGE_RE, byte_ranges, etag_matches
from service.errors import BadRequest, RangeNotSatisfiable

SIZE = 1000


@pytest.mark.parametrize(
    ("header", "ranges"),
    [
        ("bytes=0-99", [(0, 100)]),  # single
        ("bytes=0-0", [(0, 1)]),
        ("bytes=900-", [(900, 1000)]),  # open-ended
        ("bytes=-100", [(900, 1000)]),  # suffix
        ("bytes=-5000", [(0, 1000)]),  # a suffix longer than the file: all of it
        ("bytes=990-5000", [(990, 1000)]),  # an end past the end is clipped
        ("bytes=0-9,20-29", [(0, 10), (20, 30)]),  # multiple
        ("bytes=20-29, 0-9", [(0, 10), (20, 30)]),  # sorted
        ("bytes=0-49,40-99", [(0, 100)]),  # overlaps merged
        ("BYTES=0-9", [(0, 10)]),  # the unit is case-insensitive
    ],
)
def test_ranges_served(header: str, ranges: list[tuple[int, int]]) -> None:
    assert byte_ranges(header, SIZE) == ranges


@pytest.mark.parametrize(
    "header",
    [
        "bytes=0-1,junk",  # Starlette alone would skip the part it cannot read
        "bytes=",
        "bytes=-",
        "bytes=a-b",
        "bytes 0-9",
        "items=0-9",
        "bytes=+1-9",
        "bytes=0-9;",
        "bytes=9-0",  # start after end
        "bytes=" + ",".join(["0-1"] * 17),  # more than 16 ranges
    ],
)
def test_malformed_ranges_are_400(header: str) -> None:
    with pytest.raises(BadRequest) as caught:
        byte_ranges(header, SIZE)
    assert caught.value.status == 400 and caught.value.slug == "bad-request"


@pytest.mark.parametrize("header", ["bytes=1000-", "bytes=1000-1001", "bytes=0-9,5000-6000"])
def test_ranges_past_the_end_are_416(header: str) -> None:
    with pytest.raises(RangeNotSatisfiable) as caught:
        byte_ranges(header, SIZE)
    assert caught.value.status == 416
    assert caught.value.headers == {"Content-Range": f"bytes */{SIZE}"}


def test_the_pattern_is_the_whole_syntax() -> None:
    assert RANGE_RE.fullmatch("bytes=0-9, -5") and not RANGE_RE.fullmatch("bytes=0-9\n")


@pytest.mark.parametrize(
    ("header", "matches"),
    [
        ('"abc"', True),
        ('W/"abc"', True),  # weak comparison
        ('"x", "abc"', True),
        ("*", True),
        ('"other"', False),
        ("", False),
    ],
)
def test_if_none_match(header: str, matches: bool) -> None:
    assert etag_matches(header, '"abc"') is matches
