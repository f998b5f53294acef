"""API keys in the HTTP API: auth auto / required / off, 401 with WWW-Authenticate, /v1/me,
/metrics for admins, and the isolation matrix: two keys and an admin on every route and method
of the app (read from the app itself, so a route added later is covered too)."""

from __future__ import annotations

import re
import uuid

import pytest
from api_helpers import PROBLEMS, assert_problem, image_bytes, run_worker, submit
from waiting import wait_for

from service.api.openapi import api_routes
from service.keys import KeyStore
from service.store import JobStore

OPEN = ("/healthz", "/readyz", "/v1/formats")


def keys_of(client) -> KeyStore:
    return KeyStore(JobStore.from_url(client.settings.resolved_database_url).engine)


def bearer(key: str) -> dict[str, str]:
    return {"Authorization": f"Bearer {key}"}


def test_auto_is_off_on_loopback_without_keys_and_on_after_the_first(client) -> None:
    assert client.get("/v1/me").json() == {"auth": "off", "key": None}
    assert submit(client).status_code == 202  # no key needed yet
    made = keys_of(client).create("pipeline")
    # Every API process turns auth on within a second of the first key (its cache).
    response = wait_for(
        lambda: (r := client.get("/v1/me")).status_code == 401 and r,
        timeout=5,
        what="auth to turn on",
    )
    assert_problem(response, 401, "unauthorized")
    assert response.headers["www-authenticate"].startswith("Bearer")
    assert_problem(client.get("/v1/jobs"), 401, "unauthorized")
    unknown = client.get("/v1/me", headers=bearer("ov_" + "x" * 43))
    assert_problem(unknown, 401, "unauthorized")
    assert 'error="invalid_token"' in unknown.headers["www-authenticate"]
    me = client.get("/v1/me", headers=bearer(made.key))
    assert me.status_code == 200
    assert me.json() == {
        "auth": "on",
        "key": {"id": made.record.id, "name": "pipeline", "admin": False},
    }
    for path in OPEN:
        assert client.get(path).status_code == 200, path
    assert client.get("/").status_code == 200  # the page asks for the key itself
    assert keys_of(client).get(made.record.id).last_used_at is not None


def test_revoked_key_stops_working(client) -> None:
    keys = keys_of(client)
    made = keys.create("ci")
    headers = bearer(made.key)
    wait_for(lambda: client.get("/v1/me", headers=headers).status_code == 200, timeout=5)
    assert keys.revoke(made.record.id)
    wait_for(
        lambda: client.get("/v1/me", headers=headers).status_code == 401,
        timeout=5,
        what="the revoked key to be refused",
    )
    assert not keys.revoke(made.record.id)  # revoked once


def test_required_needs_a_key_even_on_loopback_and_off_needs_none(client_with) -> None:
    required = client_with(auth="required")
    assert_problem(required.get("/v1/jobs"), 401, "unauthorized")
    assert required.get("/healthz").status_code == 200
    off = client_with(auth="off")
    keys_of(off).create("unused")
    assert off.get("/v1/me").json() == {"auth": "off", "key": None}
    assert off.get("/v1/jobs").status_code == 200


def test_auto_is_on_when_bound_beyond_loopback(client_with) -> None:
    # Bound to every interface (the Host guard then accepts any name): never open by accident.
    exposed = client_with(host="0.0.0.0")
    assert_problem(exposed.get("/v1/jobs"), 401, "unauthorized")


def test_metrics_need_an_admin_key_unless_public(client_with) -> None:
    client = client_with(auth="required")
    keys = keys_of(client)
    user, admin = keys.create("user"), keys.create("ops", admin=True)
    assert_problem(client.get("/metrics"), 401, "unauthorized")
    assert_problem(client.get("/metrics", headers=bearer(user.key)), 403, "forbidden")
    metrics = client.get("/metrics", headers=bearer(admin.key))
    assert metrics.status_code == 200 and "overture_jobs" in metrics.text
    public = client_with(auth="required", metrics_public=True)
    assert public.get("/metrics").status_code == 200


def test_idempotency_keys_are_scoped_to_the_api_key(client_with) -> None:
    client = client_with(auth="required")
    keys = keys_of(client)
    a, b = keys.create("a"), keys.create("b")
    same = {"Idempotency-Key": "nightly-build-1"}
    first = submit(client, {"frames": 3}, headers={**bearer(a.key), **same})
    other = submit(client, {"frames": 3}, headers={**bearer(b.key), **same})
    assert first.status_code == other.status_code == 202
    assert first.json()["id"] != other.json()["id"]
    again = submit(client, {"frames": 3}, headers={**bearer(a.key), **same})
    assert again.status_code == 200 and again.json()["id"] == first.json()["id"]
    # The key reused by A with another request is still A's conflict, not B's.
    reused = submit(client, {"frames": 4}, headers={**bearer(a.key), **same})
    assert_problem(reused, 422, "idempotency-key-reused")


