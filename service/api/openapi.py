"""The OpenAPI document: FastAPI's, with every error answer described as a Problem.

``overture openapi`` (:mod:`service.cli.openapi`) writes ``openapi/openapi.json`` with
:func:`render`; a test keeps the committed file equal to what the application serves.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.routing import APIRoute

from service.api.guards import UNSAFE_METHODS
from service.api.http_headers import RANGE_PATTERN
from service.api.problems import PROBLEM_MEDIA_TYPE
from service.schemas import Problem

DEFAULT_PATH = Path(__file__).resolve().parents[2] / "openapi" / "openapi.json"
_PROBLEM = {PROBLEM_MEDIA_TYPE: {"schema": {"$ref": "#/components/schemas/Problem"}}}


def build_openapi(app: FastAPI) -> dict[str, Any]:
    """The schema of ``app``, cached on it like FastAPI's own."""
    if app.openapi_schema is not None:
        return app.openapi_schema
    schema = get_openapi(
        title=app.title,
        version=app.version,
        description=app.description,
        routes=app.routes,
        webhooks=app.webhooks.routes,
    )
    components = schema.setdefault("components", {}).setdefault("schemas", {})
    problem = Problem.model_json_schema(ref_template="#/components/schemas/{model}")
    components.update(problem.pop("$defs", {}))
    components["Problem"] = problem
    # FastAPI adds its own 422 body (HTTPValidationError); ours is a Problem like every error.
    for path in schema.get("paths", {}).values():
        for operation in path.values():
            for code, response in operation.get("responses", {}).items():
                if code.isdigit() and int(code) >= 400:
                    response["content"] = _PROBLEM
                    if code == "422" and response.get("description") == "Validation Error":
                        response["description"] = "Invalid input (validation-error)."
    # What a receiver answers is not ours to validate: a webhook lists only its 2xx.
    for webhook in schema.get("webhooks", {}).values():
        for operation in webhook.values():
            operation["responses"] = {"2XX": {"description": "Delivered (within 10 s)."}}
    for name in ("HTTPValidationError", "ValidationError"):
        components.pop(name, None)
    paths = schema.get("paths", {})
    _describe_create_job(paths.get("/v1/jobs", {}).get("post"))
    _describe_events(paths.get("/v1/jobs/{job_id}/events", {}).get("get"))
    for path, operations in paths.items():
        for method, operation in operations.items():
            _add_guard_problems(method, operation)
            if path.startswith("/v1/jobs/{job_id}/") and "206" in operation["responses"]:
                _describe_range(operation)
    _add_security(schema)
    _add_head_operations(app, paths)
    schema["components"]["schemas"] = dict(sorted(components.items()))
    schema = _nullable_as_type_lists(schema)
    app.openapi_schema = schema
    return schema


# What the guards (service.api.guards) answer on any route, and the create_job body's rules
# that a JSON Schema of the form cannot carry on its own.
_HOST_PROBLEM = "The Host header is not one this service answers for (bad-request; see " + (
    "OVERTURE_ALLOWED_HOSTS), or a malformed request (bad-request)."
)
_ORIGIN_PROBLEM = (
    "A browser's cross-origin request from an origin not allowed (forbidden; Origin and "
    "Sec-Fetch-Site, see OVERTURE_ALLOWED_ORIGINS)."
)
_CREATE_422 = (
    "Invalid input: validation-error (an unknown or repeated form field, a spec that is not a "
    "JSON object of JobSpec fields, a non-finite number, invalid Unicode, nesting deeper than 8 "
    "levels), invalid-image (an upload that does not decode as an image: its bytes decide, not "
    "its name or Content-Type), unknown-spec-field, or limit-exceeded (limit, limit_value)."
)


def _problem(description: str) -> dict[str, Any]:
    return {"description": description, "content": _PROBLEM}


def _add_guard_problems(method: str, operation: dict[str, Any]) -> None:
    responses = operation.setdefault("responses", {})
    responses.setdefault("400", _problem(_HOST_PROBLEM))
    if method.upper() in UNSAFE_METHODS:
        responses.setdefault("403", _problem(_ORIGIN_PROBLEM))
    operation["responses"] = dict(sorted(responses.items()))


# Paths the authentication middleware lets through without a key (service.api.auth).
_OPEN_OPERATIONS = frozenset({"healthz", "readyz", "list_formats"})
_UNAUTHORIZED = (
    "Auth is on (OVERTURE_AUTH) and the API key is missing, unknown or revoked "
    "(unauthorized), with WWW-Authenticate: Bearer."
)
_RATE_LIMITED = (
    "Over OVERTURE_RATE_LIMIT_PER_MINUTE (rate-limited), with Retry-After and the "
    "RateLimit / RateLimit-Policy headers."
)


def _add_security(schema: dict[str, Any]) -> None:
    """The bearer scheme, on every operation but the probes: a key is needed once auth is
    on (``auto`` turns it on off loopback or once a key exists), so each operation accepts a
    key or nothing (``{}``); 401 and 429 are answered by the middleware on any of them."""
    schema["components"]["securitySchemes"] = {
        "bearer": {
            "type": "http",
            "scheme": "bearer",
            "description": "An API key (ov_...) from `overture keys create`; not needed "
            "while auth is off. Signed links (signed_links of a job) need none.",
        }
    }
    for operations in schema.get("paths", {}).values():
        for operation in operations.values():
            if operation.get("operationId") in _OPEN_OPERATIONS:
                continue
            operation["security"] = [{"bearer": []}, {}]
            responses = operation.setdefault("responses", {})
            responses.setdefault("401", _problem(_UNAUTHORIZED))
            responses.setdefault("429", _problem(_RATE_LIMITED))
            operation["responses"] = dict(sorted(responses.items()))


