"""The request headers a file answer obeys beside Starlette's ``FileResponse``: ``Range`` and
the validators (``If-None-Match``, ``If-Modified-Since``).

``FileResponse`` serves single and multiple ranges and ``If-Range`` itself, but answers a bad
range in plain text; :func:`byte_ranges` checks the header first, so that a bad one is a
problem+json. It is the one adapter over Starlette's private
``FileResponse._parse_range_header`` (Starlette has no public range parser): the ranges checked
here are exactly those the response then serves, and ``tests/service/test_http_headers.py``
pins what it accepts and refuses, so a Starlette release that changes it fails there rather
than in a client.
"""

from __future__ import annotations

import re
from email.utils import parsedate_to_datetime

from fastapi import Request, Response
from starlette.responses import FileResponse, MalformedRangeHeader
from starlette.responses import RangeNotSatisfiable as StarletteRangeNotSatisfiable

from service.errors import BadRequest, RangeNotSatisfiable

# A Range header this API serves (RFC 9110 14.1.2, bytes only): first-last, first- or -suffix,
# comma-separated; anything else is 400. RANGE_PATTERN is the same for the OpenAPI document.
_RANGE_SPEC = r"(?:[0-9]{1,18}-[0-9]{0,18}|-[0-9]{1,18})"
# The unit is case-insensitive (RFC 9110 14.1), spelt out so that ECMA-262 reads it alike.
RANGE_PATTERN = rf"^[Bb][Yy][Tt][Ee][Ss]={_RANGE_SPEC}(?:, ?{_RANGE_SPEC}){{0,15}}$"
RANGE_RE = re.compile(RANGE_PATTERN.removeprefix("^").removesuffix("$"))


def byte_ranges(header: str, size: int) -> list[tuple[int, int]]:
    """The ``(start, stop)`` byte ranges (``stop`` exclusive, sorted, overlaps merged) that the
    ``Range`` header asks of a ``size``-byte file, as ``FileResponse`` serves them.

    :class:`~service.errors.BadRequest` (400) for a malformed header,
    :class:`~service.errors.RangeNotSatisfiable` (416) for a range starting past the end.
    """
    # The RFC 9110 14.1.2 syntax first: Starlette's parser skips parts it cannot read, so
    # "bytes=0-1,junk" would be served as if it were "bytes=0-1".
    if not RANGE_RE.fullmatch(header):
        raise BadRequest(f"malformed Range header {header[:100]!r}: want bytes=first-last")
    try:
        return FileResponse._parse_range_header(header, size)
    except StarletteRangeNotSatisfiable:
        raise RangeNotSatisfiable(
            f"range {header!r} starts past the end of the {size}-byte file", size=size
        ) from None
    except MalformedRangeHeader as exc:
        raise BadRequest(f"malformed Range header {header!r}: {exc.content}") from None


def etag_matches(header: str, etag: str) -> bool:
    """Whether an ``If-None-Match`` header names ``etag`` (weak comparison, RFC 9110 13.1.2:
    ``W/`` prefixes do not count; ``*`` matches any)."""
    tags = [t.strip().removeprefix("W/") for t in header.split(",")]
    return "*" in tags or etag.removeprefix("W/") in tags


def not_modified(request: Request, response: Response, mtime: float) -> Response | None:
    """The 304 for ``response`` (its ETag, Last-Modified and Cache-Control) when the request's
    validators say the client's copy is current, else None. ``If-None-Match`` decides when
    present (RFC 9110 13.2.2); ``If-Modified-Since`` is compared with ``mtime``."""
    if_none_match = request.headers.get("if-none-match")
    if if_none_match is not None:
        current = etag_matches(if_none_match, response.headers["etag"])
    else:
        current = _unmodified_since(request.headers.get("if-modified-since"), mtime)
    if not current:
        return None
    keep = ("etag", "last-modified", "cache-control")
    return Response(
        status_code=304, headers={k: v for k, v in response.headers.items() if k in keep}
    )


def _unmodified_since(header: str | None, mtime: float) -> bool:
    if header is None:
        return False
    try:
        since = parsedate_to_datetime(header).timestamp()
    except (TypeError, ValueError):
        return False
    return int(mtime) <= since