# -- the isolation matrix ---------------------------------------------------------------------


def _url(path: str, job_id: str) -> str:
    return path.replace("{job_id}", job_id).replace("{k}", "0").replace("{role}", "foreground")


def _job_routes(app) -> list[tuple[str, str]]:
    """(method, path) of every route of the app under a job id, HEAD included."""
    found = []
    for route in api_routes(app):
        if "{job_id}" in route.path:
            found.extend((method, route.path) for method in sorted(route.methods or ()))
    return found


@pytest.fixture
def three_keys(client_with):
    client = client_with(auth="required")
    keys = keys_of(client)
    owner, other, admin = keys.create("a"), keys.create("b"), keys.create("root", admin=True)
    return client, bearer(owner.key), bearer(other.key), bearer(admin.key)


def test_another_keys_job_is_404_on_every_route_and_method(three_keys) -> None:
    client, owner, other, admin = three_keys
    job = submit(client, {"frames": 3, "hold": 1}, foreground=image_bytes(), headers=owner)
    assert job.status_code == 202
    job_id = job.json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    routes = _job_routes(client.app)
    methods = {method for method, _ in routes}
    assert {"GET", "HEAD", "POST", "DELETE"} <= methods
    assert len({path for _, path in routes}) >= 9  # job, events, files, webhooks, ...
    missing = uuid.uuid4().hex
    # DELETE last: it deletes the job for whoever may.
    for method, path in sorted(routes, key=lambda r: r[0] == "DELETE"):
        url = _url(path, job_id)
        refused = client.request(method, url, headers=other)
        nothing = client.request(method, _url(path, missing), headers=other)
        assert refused.status_code == 404, (method, path, refused.text)
        if method != "HEAD":
            body = refused.json()
            assert body["type"] == PROBLEMS + "not-found"
            # The same answer as for an id that names no job (the id itself aside).
            assert body["detail"].replace(job_id, "ID") == nothing.json()["detail"].replace(
                missing, "ID"
            ), (method, path)
        if method == "DELETE":
            continue
        mine = client.request(method, url, headers=owner)
        root = client.request(method, url, headers=admin)
        assert mine.status_code != 404, (method, path, mine.text)
        assert root.status_code == mine.status_code, (method, path, root.text)
    assert client.get(f"/v1/jobs/{job_id}", headers=owner).status_code == 200  # B deleted nothing
    assert client.delete(f"/v1/jobs/{job_id}", headers=admin).status_code == 204


def test_each_key_lists_its_own_jobs_and_an_admin_all(three_keys) -> None:
    client, owner, other, admin = three_keys
    mine = {submit(client, headers=owner).json()["id"] for _ in range(2)}
    theirs = {submit(client, headers=other).json()["id"]}

    def listed(headers: dict[str, str]) -> set[str]:
        response = client.get("/v1/jobs", params={"limit": 100}, headers=headers)
        assert response.status_code == 200
        return {job["id"] for job in response.json()["items"]}

    assert listed(owner) == mine
    assert listed(other) == theirs
    assert listed(admin) == mine | theirs


def test_every_api_route_needs_the_key(three_keys) -> None:
    client, *_ = three_keys
    for route in api_routes(client.app):
        if route.path in OPEN or not route.path.startswith(("/v1/", "/metrics")):
            continue  # the probes, and the page with its static files
        for method in sorted(route.methods or ()):
            url = re.sub(r"\{[a-z_]+\}", "0", route.path.replace("{job_id}", uuid.uuid4().hex))
            response = client.request(method, url)
            assert response.status_code == 401, (method, route.path, response.status_code)
            assert response.headers["www-authenticate"].startswith("Bearer")


def test_with_auth_off_the_rate_is_counted_per_client_address(client_with) -> None:
    client = client_with(rate_limit_per_minute=3)
    answers = [client.get("/v1/jobs") for _ in range(4)]
    assert [a.status_code for a in answers] == [200, 200, 200, 429]
    assert answers[0].headers["ratelimit-policy"] == '"default";q=3;w=60'
    assert answers[0].headers["ratelimit"].startswith('"default";r=2;t=')
    body = assert_problem(answers[3], 429, "rate-limited")
    assert body["limit"] == "rate_limit_per_minute" and body["limit_value"] == 3
    assert 1 <= int(answers[3].headers["retry-after"]) <= 60
    assert client.get("/healthz").status_code == 200  # the probes are never limited
