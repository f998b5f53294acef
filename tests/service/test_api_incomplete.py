"""A request whose body did not arrive whole never creates a job (issue 9, point 4).

Cut inside the ``spec`` part, shorter or longer than its Content-Length, ended without the
closing boundary, or abandoned by the client mid-body: each is a 400 ``bad-request`` where an
answer can still be sent, and nothing is stored. Checked in-process and, since framing is the
server's business, with a raw socket against a real uvicorn.
"""

from __future__ import annotations

import json
import socket
import threading
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
import uvicorn
from api_helpers import (
    PROBLEM,
    assert_problem,
    image_bytes,
    make_settings,
)
from waiting import wait_for

from service.api.app import create_app

BOUNDARY = "overture-test-boundary"
CONTENT_TYPE = f"multipart/form-data; boundary={BOUNDARY}"


def multipart(spec: dict[str, Any]) -> bytes:
    """A whole multipart body: the foreground, then the spec, then the closing boundary."""
    return (
        (
            f"--{BOUNDARY}\r\n"
            'Content-Disposition: form-data; name="foreground"; filename="a.png"\r\n'
            "Content-Type: image/png\r\n\r\n"
        ).encode()
        + image_bytes()
        + (
            f"\r\n--{BOUNDARY}\r\n"
            'Content-Disposition: form-data; name="spec"\r\n\r\n'
            f"{json.dumps(spec)}\r\n"
            f"--{BOUNDARY}--\r\n"
        ).encode()
    )


SPEC = {"frames": 7, "hold": 3, "background_color": "red", "format": "gif"}


def cut_inside_the_spec(body: bytes) -> bytes:
    return body[: body.index(b'"background_color"')]


def assert_no_job(client) -> None:
    assert client.get("/v1/jobs").json()["items"] == []
    files = client.settings.files_path
    assert not files.exists() or not any(files.iterdir())


# -- in-process: what an ASGI server (or a proxy re-framing the body) may hand over ----------


def test_the_whole_body_is_accepted(client) -> None:
    response = client.post(
        "/v1/jobs", content=multipart(SPEC), headers={"Content-Type": CONTENT_TYPE}
    )
    assert response.status_code == 202, response.text
    assert response.json()["spec"]["frames"] == 7


