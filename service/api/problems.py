"""OpenAPI descriptions of the problem+json answers, shared by the routers."""

from __future__ import annotations

from typing import Any

from service.errors import PROBLEM_MEDIA_TYPE

PROBLEM_REF = {"$ref": "#/components/schemas/Problem"}

_DESCRIPTIONS: dict[int, str] = {
    400: "Malformed request (bad-request).",
    404: "No such job or file (not-found).",
    409: "The job has not succeeded yet (job-not-done).",
    413: "Request body over max_upload_bytes (payload-too-large).",
    415: "Not multipart/form-data (unsupported-media-type).",
    416: "Range past the end of the file (range-not-satisfiable).",
    422: "Invalid input: validation-error, invalid-image, unknown-spec-field or "
    "limit-exceeded (limit, limit_value).",
    429: "Too many queued jobs (queue-full), with Retry-After.",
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
