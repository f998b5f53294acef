"""The service's errors and the one place that turns any exception into problem+json.

Every error answer is ``application/problem+json`` (RFC 9457) with a stable ``type``
``https://overture.dev/problems/<slug>``::

    ServiceError                      slug / status / title on the class
    ├── BadRequest                    bad-request (400): a malformed multipart body
    ├── NotFound                      not-found (404): unknown or malformed job id, past the end
    ├── JobNotDone                    job-not-done (409): an output of a job that has not succeeded
    ├── UnsupportedMediaType          unsupported-media-type (415): POST not multipart/form-data
    ├── RangeNotSatisfiable           range-not-satisfiable (416): a Range past the end of a file
    ├── Forbidden                     forbidden (403): a cross-origin request or Host not allowed
    ├── ValidationFailed              validation-error (422): ``errors`` and, for one, ``field``
    │   ├── InvalidImage              invalid-image (422): an upload that is not a usable image
    │   ├── UnknownSpecField          unknown-spec-field (422): a spec key nobody knows
    │   └── IdempotencyKeyReused      idempotency-key-reused (422): a key sent with another request
    ├── LimitExceeded                 limit-exceeded (422): ``limit`` and ``limit_value``
    │   ├── PayloadTooLarge           payload-too-large (413): the request body
    │   └── QueueFull                 queue-full (429): too many queued jobs, with Retry-After
    ├── ServiceUnavailable            service-unavailable (503): database or queue down
    └── StorageFull                   storage-full (507): no room for the files

:func:`problem_response` also maps the engine's :class:`~engine.errors.EngineError` tree,
FastAPI's ``RequestValidationError``, Starlette's ``HTTPException`` (unknown routes, 405),
SQLAlchemy's ``OperationalError`` (503 with Retry-After) and anything else (500, without the
exception's text, which may hold paths or SQL).
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from engine.errors import EngineError, ImageDecodeError, ImageTooLargeError

log = logging.getLogger(__name__)

PROBLEM_BASE = "https://overture.dev/problems/"
PROBLEM_MEDIA_TYPE = "application/problem+json"
# How long a client should wait before retrying after a 429 / 503.
RETRY_AFTER_SECONDS = 5


class ServiceError(Exception):
    """Base of the errors the API raises on purpose; the class decides slug, status, title."""

    slug = "internal-error"
    status = 500
    title = "Internal server error"

    def __init__(
        self,
        detail: str,
        *,
        headers: dict[str, str] | None = None,
        **extensions: Any,
    ) -> None:
        super().__init__(detail)
        self.detail = detail
        self.headers = headers or {}
        self.extensions = extensions


class BadRequest(ServiceError):
    slug, status, title = "bad-request", 400, "Malformed request"


class NotFound(ServiceError):
    slug, status, title = "not-found", 404, "Not found"


class Forbidden(ServiceError):
    slug, status, title = "forbidden", 403, "Forbidden"


class JobNotDone(ServiceError):
    slug, status, title = "job-not-done", 409, "The job has not succeeded"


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

    def __init__(self, detail: str, *, limit: str, limit_value: int | float) -> None:
        super().__init__(
            detail,
            limit=limit,
            limit_value=limit_value,
            headers={"Retry-After": str(RETRY_AFTER_SECONDS)},
        )


class ServiceUnavailable(ServiceError):
    slug, status, title = "service-unavailable", 503, "Service unavailable"

    def __init__(self, detail: str, **extensions: Any) -> None:
        super().__init__(detail, headers={"Retry-After": str(RETRY_AFTER_SECONDS)}, **extensions)


class StorageFull(ServiceError):
    slug, status, title = "storage-full", 507, "Insufficient storage"

    def __init__(self, detail: str, **extensions: Any) -> None:
        super().__init__(detail, headers={"Retry-After": str(RETRY_AFTER_SECONDS)}, **extensions)


# Titles of the statuses Starlette raises itself as HTTPException.
_HTTP_SLUGS: dict[int, tuple[str, str]] = {
    400: ("bad-request", "Malformed request"),
    404: ("not-found", "Not found"),
    405: ("method-not-allowed", "Method not allowed"),
    413: ("payload-too-large", "Request body too large"),
    415: ("unsupported-media-type", "Unsupported media type"),
}


def problem(
    status: int,
    slug: str,
    title: str,
    detail: str,
    *,
    instance: str | None = None,
    headers: dict[str, str] | None = None,
    **extensions: Any,
) -> JSONResponse:
    """A problem+json response."""
    body: dict[str, Any] = {
        "type": PROBLEM_BASE + slug,
        "title": title,
        "status": status,
        "detail": detail,
    }
    if instance is not None:
        body["instance"] = instance
    body.update(extensions)
    return ProblemResponse(body, status_code=status, headers=headers, media_type=PROBLEM_MEDIA_TYPE)


class ProblemResponse(JSONResponse):
    """A JSON response that cannot fail to render: an error answer quoting a client's value
    (a lone surrogate, a NaN) must not turn into a second error and a 500."""

    def render(self, content: Any) -> bytes:
        try:
            return super().render(content)
        except (TypeError, ValueError):  # UnicodeEncodeError is a ValueError
            return super().render(_renderable(content))


def _renderable(value: Any) -> Any:
    """``value`` with what strict JSON in UTF-8 cannot hold replaced by readable text."""
    if isinstance(value, dict):
        return {_renderable(str(k)): _renderable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_renderable(v) for v in value]
    if isinstance(value, str):
        return value.encode("utf-8", "backslashreplace").decode("utf-8")
    if isinstance(value, float) and not math.isfinite(value):
        return repr(value)
    if value is None or isinstance(value, bool | int | float):
        return value
    return _renderable(repr(value))


def _allowed_methods(request: Request) -> list[str]:
    # Starlette's 405 names only the first route that matched the path; a path served by
    # several routes (GET and POST /v1/jobs) allows the methods of all of them. FastAPI keeps
    # an included router's routes on the router it wraps.
    methods: set[str] = set()
    pending = list(request.app.router.routes)
    while pending:
        route = pending.pop()
        inner = getattr(route, "original_router", None)
        if inner is not None:
            pending.extend(inner.routes)
            continue
        match, _ = route.matches(request.scope)
        if match != Match.NONE:  # PARTIAL: the path matched, the method did not
            methods |= getattr(route, "methods", None) or set()
    return sorted(methods)


def as_service_error(exc: BaseException, request: Request | None = None) -> ServiceError:
    """The :class:`ServiceError` an exception means to a client."""
    if isinstance(exc, ServiceError):
        return exc
    if isinstance(exc, ImageTooLargeError):
        return LimitExceeded(
            exc.message, limit="max_image_pixels", limit_value=exc.limit, field=exc.field
        )
    if isinstance(exc, ImageDecodeError):
        return InvalidImage(exc.message, field=exc.field or "foreground")
    if isinstance(exc, EngineError):  # SpecError and the rest: bad input, named by field
        return ValidationFailed(exc.message, field=exc.field)
    if isinstance(exc, RequestValidationError):
        errors = [_validation_item(e) for e in exc.errors()]
        detail = "; ".join(f"{e['field']}: {e['message']}" for e in errors) or "invalid request"
        return ValidationFailed(detail, errors=errors)
    if isinstance(exc, StarletteHTTPException):
        slug, title = _HTTP_SLUGS.get(exc.status_code, ("http-error", "HTTP error"))
        detail = str(exc.detail)
        if exc.status_code == 404 and detail == "Not Found":
            detail = "no such resource; the API is under /v1"
        headers = dict(exc.headers or {})
        if exc.status_code == 405 and request is not None:
            headers["Allow"] = ", ".join(_allowed_methods(request)) or headers.get("Allow", "")
            detail = f"{request.method} is not allowed here; allowed: {headers['Allow']}"
        error = ServiceError(detail, headers=headers)
        error.slug, error.status, error.title = slug, exc.status_code, title
        return error
    if isinstance(exc, OperationalError):
        return ServiceUnavailable("the job database cannot be reached; retry shortly")
    return ServiceError("an unexpected error occurred; it has been logged")


def _validation_item(error: dict[str, Any]) -> dict[str, Any]:
    # FastAPI's locations look like ("query", "limit") or ("path", "k"); clients want the name.
    where = ("body", "query", "path", "header", "cookie")
    loc = [str(part) for part in error.get("loc", ()) if part not in where]
    return {"field": ".".join(loc) or "request", "message": str(error.get("msg", "invalid"))}


async def problem_response(request: Request, exc: Exception) -> JSONResponse:
    """The one exception handler: every error the API answers goes through here."""
    error = as_service_error(exc, request)
    if error.status >= 500 and not isinstance(exc, ServiceError | OperationalError):
        log.error("unhandled error on %s %s", request.method, request.url.path, exc_info=exc)
    elif isinstance(exc, OperationalError):
        log.warning("database unavailable on %s: %s", request.url.path, exc)
    return problem(
        error.status,
        error.slug,
        error.title,
        error.detail,
        instance=request.url.path,
        headers=error.headers,
        **error.extensions,
    )


def install_error_handler(app: FastAPI) -> None:
    """Route every exception type the API can meet to :func:`problem_response`."""
    for exc_type in (
        ServiceError,
        EngineError,
        RequestValidationError,
        StarletteHTTPException,
        OperationalError,
        Exception,
    ):
        app.add_exception_handler(exc_type, problem_response)