@pytest.mark.parametrize(
    "cut",
    [
        cut_inside_the_spec,
        lambda body: body[: -len(f"--{BOUNDARY}--\r\n")],  # every part, no closing boundary
        lambda body: body[: -len("-\r\n")],  # "--boundary-": one hyphen short
        lambda body: body[: len(body) // 3],  # inside the image
    ],
    ids=["inside-spec", "no-closing-boundary", "half-closing-boundary", "inside-image"],
)
def test_a_body_cut_off_is_400_and_stores_nothing(client, cut) -> None:
    response = client.post(
        "/v1/jobs", content=cut(multipart(SPEC)), headers={"Content-Type": CONTENT_TYPE}
    )
    body = assert_problem(response, 400, "bad-request")
    assert "did not arrive whole" in body["detail"]
    assert_no_job(client)


@pytest.mark.parametrize("delta", [1, 100, -1])
def test_a_body_not_of_its_content_length_is_400(client, delta: int) -> None:
    whole = multipart(SPEC)

    def chunks() -> Iterator[bytes]:  # a generator, so the client does not set the length
        yield whole

    response = client.post(
        "/v1/jobs",
        content=chunks(),
        headers={"Content-Type": CONTENT_TYPE, "Content-Length": str(len(whole) + delta)},
    )
    body = assert_problem(response, 400, "bad-request")
    assert str(len(whole) + delta) in body["detail"]
    assert_no_job(client)


@pytest.mark.parametrize("length", ["+10", " 10", "1_0", "-1", "²", "0x10"])
def test_a_content_length_that_is_not_digits_is_400(client, length: str) -> None:
    response = client.post(
        "/v1/jobs",
        content=iter([b"x" * 10]),
        # latin-1, as HTTP/1.1 carries header bytes ("²" is a digit to str.isdigit).
        headers={"Content-Type": CONTENT_TYPE, "Content-Length": length.encode("latin-1")},
    )
    assert_problem(response, 400, "bad-request")


# -- a real uvicorn, a raw socket --------------------------------------------------------------


class LiveServer:
    """The app under uvicorn in a thread; counts the POST /v1/jobs calls the app finished, so
    a test knows the server is done with a request it could not answer (no sleeps)."""

    def __init__(self, tmp_path: Path) -> None:
        self.settings = make_settings(tmp_path)
        self.app = create_app(self.settings)
        self.posts_done = 0
        self.server = uvicorn.Server(
            uvicorn.Config(
                self.counting, host="127.0.0.1", port=0, log_level="warning", interface="asgi3"
            )
        )
        self.thread = threading.Thread(target=self.server.run, daemon=True)

    async def counting(self, scope, receive, send) -> None:
        try:
            await self.app(scope, receive, send)
        finally:
            if scope["type"] == "http" and scope["method"] == "POST":
                self.posts_done += 1

    def __enter__(self) -> LiveServer:
        self.thread.start()
        wait_for(lambda: self.server.started, timeout=20, interval=0.01, what="uvicorn")
        self.port = self.server.servers[0].sockets[0].getsockname()[1]
        return self

    def __exit__(self, *exc: object) -> None:
        self.server.should_exit = True
        self.thread.join(timeout=10)

    def send(self, head: bytes, body: bytes, *, half_close: bool = False) -> bytes:
        """Send a raw request; returns everything the server sent back until it closed the
        connection or one whole response arrived."""
        with socket.create_connection(("127.0.0.1", self.port), timeout=20) as sock:
            sock.sendall(head + body)
            if half_close:
                sock.shutdown(socket.SHUT_WR)
            answer = b""
            while True:
                try:
                    chunk = sock.recv(65_536)
                except ConnectionResetError:
                    break
                if not chunk:
                    break
                answer += chunk
                head_part, sep, rest = answer.partition(b"\r\n\r\n")
                length = next(
                    (
                        int(line.split(b":", 1)[1])
                        for line in head_part.split(b"\r\n")
                        if line.lower().startswith(b"content-length:")
                    ),
                    None,
                )
                if sep and length is not None and len(rest) >= length:
                    break
            return answer

    def jobs(self) -> list[dict[str, Any]]:
        import httpx

        response = httpx.get(f"http://127.0.0.1:{self.port}/v1/jobs", timeout=10)
        return response.json()["items"]


@pytest.fixture
def live(tmp_path: Path) -> Iterator[LiveServer]:
    with LiveServer(tmp_path) as server:
        yield server


def head(length: int | None, *, chunked: bool = False) -> bytes:
    lines = ["POST /v1/jobs HTTP/1.1", "Host: 127.0.0.1", f"Content-Type: {CONTENT_TYPE}"]
    lines.append("Transfer-Encoding: chunked" if chunked else f"Content-Length: {length}")
    return ("\r\n".join(lines) + "\r\n\r\n").encode()


def assert_400_problem(answer: bytes) -> None:
    status_line, _, rest = answer.partition(b"\r\n")
    assert status_line.startswith(b"HTTP/1.1 400"), answer[:300]
    headers, _, body = rest.partition(b"\r\n\r\n")
    assert PROBLEM.encode() in headers.lower()
    problem = json.loads(body)
    assert problem["type"].endswith("/bad-request"), problem


def test_live_the_whole_body_is_accepted(live: LiveServer) -> None:
    body = multipart(SPEC)
    answer = live.send(head(len(body)), body)
    assert answer.startswith(b"HTTP/1.1 202"), answer[:300]
    assert len(live.jobs()) == 1


def test_live_a_chunked_body_ended_inside_the_spec_is_400(live: LiveServer) -> None:
    # HTTP says the body is complete (the last chunk came); multipart says it is not.
    part = cut_inside_the_spec(multipart(SPEC))
    chunked = f"{len(part):x}\r\n".encode() + part + b"\r\n0\r\n\r\n"
    assert_400_problem(live.send(head(None, chunked=True), chunked))
    assert live.jobs() == []


def test_live_a_body_cut_inside_the_spec_with_a_matching_length_is_400(live: LiveServer) -> None:
    # What a proxy that re-frames a cut-off upload hands on: the length is right, the
    # multipart body is not whole.
    part = cut_inside_the_spec(multipart(SPEC))
    assert_400_problem(live.send(head(len(part)), part))
    assert live.jobs() == []


def test_live_a_body_shorter_than_its_content_length_creates_no_job(live: LiveServer) -> None:
    # The client sends all but 100 declared bytes and closes its side: no answer can reach it,
    # and the request must leave nothing behind.
    body = multipart(SPEC)
    answer = live.send(head(len(body) + 100), body, half_close=True)
    assert answer == b"" or answer.startswith(b"HTTP/1.1 400"), answer[:300]
    wait_for(lambda: live.posts_done == 1, timeout=20, what="the server to finish the request")
    assert live.jobs() == []
    assert not any(live.settings.files_path.iterdir())


def test_live_a_client_gone_inside_the_spec_creates_no_job(live: LiveServer) -> None:
    body = multipart(SPEC)
    live.send(head(len(body)), cut_inside_the_spec(body), half_close=True)
    wait_for(lambda: live.posts_done == 1, timeout=20, what="the server to finish the request")
    assert live.jobs() == []


def test_an_api_starting_removes_upload_copies_a_dead_process_left(tmp_path) -> None:
    """A process killed mid-upload leaves its scratch copy; the next API to start removes it
    once it is old (a fresh one may be another API process's upload in progress)."""
    import os
    import time

    from api_helpers import api_client, make_settings

    settings = make_settings(tmp_path)
    settings.scratch_path.mkdir(parents=True)
    stale = settings.scratch_path / "upload-0123-foreground"
    fresh = settings.scratch_path / "upload-4567-foreground"
    other = settings.scratch_path / "jobs"
    for path in (stale, fresh):
        path.write_bytes(b"part of an upload")
    other.mkdir()
    hours_ago = time.time() - 2 * 3600
    os.utime(stale, (hours_ago, hours_ago))
    with api_client(settings) as client:
        assert client.get("/healthz").status_code == 200
    assert not stale.exists()
    assert fresh.exists() and other.is_dir()