def _describe_create_job(operation: dict[str, Any] | None) -> None:
    """The multipart body as the API reads it: no other fields, the spec a JSON part."""
    if operation is None:
        return
    content = operation["requestBody"]["content"]["multipart/form-data"]
    body = content["schema"]
    body["additionalProperties"] = False
    body["description"] = (
        "Exactly these parts, each at most once; any other field is 422. An empty unnamed "
        "file part counts as absent. The body must arrive whole (its Content-Length, the "
        "closing boundary), else 400."
    )
    image = "an image Pillow decodes (PNG, JPEG, WebP, GIF, BMP, TIFF, ...); anything else is 422"
    body["properties"]["foreground"]["description"] = f"The image that skews in (or out): {image}."
    body["properties"]["background"]["description"] = f"Optional image behind it: {image}."
    body["properties"]["spec"] = {
        "$ref": "#/components/schemas/JobSpec",
        "description": "A JSON object of JobSpec fields (a text part); unknown fields, NaN, "
        "Infinity and numbers past float64 are refused (422). Absent or empty: every default.",
    }
    content["encoding"] = {
        "spec": {"contentType": "application/json"},
        "foreground": {"contentType": "image/*"},
        "background": {"contentType": "image/*"},
    }
    operation["responses"]["422"]["description"] = _CREATE_422


def _describe_events(operation: dict[str, Any] | None) -> None:
    """Each event of the stream: ``event`` status or progress, ``data`` the Job JSON."""
    if operation is None:
        return
    stream = operation["responses"]["200"]["content"]["text/event-stream"]
    # With itemSchema, "schema" would describe the whole stream (OpenAPI 3.2's reading).
    stream.pop("schema", None)
    stream["itemSchema"] = {
        "type": "object",
        "required": ["event", "data", "id"],
        "properties": {
            "event": {"enum": ["status", "progress"]},
            "data": {
                "type": "string",
                "contentMediaType": "application/json",
                "contentSchema": {"$ref": "#/components/schemas/Job"},
                "description": "The Job, as GET /v1/jobs/{job_id} answers it.",
            },
            "id": {"type": "string", "pattern": "^[1-9][0-9]*$"},
            "retry": {"type": "integer"},
        },
    }


def _describe_range(operation: dict[str, Any]) -> None:
    parameters = operation.setdefault("parameters", [])
    parameters.append(
        {
            "name": "Range",
            "in": "header",
            "required": False,
            "schema": {"type": "string", "pattern": RANGE_PATTERN},
            "description": "Bytes to send (206, several ranges as multipart/byteranges); a "
            "malformed one is 400, one starting past the end 416.",
        }
    )
    operation["responses"]["400"] = _problem(
        "A malformed Range header, or a Host not allowed (bad-request)."
    )


def _add_head_operations(app: FastAPI, paths: dict[str, Any]) -> None:
    """A ``head`` operation beside each GET that also answers HEAD: the GET's parameters and
    status codes, no bodies (operation id ``<get id>_head``)."""
    for route in api_routes(app):
        if "HEAD" not in (route.methods or ()) or route.include_in_schema:
            continue
        get = paths.get(route.path, {}).get("get")
        if get is None or "head" in paths[route.path]:
            continue
        responses = {
            code: {"description": response["description"]}
            for code, response in get["responses"].items()
        }
        head: dict[str, Any] = {
            "tags": get.get("tags", []),
            "summary": f"Headers of: {get.get('summary', get['operationId'])}",
            "description": "The GET's status and headers, without a body.",
            "operationId": f"{get['operationId']}_head",
            "responses": responses,
        }
        if "parameters" in get:
            head["parameters"] = get["parameters"]
        paths[route.path] = {**paths[route.path], "head": head}


def api_routes(app: FastAPI) -> list[APIRoute]:
    """Every APIRoute of ``app``, those of included routers too, by path and methods."""
    # FastAPI keeps an included router's routes on the router it wraps (original_router).
    pending, found = list(app.routes), []
    while pending:
        route = pending.pop()
        inner = getattr(route, "original_router", None)
        if inner is not None:
            pending.extend(inner.routes)
        elif isinstance(route, APIRoute):
            found.append(route)
    return sorted(found, key=lambda r: (r.path, sorted(r.methods or ())))


def _nullable_as_type_lists(node: Any) -> Any:
    """``anyOf: [{type: T, ...}, {type: null}]`` (pydantic's ``T | None``) as the equivalent
    ``type: [T, null]``: the same instances, and a fuzzer mutating one branch of the anyOf
    no longer produces "negative" values that the other branch accepts."""
    if isinstance(node, list):
        return [_nullable_as_type_lists(item) for item in node]
    if not isinstance(node, dict):
        return node
    node = {key: _nullable_as_type_lists(value) for key, value in node.items()}
    branches = node.get("anyOf")
    if isinstance(branches, list) and len(branches) == 2 and {"type": "null"} in branches:
        other = branches[0] if branches[1] == {"type": "null"} else branches[1]
        if isinstance(other.get("type"), str) and "$ref" not in other and "anyOf" not in other:
            merged = {key: value for key, value in node.items() if key != "anyOf"}
            merged.update(other)
            merged["type"] = [other["type"], "null"]
            if "enum" in other:
                merged["enum"] = [*other["enum"], None]
            return merged
    return node


def render(app: FastAPI) -> str:
    """The document as committed: indented JSON, UTF-8, one final newline."""
    return json.dumps(app.openapi(), indent=2, ensure_ascii=False) + "\n"
