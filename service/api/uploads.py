"""Reading a job's multipart upload within the size limit, and checking that it holds images.

The body is counted while it streams in: a declared ``Content-Length`` over
``Settings.max_upload_bytes`` is refused before anything is read, and a body that turns out
longer (chunked, or lying about its length) is cut off as soon as it passes the limit. File
parts are spooled by Starlette's parser (memory up to 1 MB, then a temporary file), then
copied in chunks to a named file in the process's scratch folder (hashed on the way, for the
Idempotency-Key's fingerprint), which the decode check reads from disk and the storage then
takes (renamed into the files folder, or uploaded to the bucket in parts): memory stays
bounded whatever is sent, and no upload is ever held in memory whole.

A body must also arrive whole before anything of it is used: as many bytes as its
``Content-Length``, the multipart closing boundary at the end, the client still there. A cut
off upload is a 400 ``bad-request``, never a job with whatever parts made it through.

An image is accepted only after :func:`engine.media.probe_image` decoded it completely, with
the pixel limit as Pillow's decompression-bomb guard; its stored extension comes from the
decoded format, never from the client's file name.
"""

from __future__ import annotations

import asyncio
import contextlib
import functools
import hashlib
import os
import time
import uuid
from collections.abc import AsyncGenerator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path
from typing import BinaryIO

from fastapi import Request
from starlette.concurrency import run_in_threadpool
from starlette.datastructures import UploadFile
from starlette.formparsers import MultiPartException, MultiPartParser
from starlette.requests import ClientDisconnect

from engine.errors import EngineError
from engine.media import ImageInfo, probe_image
from service.errors import (
    BadRequest,
    LimitExceeded,
    PayloadTooLarge,
    UnsupportedMediaType,
    ValidationFailed,
    as_service_error,
)
from service.submit import ImageUpload, JobForm, display_name

FILE_FIELDS: tuple[str, ...] = ("foreground", "background")
#: The file parts that may be repeated: the images of a sequence, in order.
SEQUENCE_FIELDS: tuple[str, ...] = ("foreground",)
TEXT_FIELDS: tuple[str, ...] = ("spec",)
# The spec is a few hundred bytes; this only stops a huge text field from filling memory.
MAX_TEXT_FIELD_BYTES = 64 * 1024


def declared_length(request: Request) -> int | None:
    """The request's ``Content-Length`` (None for a chunked body); 400 unless it is digits."""
    declared = request.headers.get("content-length")
    if declared is None:
        return None
    # RFC 9110 8.6: 1*DIGIT. int() would also take "+5", " 5", "5_0" and other scripts' digits.
    if not (declared.isascii() and declared.isdigit()):
        raise BadRequest(f"Content-Length {declared[:40]!r} is not a number")
    return int(declared)


def check_declared_length(request: Request, max_bytes: int) -> None:
    """Refuse at once a body whose ``Content-Length`` is over the limit."""
    length = declared_length(request)
    if length is not None and length > max_bytes:
        raise _too_large(max_bytes, f"the request body of {length} bytes")


def _too_large(max_bytes: int, what: str) -> PayloadTooLarge:
    return PayloadTooLarge(
        f"{what} is over the upload limit of {max_bytes} bytes",
        limit="max_upload_bytes",
        limit_value=max_bytes,
    )


def _incomplete(detail: str) -> BadRequest:
    return BadRequest(f"the request body did not arrive whole: {detail}; nothing was stored")


class _CountedBody:
    """The request body as it streams in, counted and cut off past the upload limit.

    A client that goes away mid-body ends the stream with Starlette's ``ClientDisconnect``;
    it becomes a 400 like any other incomplete body (the answer will usually find no one to
    read it, but it is not logged as a server error)."""

    def __init__(self, request: Request, max_bytes: int) -> None:
        self.request = request
        self.max_bytes = max_bytes
        self.received = 0

    async def stream(self) -> AsyncGenerator[bytes, None]:
        try:
            async for chunk in self.request.stream():
                self.received += len(chunk)
                if self.received > self.max_bytes:
                    raise _too_large(self.max_bytes, "the request body")
                yield chunk
        except ClientDisconnect:
            raise _incomplete(
                f"the connection closed after {self.received} bytes of the body"
            ) from None


