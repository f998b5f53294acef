"""Serving a stored object from a bucket: a 307 to a presigned URL (the default: the bytes
flow from the storage, not through the API), or with ``OVERTURE_S3_PROXY=true`` the object
streamed through the API with what ``FileResponse`` does for local files: ``Accept-Ranges``,
single and multiple ``Range`` requests, ``If-Range``, and the validators (ETag,
Last-Modified, 304) of :mod:`service.api.http_headers`.

A presigned URL is valid for ``OVERTURE_SIGNED_URL_SECONDS`` and names the Content-Type and
Content-Disposition the answer must carry (a download is ``attachment`` with its name,
``?inline=1`` plays in the page). A HEAD is redirected to a presigned HEAD (S3 signs the
method). The redirect itself is ``no-store``: its URL expires.
"""

from __future__ import annotations

import secrets
from collections.abc import AsyncIterator, Iterator
from email.utils import formatdate

from fastapi import Request, Response
from fastapi.responses import RedirectResponse, StreamingResponse
from starlette.concurrency import iterate_in_threadpool, run_in_threadpool

from service.api.http_headers import byte_ranges, not_modified
from service.errors import NotFound
from service.settings import Settings
from service.storage import ObjectMissing, Storage

# As the local files: outputs never change once written, but a client revalidates.
CACHE_CONTROL = "private, max-age=0, must-revalidate"


async def object_response(
    request: Request,
    storage: Storage,
    settings: Settings,
    key: str,
    media_type: str,
    disposition: str,
) -> Response:
    """The answer for a stored object (``storage.remote``): a redirect or the proxied bytes."""
    if not settings.s3_proxy:
        method = "HEAD" if request.method == "HEAD" else "GET"
        url = storage.presign(
            key,
            seconds=settings.signed_url_seconds,
            method=method,
            content_type=media_type,
            disposition=disposition,
        )
        if url is not None:
            return RedirectResponse(url, status_code=307, headers={"Cache-Control": "no-store"})
    return await proxied_response(request, storage, key, media_type, disposition)


async def proxied_response(
    request: Request, storage: Storage, key: str, media_type: str, disposition: str
) -> Response:
    """Stream the object through the API, with ranges and validators (see the module)."""
    try:
        info = await run_in_threadpool(storage.stat, key)
    except ObjectMissing:
        raise NotFound(f"the file {key.rsplit('/', 1)[-1]} of this job is missing") from None
    headers = {
        "ETag": info.etag,
        "Last-Modified": formatdate(info.modified, usegmt=True),
        "Cache-Control": CACHE_CONTROL,
        "Accept-Ranges": "bytes",
        "Content-Disposition": disposition,
    }
    validators = Response(headers=headers)
    unchanged = not_modified(request, validators, info.modified)
    if unchanged is not None:
        return unchanged
    http_range = request.headers.get("range")
    ranges = byte_ranges(http_range, info.size) if http_range is not None else None
    if ranges is not None and not _if_range_holds(request.headers.get("if-range"), headers):
        ranges = None
    head = request.method == "HEAD"
    if not ranges:
        headers["Content-Length"] = str(info.size)
        body = _empty() if head else _stream(storage, key, 0, None)
        return StreamingResponse(body, media_type=media_type, headers=headers)
    if len(ranges) == 1:
        start, stop = ranges[0]
        headers["Content-Range"] = f"bytes {start}-{stop - 1}/{info.size}"
        headers["Content-Length"] = str(stop - start)
        body = _empty() if head else _stream(storage, key, start, stop)
        return StreamingResponse(body, 206, media_type=media_type, headers=headers)
    boundary = secrets.token_hex(13)
    parts = [
        (
            f"--{boundary}\r\nContent-Type: {media_type}\r\n"
            f"Content-Range: bytes {start}-{stop - 1}/{info.size}\r\n\r\n"
        ).encode("latin-1")
        for start, stop in ranges
    ]
    closing = f"--{boundary}--\r\n".encode("latin-1")
    length = sum(
        len(p) + (stop - start) + 2 for p, (start, stop) in zip(parts, ranges, strict=True)
    )
    headers["Content-Length"] = str(length + len(closing))

    async def multipart() -> AsyncIterator[bytes]:
        for part, (start, stop) in zip(parts, ranges, strict=True):
            yield part
            async for chunk in _stream(storage, key, start, stop):
                yield chunk
            yield b"\r\n"
        yield closing

    return StreamingResponse(
        _empty() if head else multipart(),
        206,
        media_type=f"multipart/byteranges; boundary={boundary}",
        headers=headers,
    )


def _if_range_holds(header: str | None, headers: dict[str, str]) -> bool:
    """RFC 9110 13.1.5, as Starlette's FileResponse applies it to local files: no If-Range,
    or one equal to the current ETag or Last-Modified, serves the range; another (the client's
    copy is stale) the whole object."""
    if header is None:
        return True
    return header.strip() in (headers["ETag"], headers["Last-Modified"])


def _stream(storage: Storage, key: str, start: int, stop: int | None) -> AsyncIterator[bytes]:
    chunks: Iterator[bytes] = storage.read(key, start, stop)
    return iterate_in_threadpool(chunks)


async def _empty() -> AsyncIterator[bytes]:
    return
    yield b""  # an async generator that yields nothing
