"""The service's errors and the one mapping from any exception to what it means to a user.

A :class:`ServiceError` is a problem type: its class decides the stable slug (the ``type``
``https://overture.dev/problems/<slug>`` of an HTTP answer, the ``type`` of a failed job's
``error``), the HTTP status and the title::

    ServiceError                      internal-error (500): anything unexpected, logged
    ├── BadRequest                    bad-request (400): a malformed multipart body
    ├── NotFound                      not-found (404): unknown or malformed job id, past the end
    ├── JobNotDone                    job-not-done (409): an output of a job that has not succeeded
    ├── NoWebhook                     no-webhook (409): a redelivery for a job without webhook_url
    ├── UnsupportedMediaType          unsupported-media-type (415): POST not multipart/form-data
    ├── RangeNotSatisfiable           range-not-satisfiable (416): a Range past the end of a file
    ├── Unauthorized                  unauthorized (401): no key, or an unknown or revoked one
    ├── Forbidden                     forbidden (403): a cross-origin request, a tampered link, an
    │   │                             admin route without an admin key
    │   └── LinkExpired               link-expired (403): a signed link past its expiry
    ├── Expired                       expired (410): the outputs of a job past its retention
    ├── ValidationFailed              validation-error (422): ``errors`` and, for one, ``field``
    │   ├── InvalidImage              invalid-image (422): an upload that is not a usable image
    │   ├── UnknownSpecField          unknown-spec-field (422): a spec key nobody knows
    │   ├── IdempotencyKeyReused      idempotency-key-reused (422): a key sent with another request
    │   └── RenderFailed              render-failed (422): the engine refused the job's input
    ├── LimitExceeded                 limit-exceeded (422): ``limit`` and ``limit_value``
    │   ├── PayloadTooLarge           payload-too-large (413): the request body
    │   ├── QueueFull                 queue-full (429): too many queued jobs, with Retry-After
    │   ├── TooManyActiveJobs         too-many-active-jobs (429): a key's queued + running jobs
    │   └── RateLimited               rate-limited (429): a key's (or address's) request rate
    ├── ServiceUnavailable            service-unavailable (503): database or queue down
    ├── ResourcesExhausted            resources-exhausted (503): more memory than a process may use
    ├── WorkerLost                    worker-lost (a job's only): its worker died on every attempt
    └── StorageFull                   storage-full (507): no room for the files

:func:`as_service_error` is the one table from other exceptions to these (the engine's errors,
``MemoryError``, a full disk, the database away); the API's one handler
(:mod:`service.api.problems`), the upload parser and the worker (:func:`job_error`) all use it.
Each error has two texts: ``detail`` for the HTTP answer to the request that caused it, and
``job_detail``, the sentence a failed job shows its user. Neither carries an exception's class,
ffmpeg's text or a path; those go to the log.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from sqlalchemy.exc import OperationalError

from engine.errors import (
    EngineError,
    ImageDecodeError,
    ImageError,
    ImageTooLargeError,
    OutputFormatError,
    SpecError,
)
from service.files import DISK_FULL_ERRNOS
from service.storage.base import ObjectMissing, StorageUnavailable

# How long a client should wait before retrying after a 429 / 503.
RETRY_AFTER_SECONDS = 5


class ServiceError(Exception):
    """Base of the service's problem types; the class decides slug, status and title.

    ``detail`` answers the request; ``job_detail`` (``detail`` unless given) is the sentence a
    failed job carries; ``extensions`` are the problem's other members (``field``, ``limit``).
    A class with ``retry_after`` answers with that ``Retry-After`` (seconds) unless
    ``headers`` name another.
    """

    slug = "internal-error"
    status = 500
    title = "Internal server error"
    retry_after: int | None = None

    def __init__(
        self,
        detail: str,
        *,
        headers: dict[str, str] | None = None,
        job_detail: str | None = None,
        **extensions: Any,
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        self.job_detail = detail if job_detail is None else job_detail
        self.headers = dict(headers or {})
        if self.retry_after is not None:
            self.headers.setdefault("Retry-After", str(self.retry_after))
        self.extensions = extensions

    def job_error(self) -> dict[str, str]:
        """The ``{"type", "detail"}`` a failed job stores."""
        return {"type": self.slug, "detail": self.job_detail}


class BadRequest(ServiceError):
    slug, status, title = "bad-request", 400, "Malformed request"


class NotFound(ServiceError):
    slug, status, title = "not-found", 404, "Not found"


class Forbidden(ServiceError):
    slug, status, title = "forbidden", 403, "Forbidden"


class Unauthorized(ServiceError):
    """No API key, or an unknown or revoked one, while auth is on (RFC 6750's challenge)."""

    slug, status, title = "unauthorized", 401, "Unauthorized"

    def __init__(self, detail: str, *, invalid: bool = False) -> None:
        challenge = 'Bearer realm="overture"'
        if invalid:
            challenge += ', error="invalid_token"'
        super().__init__(detail, headers={"WWW-Authenticate": challenge})


class LinkExpired(Forbidden):
    slug, title = "link-expired", "The signed link has expired"


class Expired(ServiceError):
    slug, status, title = "expired", 410, "Expired"


class JobNotDone(ServiceError):
    slug, status, title = "job-not-done", 409, "The job has not succeeded"


class NoWebhook(ServiceError):
    slug, status, title = "no-webhook", 409, "The job has no webhook"


class UnsupportedMediaType(ServiceError):
    slug, status, title = "unsupported-media-type", 415, "Unsupported media type"


class RangeNotSatisfiable(ServiceError):
    slug, status, title = "range-not-satisfiable", 416, "Range not satisfiable"

    def __init__(self, detail: str, *, size: int) -> None:
        super().__init__(detail, headers={"Content-Range": f"bytes */{size}"}, size=size)


class ValidationFailed(ServiceError):
    """Bad input; ``errors`` lists ``{"field", "message"}``, and ``field`` is set for one."""

    slug, status, title = "validation-error", 422, "Invalid request"

    def __init__(
        self,
        detail: str,
        *,
        field: str | None = None,
        errors: Sequence[dict[str, Any]] | None = None,
        **extensions: Any,
    ) -> None:
        if errors is None:
            errors = [{"field": field, "message": detail}] if field is not None else []
        if field is None and len(errors) == 1:
            field = errors[0].get("field")
        if field is not None:
            extensions["field"] = field
        super().__init__(detail, errors=list(errors), **extensions)


class InvalidImage(ValidationFailed):
    slug, title = "invalid-image", "Not a usable image"


class UnknownSpecField(ValidationFailed):
    slug, title = "unknown-spec-field", "Unknown spec field"


class IdempotencyKeyReused(ValidationFailed):
    slug, title = "idempotency-key-reused", "Idempotency-Key reused with another request"


class RenderFailed(ValidationFailed):
    slug, title = "render-failed", "The render failed"


class LimitExceeded(ServiceError):
    """A configured limit was passed: ``limit`` names the setting, ``limit_value`` its value."""

    slug, status, title = "limit-exceeded", 422, "Limit exceeded"

    def __init__(
        self,
        detail: str,
        *,
        limit: str,
        limit_value: int | float,
        field: str | None = None,
        headers: dict[str, str] | None = None,
        **extensions: Any,
    ) -> None:
        if field is not None:
            extensions["field"] = field
        super().__init__(
            detail, headers=headers, limit=limit, limit_value=limit_value, **extensions
        )


class PayloadTooLarge(LimitExceeded):
    slug, status, title = "payload-too-large", 413, "Request body too large"


class QueueFull(LimitExceeded):
    slug, status, title = "queue-full", 429, "Too many queued jobs"
    retry_after = RETRY_AFTER_SECONDS


class TooManyActiveJobs(LimitExceeded):
    slug, status, title = "too-many-active-jobs", 429, "Too many active jobs"
    retry_after = RETRY_AFTER_SECONDS


class RateLimited(LimitExceeded):
    slug, status, title = "rate-limited", 429, "Too many requests"

    def __init__(self, detail: str, *, limit_value: int, retry_after: int) -> None:
        super().__init__(
            detail,
            limit="rate_limit_per_minute",
            limit_value=limit_value,
            headers={"Retry-After": str(max(1, retry_after))},
        )


class ServiceUnavailable(ServiceError):
    slug, status, title = "service-unavailable", 503, "Service unavailable"
    retry_after = RETRY_AFTER_SECONDS


class ResourcesExhausted(ServiceError):
    slug, status, title = "resources-exhausted", 503, "Not enough memory"


class WorkerLost(ServiceError):
    """A job's failure, written by the sweeper: no exception of the job's own caused it."""

    slug, title = "worker-lost", "The worker was lost"


class StorageFull(ServiceError):
    slug, status, title = "storage-full", 507, "Insufficient storage"
    retry_after = RETRY_AFTER_SECONDS


def as_service_error(exc: BaseException, *, field: str | None = None) -> ServiceError:
    """What ``exc`` means to a user, as a :class:`ServiceError`. ``field`` names the input it
    concerns (the upload's part, say); without it, the engine error's own ``field``.

    ======================  ======================  ===========================================
    exception               slug (HTTP status)      a failed job's sentence (``job_detail``)
    ======================  ======================  ===========================================
    ServiceError            its own                 its detail
    ImageTooLargeError      limit-exceeded (422)    the pixels and the limit
    ImageDecodeError        invalid-image (422)     the image could not be decoded
    other ImageError        invalid-image (422)     the image could not be read
    SpecError, OutputFor..  validation-error (422)  the engine's own sentence about the field
    other EngineError       render-failed (422)     the engine's own sentence
    MemoryError             resources-exh.. (503)   more memory than a worker may use
    OSError ENOSPC/EDQUOT   storage-full (507)      the service's storage is full (a cause too)
    OperationalError        service-unav.. (503)    the job database could not be reached
    ObjectMissing           invalid-image (422)     an input could not be read
    StorageUnavailable      service-unav.. (503)    the storage could not be reached
    anything else           internal-error (500)    an internal error, logged
    ======================  ======================  ===========================================
    """
    if isinstance(exc, ServiceError):
        return exc
    if isinstance(exc, EngineError):
        return _engine_error(exc, field or exc.field)
    if isinstance(exc, MemoryError):
        return ResourcesExhausted(
            "the request needed more memory than the service may use",
            job_detail="The render needed more memory than a worker may use; a smaller image or "
            "output size needs less.",
        )
    if _disk_full(exc):
        return StorageFull(
            "the service's storage is full; retry later",
            job_detail="The render stopped because the service's storage is full; submit the job "
            "again later.",
        )
    if isinstance(exc, ObjectMissing):  # a job's input gone from the storage
        return InvalidImage(
            "an input image of the job is missing from the storage",
            field=field or "foreground",
            job_detail="An input image of the job could not be read.",
        )
    if isinstance(exc, StorageUnavailable):
        return ServiceUnavailable(
            "the storage of inputs and outputs cannot be reached; retry shortly",
            job_detail="The storage of inputs and outputs could not be reached; submit the job "
            "again later.",
        )
    if isinstance(exc, OperationalError):
        return ServiceUnavailable(
            "the job database cannot be reached; retry shortly",
            job_detail="The job database could not be reached; submit the job again later.",
        )
    return ServiceError(
        "an unexpected error occurred; it has been logged",
        job_detail="The render failed because of an internal error; the service's log has the "
        "details.",
    )


def job_error(exc: BaseException) -> dict[str, str]:
    """The ``{"type", "detail"}`` a job that failed with ``exc`` carries
    (:func:`as_service_error`'s slug and sentence)."""
    return as_service_error(exc).job_error()


def _engine_error(exc: EngineError, field: str | None) -> ServiceError:
    if isinstance(exc, ImageTooLargeError):
        return LimitExceeded(
            f"the {field or 'input'} image has {exc.pixels} pixels, over the limit of {exc.limit}",
            limit="max_image_pixels",
            limit_value=exc.limit,
            field=field,
            job_detail=f"An input image has {exc.pixels} pixels, more than the limit of "
            f"{exc.limit}.",
        )
    if isinstance(exc, ImageDecodeError):
        role = field or "foreground"
        return InvalidImage(
            f"the {role} is not a usable image: {exc.message}",
            field=role,
            job_detail="An input image could not be decoded: it is corrupt, truncated or not in "
            "a supported format.",
        )
    if isinstance(exc, ImageError):
        return InvalidImage(
            exc.message,
            field=field or "foreground",
            job_detail="An input image of the job could not be read.",
        )
    if isinstance(exc, SpecError | OutputFormatError):
        return ValidationFailed(
            exc.message,
            field=field,
            job_detail=f"The spec cannot be rendered: {_sentence(exc)}",
        )
    return RenderFailed(exc.message, field=field, job_detail=f"The render failed: {_sentence(exc)}")


def _sentence(exc: EngineError) -> str:
    """The engine's message (written for users: it names the field and the value) as the end
    of a sentence."""
    text = exc.message.strip().rstrip(".")
    if exc.field and exc.field not in text:
        text = f"{exc.field}: {text}"
    return text + "."


# ffmpeg's last line when it is the encoder that could not write (the engine turns it into an
# ENOSPC OSError; a message read elsewhere may still carry only the text).
_DISK_FULL_TEXT = ("No space left on device", "Disk quota exceeded")


def _disk_full(exc: BaseException) -> bool:
    """Whether ``exc``, or anything in its chain of causes, is a full disk or quota."""
    seen: list[BaseException] = []
    link: BaseException | None = exc
    while link is not None and link not in seen:  # a chain can loop back on itself
        seen.append(link)
        if isinstance(link, OSError) and link.errno in DISK_FULL_ERRNOS:
            return True
        if any(text in str(link) for text in _DISK_FULL_TEXT):
            return True
        link = link.__cause__ or link.__context__
    return False