class _WholeBodyParser(MultiPartParser):
    """Starlette's parser, noting whether the closing boundary (``--boundary--``) came.

    Without it a body cut off inside a part still parses: the parts before the cut are kept,
    the one being read is dropped, and a spec cut off mid-way would mean the default spec."""

    closed = False

    def on_end(self) -> None:  # python-multipart calls it at the closing boundary only
        self.closed = True


async def read_job_form(
    request: Request, *, max_bytes: int, max_pixels: int, scratch: Path, max_images: int = 1
) -> JobForm:
    """Parse and check ``POST /v1/jobs``'s body: the images decoded, the spec still text.
    The images are left as files in ``scratch`` (:meth:`JobForm.discard` removes them; an
    error here removes them itself).

    ``foreground`` may come up to ``max_images`` times (a sequence, in the order sent; more is
    422 ``limit-exceeded`` naming ``max_sequence_images``); every other part once.

    A body that did not arrive whole (fewer or more bytes than its ``Content-Length``, no
    closing boundary, the client gone) is a 400 before any part of it is looked at."""
    content_type = request.headers.get("content-type", "")
    if not content_type.lower().startswith("multipart/form-data"):
        raise UnsupportedMediaType(
            f"send multipart/form-data with foreground, background and spec; got "
            f"{content_type or 'no Content-Type'!r}"
        )
    check_declared_length(request, max_bytes)
    declared = declared_length(request)
    body = _CountedBody(request, max_bytes)
    parser = _WholeBodyParser(
        request.headers,
        body.stream(),
        # A few more parts than we know, so that an unknown one is named (422), not refused
        # by the parser as malformed; a flood of parts still is.
        max_files=len(FILE_FIELDS) + max_images + 4,
        max_fields=len(TEXT_FIELDS) + 4,
        max_part_size=MAX_TEXT_FIELD_BYTES,
    )
    try:
        form = await parser.parse()
    except MultiPartException as exc:
        raise BadRequest(f"malformed multipart body: {exc.message}") from None
    try:
        # A real server never hands over more than Content-Length, and ends a shorter body
        # with a disconnect; an ASGI caller (or a proxy re-framing the body) may do either.
        if declared is not None and body.received != declared:
            raise _incomplete(f"Content-Length is {declared} bytes but {body.received} arrived")
        if not parser.closed:
            raise _incomplete("the multipart body ends before its closing boundary")
        unknown = sorted(set(form.keys()) - set(FILE_FIELDS) - set(TEXT_FIELDS))
        if unknown:
            raise ValidationFailed(
                f"unknown form field(s): {', '.join(unknown)}; expected foreground, "
                "background and spec",
                errors=[{"field": name, "message": "unknown form field"} for name in unknown],
            )
        repeated = sorted(
            name
            for name in set(form.keys())
            if len(form.getlist(name)) > 1 and name not in SEQUENCE_FIELDS
        )
        if repeated:
            raise ValidationFailed(
                f"form field(s) sent more than once: {', '.join(repeated)}",
                errors=[{"field": name, "message": "sent more than once"} for name in repeated],
            )
        parts = form.getlist("foreground")
        if len(parts) > max_images:
            raise LimitExceeded(
                f"{len(parts)} foreground images, over the limit of {max_images} of a sequence",
                limit="max_sequence_images",
                limit_value=max_images,
                field="foreground",
            )
        uploads: list[ImageUpload] = []
        try:
            images = []
            for part in parts:
                image = await _image(part, "foreground", max_pixels, scratch)
                images.append(image)
                if image is not None:
                    uploads.append(image)
            foregrounds = tuple(image for image in images if image is not None)
            if not foregrounds:
                raise ValidationFailed("the foreground image is required", field="foreground")
            if len(foregrounds) != len(images):
                raise ValidationFailed(
                    "a foreground part of the sequence holds no file", field="foreground"
                )
            background = await _image(form.get("background"), "background", max_pixels, scratch)
            if background is not None:
                uploads.append(background)
            spec = form.get("spec")
            if spec is not None and not isinstance(spec, str):
                raise ValidationFailed("spec must be a text field holding JSON", field="spec")
        except BaseException:
            for upload in uploads:
                upload.discard()
            raise
        return JobForm(foregrounds=foregrounds, background=background, spec_text=spec)
    finally:
        await form.close()


