"""problem+json: the one exception handler of the API, and the OpenAPI descriptions of its
answers shared by the routers.

What an exception means (slug, status, title, detail) is decided by
:func:`service.errors.as_service_error`, for the worker as for the API; this module adds the
HTTP framework's own exceptions (FastAPI's ``RequestValidationError``, Starlette's
``HTTPException``: unknown routes, 405) and writes the answer. A 500 never carries the
exception's text, which may hold paths or SQL.
"""

from __future__ import annotations

import logging
import math
from typing import Any

from fastapi import FastAPI, Request
from fastapi.exceptions import RequestValidationError
from fastapi.responses import JSONResponse
from sqlalchemy.exc import OperationalError
from starlette.exceptions import HTTPException as StarletteHTTPException
from starlette.routing import Match

from engine.errors import EngineError
from service.errors import ServiceError, ValidationFailed, as_service_error

log = logging.getLogger(__name__)

PROBLEM_BASE = "https://overture.dev/problems/"
PROBLEM_MEDIA_TYPE = "application/problem+json"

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


def http_service_error(exc: BaseException, request: Request) -> ServiceError:
    """The :class:`ServiceError` an exception means to a client: FastAPI's and Starlette's
    own (which only the API meets) here, every other by :func:`service.errors.as_service_error`."""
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
        if exc.status_code == 405:
            headers["Allow"] = ", ".join(_allowed_methods(request)) or headers.get("Allow", "")
            detail = f"{request.method} is not allowed here; allowed: {headers['Allow']}"
        error = ServiceError(detail, headers=headers)
        error.slug, error.status, error.title = slug, exc.status_code, title
        return error
    return as_service_error(exc)


def _validation_item(error: dict[str, Any]) -> dict[str, Any]:
    # FastAPI's locations look like ("query", "limit") or ("path", "k"); clients want the name.
    where = ("body", "query", "path", "header", "cookie")
    loc = [str(part) for part in error.get("loc", ()) if part not in where]
    return {"field": ".".join(loc) or "request", "message": str(error.get("msg", "invalid"))}


async def problem_response(request: Request, exc: Exception) -> JSONResponse:
    """The one exception handler: every error the API answers goes through here."""
    error = http_service_error(exc, request)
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


PROBLEM_REF = {"$ref": "#/components/schemas/Problem"}

_DESCRIPTIONS: dict[int, str] = {
    400: "Malformed request (bad-request).",
    401: "Auth is on and the API key is missing, unknown or revoked (unauthorized), with "
    "WWW-Authenticate: Bearer.",
    403: "A signed link that was tampered with (forbidden) or has expired (link-expired).",
    404: "No such job or file (not-found); another API key's job is not found either.",
    410: "The job's retention ended and its files are deleted (expired).",
    409: "The job has not succeeded yet (job-not-done), or has no webhook (no-webhook).",
    413: "Request body over max_upload_bytes (payload-too-large).",
    415: "Not multipart/form-data (unsupported-media-type).",
    416: "Range past the end of the file (range-not-satisfiable).",
    422: "Invalid input: validation-error, invalid-image, unknown-spec-field or "
    "limit-exceeded (limit, limit_value).",
    429: "Too many queued jobs (queue-full), too many queued or running jobs of this API key "
    "(too-many-active-jobs), or too many requests (rate-limited), with Retry-After.",
    503: "Database or queue unreachable (service-unavailable), with Retry-After.",
    507: "No room for the files: free space under min_free_bytes, or the disk filled up "
    "while the upload was written (storage-full), with Retry-After.",
}


def problems(*statuses: int) -> dict[int | str, dict[str, Any]]:
    """``responses=`` entries for these statuses, each a Problem."""
    return {
        status: {
            "description": _DESCRIPTIONS[status],
            "content": {PROBLEM_MEDIA_TYPE: {"schema": PROBLEM_REF}},
        }
        for status in statuses
    }
