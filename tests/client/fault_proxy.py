"""A real TCP proxy in front of a real service that breaks chosen answers the way networks
and load balancers do: a connection cut in the middle of a body, an answer lost after the
service acted on the request, a 503 from the proxy itself. It is not a mock of the service:
every request it does not break reaches ``overture serve`` unchanged (but for
``Connection: close``: one request per connection, so that a fault hits exactly one)."""

from __future__ import annotations

import contextlib
import socket
import threading
from dataclasses import dataclass, field


@dataclass
class Fault:
    """Break the next request whose request line starts with ``method path_prefix``.

    ``kind``: ``"cut"`` forwards it and closes the connection after ``after`` bytes of the
    answer's body; ``"lose"`` forwards it, reads the whole answer and closes without sending
    it (kept in ``lost``); ``"answer"`` sends ``raw`` instead of forwarding.
    """

    method: str
    path_prefix: str
    kind: str
    after: int = 0
    raw: bytes = b""
    lost: bytes = b""
    used: threading.Event = field(default_factory=threading.Event)

    def matches(self, request_line: str) -> bool:
        method, _, rest = request_line.partition(" ")
        return method == self.method and rest.startswith(self.path_prefix)


@dataclass
class Seen:
    request_line: str
    headers: dict[str, str]
    status: int | None = None


def problem_answer(status: int, reason: str, slug: str, retry_after: int) -> bytes:
    body = (
        f'{{"type": "https://overture.dev/problems/{slug}", "title": "{reason}", '
        f'"status": {status}, "detail": "the proxy is {reason.lower()}"}}'
    ).encode()
    head = (
        f"HTTP/1.1 {status} {reason}\r\nContent-Type: application/problem+json\r\n"
        f"Retry-After: {retry_after}\r\nContent-Length: {len(body)}\r\nConnection: close\r\n\r\n"
    ).encode()
    return head + body


class FaultProxy:
    def __init__(self, upstream_port: int) -> None:
        self.upstream = ("127.0.0.1", upstream_port)
        self.listener = socket.create_server(("127.0.0.1", 0))
        self.port = self.listener.getsockname()[1]
        self.url = f"http://127.0.0.1:{self.port}"
        self.faults: list[Fault] = []
        self.seen: list[Seen] = []
        self.lock = threading.Lock()
        self.thread = threading.Thread(target=self._accept, daemon=True)
        self.thread.start()

    def add(self, fault: Fault) -> Fault:
        with self.lock:
            self.faults.append(fault)
        return fault

    def requests(self, method: str, path_prefix: str) -> list[Seen]:
        probe = Fault(method, path_prefix, "none")
        with self.lock:
            return [s for s in self.seen if probe.matches(s.request_line)]

    def close(self) -> None:
        with contextlib.suppress(OSError):
            self.listener.close()

    def _accept(self) -> None:
        while True:
            try:
                conn, _ = self.listener.accept()
            except OSError:
                return
            threading.Thread(target=self._serve, args=(conn,), daemon=True).start()

    def _take(self, request_line: str) -> Fault | None:
        with self.lock:
            for fault in self.faults:
                if fault.matches(request_line):
                    self.faults.remove(fault)
                    return fault
        return None

    def _serve(self, conn: socket.socket) -> None:
        with conn, contextlib.suppress(OSError):
            data = b""
            while b"\r\n\r\n" not in data:
                chunk = conn.recv(65536)
                if not chunk:
                    return
                data += chunk
            head, body = data.split(b"\r\n\r\n", 1)
            lines = head.decode("latin-1").split("\r\n")
            headers = {}
            for line in lines[1:]:
                name, _, value = line.partition(":")
                headers[name.strip().lower()] = value.strip()
            length = int(headers.get("content-length", "0"))
            while len(body) < length:
                chunk = conn.recv(65536)
                if not chunk:
                    return
                body += chunk
            seen = Seen(lines[0], headers)
            with self.lock:
                self.seen.append(seen)
            fault = self._take(lines[0])
            if fault is not None and fault.kind == "answer":
                conn.sendall(fault.raw)
                fault.used.set()
                return
            kept = [line for line in lines[1:] if not line.lower().startswith("connection:")]
            forwarded = "\r\n".join([lines[0], *kept, "Connection: close"]) + "\r\n\r\n"
            with socket.create_connection(self.upstream) as up:
                up.sendall(forwarded.encode("latin-1") + body)
                self._relay(up, conn, seen, fault)

    def _relay(
        self, up: socket.socket, conn: socket.socket, seen: Seen, fault: Fault | None
    ) -> None:
        head = b""  # the answer's first bytes, for its status
        held = b""  # what a fault holds back
        while True:
            chunk = up.recv(65536)
            if not chunk:
                break
            if seen.status is None:
                head += chunk
                if b"\r\n" in head:
                    seen.status = int(head.split(b" ", 2)[1])
            if fault is None:
                conn.sendall(chunk)
                continue
            held += chunk
            if fault.kind == "cut" and b"\r\n\r\n" in held:
                end = held.index(b"\r\n\r\n") + 4 + fault.after
                if len(held) >= end:
                    conn.sendall(held[:end])
                    fault.used.set()
                    return  # both connections close: the client sees a body cut short
        if fault is not None and fault.kind == "lose":
            fault.lost = held
            fault.used.set()
        elif fault is not None:
            conn.sendall(held)  # a cut past the end of the body: the whole answer


def redirect_answer(status: int, location: str) -> bytes:
    return (
        f"HTTP/1.1 {status} Temporary Redirect\r\nLocation: {location}\r\n"
        "Content-Length: 0\r\nConnection: close\r\n\r\n"
    ).encode()