# At most this many uploads are decoded at once by one API process, always by the same
# threads: a decode is CPU-bound (more at once than cores gains nothing) and holds the
# image's pixels, so this is what bounds the API's memory when many clients upload at once
# (bench/storage.py measures it). The same threads, not just as many: glibc gives each thread
# its own malloc arena, which keeps what a decode freed; decodes spread over the whole
# request thread pool would leave an image's worth in each of its arenas.
DECODE_SLOTS = max(2, os.cpu_count() or 1)


@functools.cache
def _decoders() -> ThreadPoolExecutor:
    """The decoding threads (made on first use, not at import)."""
    return ThreadPoolExecutor(DECODE_SLOTS, thread_name_prefix="decode")


async def _probe(path: Path, max_pixels: int) -> ImageInfo:
    loop = asyncio.get_running_loop()
    return await loop.run_in_executor(_decoders(), probe_image, path, max_pixels)


# Copying a part to the scratch folder: reads of this size, never the part at once.
SPOOL_CHUNK_BYTES = 1024 * 1024


# Scratch copies are named so; one left by a process that died mid-request is removed when an
# API starts (after this long: another API process may share the folder and be mid-upload).
SPOOL_PREFIX = "upload-"
STALE_SPOOL_SECONDS = 3600.0


def remove_stale_uploads(scratch: Path, older_than: float = STALE_SPOOL_SECONDS) -> int:
    """Remove the scratch copies of uploads older than ``older_than`` seconds (a process
    killed mid-request leaves its copy); returns how many."""
    removed = 0
    limit = time.time() - older_than
    for path in scratch.glob(f"{SPOOL_PREFIX}*"):
        with contextlib.suppress(OSError):
            if path.stat().st_mtime < limit:
                path.unlink()
                removed += 1
    return removed


def spool(source: BinaryIO, target: Path) -> tuple[int, str]:
    """Copy ``source`` (from its start) to ``target`` in chunks; returns its size and sha256.
    A partial file is removed if the copy fails (a full disk)."""
    digest = hashlib.sha256()
    size = 0
    source.seek(0)
    try:
        with target.open("wb") as out:
            while chunk := source.read(SPOOL_CHUNK_BYTES):
                digest.update(chunk)
                size += len(chunk)
                out.write(chunk)
    except BaseException:
        target.unlink(missing_ok=True)
        raise
    return size, digest.hexdigest()


async def _image(part: object, role: str, max_pixels: int, scratch: Path) -> ImageUpload | None:
    if part is None:
        return None
    if not isinstance(part, UploadFile):
        raise ValidationFailed(f"{role} must be a file", field=role)
    if not part.size and not part.filename:
        # A browser form with no file chosen sends an empty, unnamed part: no file.
        return None
    path = scratch / f"{SPOOL_PREFIX}{uuid.uuid4().hex}-{role}"
    size, sha256 = await run_in_threadpool(spool, part.file, path)
    try:
        info = await _probe(path, max_pixels)
    except EngineError as exc:  # too many pixels (limit-exceeded), not an image (invalid-image)
        path.unlink(missing_ok=True)
        raise as_service_error(exc, field=role) from None
    except BaseException:
        path.unlink(missing_ok=True)
        raise
    return ImageUpload(
        role=role,
        path=path,
        length=size,
        sha256=sha256,
        info=info,
        name=display_name(part.filename),
    )
