"""Cross-site requests and headers (issue 9, point 13): a web page cannot POST or DELETE jobs on
a local service (Origin / Sec-Fetch-Site), DNS rebinding is refused by the Host check, every
answer says ``X-Content-Type-Options: nosniff`` and job JSON is ``Cache-Control: no-store``."""

from __future__ import annotations

import json
import socket
from pathlib import Path

import pytest
from api_helpers import (
    PROBLEM,
    assert_problem,
    make_settings,
    run_worker,
    served_in_thread,
    submit,
)

from service.api.guards import host_allowed, normalise_origin, split_host
from service.store import JobStore

# -- Host -----------------------------------------------------------------------------------


@pytest.mark.parametrize(
    "host",
    ["localhost", "LOCALHOST:8000", "127.0.0.1", "127.0.0.1:65535", "[::1]", "[::1]:8000"],
)
def test_loopback_names_are_served_by_default(client, host: str) -> None:
    assert client.get("/healthz", headers={"Host": host}).status_code == 200


@pytest.mark.parametrize(
    "host",
    [
        "evil.example",
        "evil.example:8000",
        "127.0.0.1.evil.example",
        "localhost.evil.example",
        "127.0.0.2",
        "",
        "localhost:99999",
        "localhost:80:80",
        "[::1",
        "user@localhost",
        "local host",
    ],
)
def test_another_host_is_400_by_default(client, host: str) -> None:
    # A DNS-rebinding page: its own name, resolved to the loopback address.
    response = client.get("/v1/jobs", headers={"Host": host})
    body = assert_problem(response, 400, "bad-request")
    assert body["field"] == "Host" and "OVERTURE_ALLOWED_HOSTS" in body["detail"]
    assert response.headers["x-content-type-options"] == "nosniff"


def test_a_rebinding_post_creates_no_job(client) -> None:
    response = submit(client, headers={"Host": "evil.example:8000"})
    assert_problem(response, 400, "bad-request")
    assert client.get("/v1/jobs").json()["items"] == []


def test_any_host_when_bound_to_another_address(client_with) -> None:
    c = client_with(host="0.0.0.0")
    assert c.get("/healthz", headers={"Host": "overture.example:8000"}).status_code == 200


def test_allowed_hosts_setting(client_with) -> None:
    c = client_with(allowed_hosts=["api.example", "*.internal.example", "localhost:9000"])
    for host in ("api.example", "API.example:8443", "a.internal.example", "localhost:9000"):
        assert c.get("/healthz", headers={"Host": host}).status_code == 200, host
    for host in ("internal.example", "localhost", "localhost:9001", "evil.example"):
        assert_problem(c.get("/healthz", headers={"Host": host}), 400, "bad-request")
    star = client_with(allowed_hosts=["*"])
    assert star.get("/healthz", headers={"Host": "anything.example"}).status_code == 200


def test_allowed_hosts_from_the_environment(monkeypatch) -> None:
    from service.settings import Settings

    monkeypatch.setenv("OVERTURE_ALLOWED_HOSTS", "a.example, b.example")
    assert Settings().allowed_hosts == ["a.example", "b.example"]


def test_host_parsing() -> None:
    assert split_host("[::1]:8000") == ("[::1]", 8000)
    assert split_host("Example.COM") == ("example.com", None)
    assert split_host("a:b:c") is None
    assert not host_allowed("x", [])
    assert host_allowed("x:1", None)
    assert normalise_origin("HTTP://LocalHost:80") == "http://localhost"
    assert normalise_origin("https://a.example:8443") == "https://a.example:8443"
    assert normalise_origin("null") is None
    assert normalise_origin("file://") is None


@pytest.fixture
def live_port(tmp_path: Path):
    with served_in_thread(make_settings(tmp_path)) as port:
        yield port


def raw_get(port: int, request: bytes) -> tuple[bytes, dict]:
    with socket.create_connection(("127.0.0.1", port), timeout=10) as sock:
        sock.sendall(request)
        answer = b""
        while not answer.rstrip().endswith(b"}"):
            chunk = sock.recv(65_536)
            if not chunk:
                break
            answer += chunk
    head, _, body = answer.partition(b"\r\n\r\n")
    return head, json.loads(body)


def test_live_rebinding_host_is_refused(live_port: int) -> None:
    head, body = raw_get(
        live_port, b"GET /v1/jobs HTTP/1.1\r\nHost: evil.example:8000\r\nConnection: close\r\n\r\n"
    )
    assert head.startswith(b"HTTP/1.1 400") and PROBLEM.encode() in head
    assert body["field"] == "Host"


def test_live_request_without_host_is_refused(live_port: int) -> None:
    head, body = raw_get(live_port, b"GET /v1/jobs HTTP/1.0\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 400"), head
    assert body["field"] == "Host"


# -- Origin ---------------------------------------------------------------------------------

EVIL = "http://evil.example"


@pytest.mark.parametrize(
    "headers",
    [
        {"Origin": EVIL},
        {"Origin": "null"},
        {"Origin": "http://localhost:3000"},  # another origin on the same host: same-site
        {"Origin": "https://localhost"},  # another scheme
        {"Origin": "garbage"},
        {"Sec-Fetch-Site": "cross-site"},
        {"Sec-Fetch-Site": "same-site"},
        {"Origin": "http://localhost", "Sec-Fetch-Site": "cross-site"},
        {"Origin": EVIL, "Sec-Fetch-Site": "cross-site"},
    ],
)
def test_cross_origin_post_is_403_and_creates_no_job(client, headers: dict) -> None:
    response = submit(client, headers=headers)
    body = assert_problem(response, 403, "forbidden")
    assert "OVERTURE_ALLOWED_ORIGINS" in body["detail"]
    assert response.headers["x-content-type-options"] == "nosniff"
    assert client.get("/v1/jobs").json()["items"] == []


