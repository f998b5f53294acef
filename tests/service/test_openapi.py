"""The committed OpenAPI document is what the application serves, with stable operation ids,
and every error answer in it is a Problem."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

from api_helpers import BASE_URL, make_settings
from fastapi.testclient import TestClient

from engine.output_spec import REQUEST_FIELDS, OutputSpec
from engine.spec import OvertureSpec
from service.api.app import create_app
from service.api.openapi import DEFAULT_PATH, render
from service.cli import main
from service.jobspec import JOB_SPEC_FIELDS, SERVICE_FIELDS
from service.schemas import CURSOR_PATTERN, JobSpec

OPERATIONS = {
    ("post", "/v1/jobs"): "create_job",
    ("get", "/v1/jobs"): "list_jobs",
    ("get", "/v1/jobs/{job_id}"): "get_job",
    ("delete", "/v1/jobs/{job_id}"): "delete_job",
    ("get", "/v1/jobs/{job_id}/events"): "job_events",
    ("get", "/v1/jobs/{job_id}/video"): "get_video",
    ("get", "/v1/jobs/{job_id}/thumbnails"): "list_thumbnails",
    ("get", "/v1/jobs/{job_id}/thumbnails/{k}"): "get_thumbnail",
    ("get", "/v1/jobs/{job_id}/sprite.jpg"): "get_sprite",
    ("get", "/v1/jobs/{job_id}/thumbnails.vtt"): "get_thumbnails_vtt",
    ("get", "/v1/jobs/{job_id}/poster"): "get_poster",
    ("get", "/v1/jobs/{job_id}/inputs/{role}"): "get_input",
    ("get", "/v1/formats"): "list_formats",
    ("get", "/healthz"): "healthz",
    ("get", "/readyz"): "readyz",
    ("get", "/metrics"): "metrics",
    ("get", "/v1/me"): "get_me",
    ("get", "/v1/jobs/{job_id}/webhooks"): "list_webhook_deliveries",
    ("post", "/v1/jobs/{job_id}/webhooks/redeliver"): "redeliver_webhooks",
}
# Each GET but the event stream answers HEAD too, documented as "<get id>_head".
OPERATIONS.update(
    {
        ("head", path): f"{operation_id}_head"
        for (method, path), operation_id in list(OPERATIONS.items())
        if method == "get" and operation_id != "job_events"
    }
)


def test_committed_openapi_is_what_the_app_serves(tmp_path: Path) -> None:
    committed = json.loads(DEFAULT_PATH.read_text(encoding="utf-8"))
    with TestClient(create_app(make_settings(tmp_path)), base_url=BASE_URL) as client:
        served = client.get("/openapi.json").json()
    assert served == committed, "openapi/openapi.json is stale: run `overture openapi`"


def test_overture_openapi_writes_the_document_and_checks_it(tmp_path: Path, capsys) -> None:
    path = tmp_path / "openapi" / "openapi.json"
    assert main(["openapi", str(path)]) == 0
    assert path.read_text(encoding="utf-8") == DEFAULT_PATH.read_text(encoding="utf-8")
    assert main(["openapi", "--check", str(path)]) == 0
    assert main(["openapi", "--check"]) == 0  # the committed document
    path.write_text("{}\n", encoding="utf-8")
    assert main(["openapi", "--check", str(path)]) == 1
    assert path.read_text(encoding="utf-8") == "{}\n"  # --check writes nothing
    assert main(["openapi", "--check", str(tmp_path / "absent.json")]) == 1
    err = capsys.readouterr().err
    assert err.count("overture openapi: ") == 2 and "stale" in err


def test_rendering_is_deterministic(tmp_path: Path) -> None:
    app_a, app_b = create_app(make_settings(tmp_path)), create_app(make_settings(tmp_path))
    assert render(app_a) == render(app_b)


def test_operation_ids_are_stable() -> None:
    schema = json.loads(DEFAULT_PATH.read_text(encoding="utf-8"))
    found = {
        (method, path): op["operationId"]
        for path, ops in schema["paths"].items()
        for method, op in ops.items()
    }
    assert found == OPERATIONS


def test_every_error_response_is_a_problem() -> None:
    schema = json.loads(DEFAULT_PATH.read_text(encoding="utf-8"))
    for path, ops in schema["paths"].items():
        for method, op in ops.items():
            for code, response in op["responses"].items():
                if method == "head":  # HEAD answers carry no body
                    assert "content" not in response, (method, path, code)
                elif int(code) >= 400:
                    assert response["content"] == {
                        "application/problem+json": {
                            "schema": {"$ref": "#/components/schemas/Problem"}
                        }
                    }, (method, path, code)
    assert "HTTPValidationError" not in schema["components"]["schemas"]


def test_job_spec_schema_mirrors_the_engine_spec() -> None:
    engine_fields = {f.name for f in dataclasses.fields(OvertureSpec)}
    service_fields = set(SERVICE_FIELDS)
    assert service_fields == {"webhook_url", "retention_seconds"}
    assert set(JobSpec.model_fields) == engine_fields | set(REQUEST_FIELDS) | service_fields
    assert tuple(JobSpec.model_fields) == JOB_SPEC_FIELDS  # the engine's fields, in order
    output_fields = {f.name for f in dataclasses.fields(OutputSpec)}
    assert set(JobSpec.model_fields) - engine_fields - service_fields == output_fields & set(
        JobSpec.model_fields
    )
    schema = json.loads(DEFAULT_PATH.read_text(encoding="utf-8"))
    job_spec = schema["components"]["schemas"]["JobSpec"]
    assert job_spec["additionalProperties"] is False
    assert set(job_spec["properties"]) == set(JobSpec.model_fields)


def test_job_spec_descriptions_quote_the_engine_defaults() -> None:
    defaults = {**OvertureSpec().to_mapping(), **OutputSpec().to_mapping()}
    defaults["background_color"] = OvertureSpec().background_color  # as the dataclass holds it
    for name, field in JobSpec.model_fields.items():
        if name in SERVICE_FIELDS:  # the service's own: no engine default to quote
            assert field.description and field.default is None
            continue
        assert field.description is not None
        assert field.description.endswith(f"Default {defaults[name]!r}."), name


def test_create_job_documents_the_multipart_body() -> None:
    schema = json.loads(DEFAULT_PATH.read_text(encoding="utf-8"))
    body = schema["paths"]["/v1/jobs"]["post"]["requestBody"]["content"]["multipart/form-data"]
    assert body["schema"]["required"] == ["foreground"]
    assert set(body["schema"]["properties"]) == {"foreground", "background", "spec"}
    assert body["schema"]["additionalProperties"] is False  # other fields are 422
    assert body["schema"]["properties"]["spec"]["$ref"] == "#/components/schemas/JobSpec"
    assert body["encoding"]["spec"] == {"contentType": "application/json"}
    post = schema["paths"]["/v1/jobs"]["post"]
    assert "invalid-image" in post["responses"]["422"]["description"]
    assert {"400", "403", "413", "415", "422", "429"} <= set(post["responses"])


def test_document_says_what_the_api_enforces() -> None:
    schema = json.loads(DEFAULT_PATH.read_text(encoding="utf-8"))
    paths = schema["paths"]
    cursor = next(p for p in paths["/v1/jobs"]["get"]["parameters"] if p["name"] == "cursor")
    assert cursor["schema"]["pattern"] == CURSOR_PATTERN
    events = paths["/v1/jobs/{job_id}/events"]["get"]["responses"]["200"]["content"]
    item = events["text/event-stream"]["itemSchema"]
    assert item["properties"]["event"] == {"enum": ["status", "progress"]}
    video = paths["/v1/jobs/{job_id}/video"]["get"]
    assert any(p["name"] == "Range" and p["in"] == "header" for p in video["parameters"])
    assert "Range" in video["responses"]["400"]["description"]
    for path, operations in paths.items():
        for method, operation in operations.items():
            assert "400" in operation["responses"], (method, path)  # the Host guard
            if method in ("post", "delete"):
                assert "403" in operation["responses"], (method, path)  # the Origin guard


def test_document_describes_auth_and_the_webhooks() -> None:
    schema = json.loads(DEFAULT_PATH.read_text(encoding="utf-8"))
    assert schema["openapi"].startswith("3.1")
    assert schema["components"]["securitySchemes"]["bearer"] == {
        "type": "http",
        "scheme": "bearer",
        "description": schema["components"]["securitySchemes"]["bearer"]["description"],
    }
    get_job = schema["paths"]["/v1/jobs/{job_id}"]["get"]
    assert get_job["security"] == [{"bearer": []}, {}]
    assert {"401", "429"} <= set(get_job["responses"])
    assert "security" not in schema["paths"]["/healthz"]["get"]
    assert set(schema["webhooks"]) == {"job.succeeded", "job.failed", "job.canceled"}
    post = schema["webhooks"]["job.succeeded"]["post"]
    assert {p["name"] for p in post["parameters"]} == {
        "webhook-id",
        "webhook-timestamp",
        "webhook-signature",
    }
    body = post["requestBody"]["content"]["application/json"]["schema"]
    event = schema["components"]["schemas"][body["$ref"].rsplit("/", 1)[1]]
    assert set(event["properties"]) == {"type", "timestamp", "data"}
    assert set(event["properties"]["type"]["enum"]) == set(schema["webhooks"])
    job = schema["components"]["schemas"]["Job"]["properties"]
    assert {"expires_at", "signed_links"} <= set(job)
