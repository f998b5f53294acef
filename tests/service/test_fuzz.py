"""Schemathesis against the app, in-process, with every check but one (issue 9, "Fuzzing in the
test suite"): no 5xx, no answer outside the OpenAPI document, on a fixed seed and a bounded
budget. The one check left out, ``use_after_free``, contradicts a documented contract (see
:data:`CONFIG`).

The app runs on a temporary data folder with its real job store and queue and no worker: the
POST cases that pass create real, queued jobs; the other operations mostly meet random ids
(404), their 4xx answers checked against the document like any other.

Bounds: :data:`MAX_EXAMPLES` per operation and phase (examples, coverage, fuzzing). An event
stream of a queued job never ends without a worker: the one ``job_events`` operation gets a
request timeout, at which schemathesis's ASGI transport keeps the events sent so far and
validates them as a stream. A stateful run (schemathesis's state machine, chaining POST to
the job's routes) was tried and left out: its generation feeds on responses, so Hypothesis
reports it as a flaky strategy under a fixed seed.

Run alone (prints the case count and the time)::

    .venv/bin/python -m pytest -q -p no:cacheprovider tests/service/test_fuzz.py
"""

from __future__ import annotations

import json
import shutil
import tempfile
import time
from collections import Counter
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import jsonschema_rs
import pytest
import schemathesis
from api_helpers import make_settings
from hypothesis import HealthCheck, settings
from schemathesis.specs.openapi.checks import negative_data_rejection

from service.api.app import create_app, open_accounts, open_backends

SEED = 20261216
# Examples per operation and phase; about 60 s in all on the 2-core test machine.
MAX_EXAMPLES = 300
# A queued job's event stream never ends in an app with no worker: this is how long the fuzzer
# listens to one (every other operation answers at once).
EVENTS_TIMEOUT_SECONDS = 0.6

CONFIG = {
    "seed": SEED,
    "generation": {"max-examples": MAX_EXAMPLES, "deterministic": True},
    "checks": {
        # Positive data is what the JSON Schema allows, and some of it is still refused with a
        # documented 422: bytes that are not an image (a schema cannot say "decodes as PNG"),
        # a spec string that is not a JobSpec, a cursor of the right alphabet that decodes to
        # no position. Everything else the checks demand as they are.
        "positive_data_acceptance": {"expected-statuses": ["2xx", "304", "404", "409", "422"]},
        # The one check left out: it takes every 2xx DELETE to remove the resource, while
        # DELETE of a queued or running job cancels it (202) and the job stays readable as
        # canceled, the documented contract (a finished job's DELETE removes it: 204).
        "use_after_free": {"enabled": False},
    },
}

calls: Counter[str] = Counter()
statuses: Counter[int] = Counter()


def _fuzzed_app() -> Any:
    """The app on a fresh data folder with its store and queue open (the transport does not
    run the lifespan). Built when the module is collected: schemathesis's lazy loading from a
    fixture does not work with pytest 9 (it reads ``Function._nodeid``)."""
    settings_ = make_settings(
        Path(tempfile.mkdtemp(prefix="overture-fuzz-")),
        # Schemathesis's ASGI client sends Host: testserver; the guards stay on for the rest.
        allowed_hosts=["testserver"],
        max_queued_jobs=10_000,
        # Thousands of requests from one address in a few seconds: the rate limit (its own
        # tests are in test_rate_limits.py) would answer most of them 429.
        rate_limit_per_minute=1_000_000,
    )
    app = create_app(settings_)
    app.state.store, app.state.queue = open_backends(settings_)
    open_accounts(app, settings_, app.state.store)
    return app


APP = _fuzzed_app()
schema = schemathesis.openapi.from_asgi(
    "/openapi.json", APP, config=schemathesis.Config.from_dict(CONFIG)
)


@pytest.fixture(scope="module", autouse=True)
def close_app() -> Iterator[None]:
    yield
    APP.state.queue.close()
    APP.state.store.close()
    shutil.rmtree(APP.state.settings.data_dir, ignore_errors=True)


@pytest.fixture(scope="module", autouse=True)
def report(request: pytest.FixtureRequest) -> Iterator[None]:
    started = time.monotonic()
    yield
    elapsed = time.monotonic() - started
    total = sum(calls.values())
    line = (
        f"schemathesis: {total} cases in {elapsed:.1f} s (seed {SEED}, {MAX_EXAMPLES} examples "
        f"per operation and phase); statuses {dict(sorted(statuses.items()))}; per operation "
        f"{dict(sorted(calls.items()))}"
    )
    # Past pytest's capture, so that the count shows in every run (the closing note quotes it).
    capture = request.config.pluginmanager.get_plugin("capturemanager")
    if capture is not None:
        with capture.global_and_fixture_disabled():
            print(f"\n{line}", flush=True)
    else:
        print(line)


@schema.parametrize()
@settings(
    deadline=None,
    derandomize=True,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much],
)
def test_api_conforms_to_its_openapi_document(case: Any) -> None:
    kwargs: dict[str, Any] = {}
    if case.operation.definition.raw.get("operationId") == "job_events":
        kwargs["timeout"] = EVENTS_TIMEOUT_SECONDS
    _unique_idempotency_key(case)
    if _negative_body_that_is_valid(case):
        kwargs["excluded_checks"] = [negative_data_rejection]
    response = case.call_and_validate(**kwargs)
    calls[case.operation.label] += 1
    statuses[response.status_code] += 1
    assert response.status_code < 500, response.text


def _unique_idempotency_key(case: Any) -> None:
    """A fresh key per case: a key seen before answers with the first job before any check
    (the contract), so the deterministic generator's repeats ("0", "00", ...) would turn a
    later, schema-violating request into that 200. Lengths stay within 1..256, so a case
    meant to violate the header's length still does."""
    headers = case.headers or {}
    key = headers.get("Idempotency-Key")
    if isinstance(key, str) and 1 <= len(key) <= 240:
        headers["Idempotency-Key"] = f"{key}~{sum(calls.values())}"
        case.headers = headers


def _submit_body_validator() -> Any:
    document = APP.openapi()
    schema = dict(
        document["paths"]["/v1/jobs"]["post"]["requestBody"]["content"]["multipart/form-data"][
            "schema"
        ]
    )
    schema["components"] = document["components"]  # where its $ref points
    return jsonschema_rs.Draft202012Validator(schema)


SUBMIT_BODY = _submit_body_validator()


def _negative_body_that_is_valid(case: Any) -> bool:
    """A POST body schemathesis labels schema-violating whose instance the schema accepts: its
    mutation did not take (seen: ``angles`` items made strings while ``angles`` came out
    null). Accepting it is right, so the negative-data check is not asked of that one case;
    every other check still is, and a truly invalid body is still required to be refused."""
    if case.operation.definition.raw.get("operationId") != "create_job":
        return False
    meta = getattr(case, "meta", None)
    components = getattr(meta, "components", {}) if meta is not None else {}
    body_negative = any(
        str(getattr(location, "value", location)) == "body" and info.mode.is_negative
        for location, info in components.items()
    )
    if not body_negative or not isinstance(case.body, dict):
        return False
    # Plain JSON values for the validator: a file part (bytes, or schemathesis's Binary) is a
    # string to the schema.
    instance = json.loads(json.dumps(case.body, default=lambda _file: "file"))
    return bool(SUBMIT_BODY.is_valid(instance))