@pytest.mark.parametrize("method", ["DELETE", "PUT", "PATCH"])
def test_cross_origin_delete_and_others_are_403(client, method: str) -> None:
    job_id = submit(client).json()["id"]
    response = client.request(method, f"/v1/jobs/{job_id}", headers={"Origin": EVIL})
    assert_problem(response, 403, "forbidden")
    assert client.get(f"/v1/jobs/{job_id}").json()["status"] == "queued"


@pytest.mark.parametrize(
    "headers",
    [
        {},  # curl, a pipeline: not a browser
        {"Origin": "http://localhost"},  # the page served by the service itself
        {"Origin": "http://LOCALHOST:80"},
        {"Sec-Fetch-Site": "same-origin"},
        {"Sec-Fetch-Site": "none"},
        {"Origin": "http://localhost", "Sec-Fetch-Site": "same-origin"},
    ],
)
def test_same_origin_and_non_browser_posts_are_accepted(client, headers: dict) -> None:
    assert submit(client, headers=headers).status_code == 202


def test_the_own_origin_follows_the_host(client) -> None:
    headers = {"Host": "127.0.0.1:8123", "Origin": "http://127.0.0.1:8123"}
    assert submit(client, headers=headers).status_code == 202
    headers = {"Host": "127.0.0.1:8123", "Origin": "http://localhost:8123"}
    assert_problem(submit(client, headers=headers), 403, "forbidden")


def test_safe_methods_are_not_checked(client) -> None:
    for headers in ({"Origin": EVIL}, {"Sec-Fetch-Site": "cross-site"}):
        assert client.get("/v1/jobs", headers=headers).status_code == 200
        assert client.head("/healthz", headers=headers).status_code == 200


def test_allowed_origins_setting(client_with) -> None:
    c = client_with(allowed_origins=["https://app.example", "http://localhost:3000"])
    for origin in ("https://app.example", "https://APP.example:443", "http://localhost:3000"):
        headers = {"Origin": origin, "Sec-Fetch-Site": "cross-site"}
        assert submit(c, headers=headers).status_code == 202, origin
    assert submit(c, headers={"Origin": "http://localhost"}).status_code == 202  # its own
    assert_problem(submit(c, headers={"Origin": EVIL}), 403, "forbidden")
    star = client_with(allowed_origins=["*"])
    assert submit(star, headers={"Origin": EVIL}).status_code == 202


# -- headers on every answer ------------------------------------------------------------------


def assert_nosniff(response) -> None:
    assert response.headers.get("x-content-type-options") == "nosniff", (
        response.request.method,
        response.request.url,
        response.status_code,
    )


def test_every_answer_is_nosniff_and_job_json_is_no_store(client) -> None:
    job_id = submit(client, {"frames": 2, "hold": 0, "format": "gif"}).json()["id"]
    queued = submit(client).json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    base = f"/v1/jobs/{job_id}"
    json_answers = [
        client.get(base),
        client.head(base),
        client.get("/v1/jobs"),
        client.get(f"{base}/thumbnails"),
        client.get("/healthz"),
        client.get("/readyz"),
    ]
    problems = [
        client.get("/v1/jobs/" + "0" * 32),
        client.get("/nothing"),
        client.put("/v1/jobs"),
        client.get("/v1/jobs?limit=0"),
        client.get(f"/v1/jobs/{queued}/video"),
        client.get(f"{base}/video", headers={"Range": "bytes=999999999-"}),
        client.get("/static/app.js%00"),
    ]
    files = [
        client.get(f"{base}/video"),
        client.head(f"{base}/video"),
        client.get(f"{base}/video", headers={"Range": "bytes=0-9"}),
        client.get(f"{base}/thumbnails/0"),
        client.get(f"{base}/sprite.jpg"),
        client.get(f"{base}/thumbnails.vtt"),
        client.get("/"),
        client.get("/static/app.js"),
        client.get("/openapi.json"),
        client.get("/metrics"),
    ]
    etag = files[0].headers["etag"]
    files.append(client.get(f"{base}/video", headers={"If-None-Match": etag}))
    assert files[-1].status_code == 304
    with client.stream("GET", f"{base}/events") as events:
        assert events.headers["content-type"].startswith("text/event-stream")
        assert_nosniff(events)
        assert events.headers["cache-control"] == "no-store"
        assert "succeeded" in "".join(events.iter_text())
    for response in json_answers + problems:
        assert_nosniff(response)
        assert response.headers["cache-control"] == "no-store", response.request.url
    for response in problems:
        assert response.headers["content-type"].startswith(PROBLEM)
    for response in files:
        assert_nosniff(response)
        assert "cache-control" in response.headers


def test_a_500_is_nosniff_too(client) -> None:
    job_id = submit(client).json()["id"]
    store = JobStore.from_url(client.settings.resolved_database_url)
    store.claim(job_id, "w1", 60)
    assert store.succeed(job_id, "w1", {"broken": True}, render_seconds=1.0)
    store.close()
    response = client.get(f"/v1/jobs/{job_id}")
    assert_problem(response, 500, "internal-error")
    assert_nosniff(response)
    assert response.headers["cache-control"] == "no-store"
