"""A webhook receiver on loopback for the tests: a real HTTP server in a thread that answers
each POST with the next status of a script (the last one repeats) and keeps what it got."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


@dataclass
class Receipt:
    headers: dict[str, str]
    body: bytes
    at: float
    status: int


@dataclass
class Receiver:
    url: str
    statuses: list[int]
    receipts: list[Receipt] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def next_status(self) -> int:
        with self.lock:
            index = min(len(self.receipts), len(self.statuses) - 1)
            return self.statuses[index]

    def got(self) -> list[Receipt]:
        with self.lock:
            return list(self.receipts)


@contextmanager
def webhook_receiver(*statuses: int) -> Iterator[Receiver]:
    """A receiver at ``http://127.0.0.1:<free port>/hook`` answering ``statuses`` in turn."""
    receiver: Receiver | None = None

    class Handler(BaseHTTPRequestHandler):
        def do_POST(self) -> None:  # noqa: N802 (http.server's name)
            assert receiver is not None
            body = self.rfile.read(int(self.headers.get("content-length", "0")))
            status = receiver.next_status()
            with receiver.lock:
                receiver.receipts.append(
                    Receipt(
                        {k.lower(): v for k, v in self.headers.items()}, body, time.time(), status
                    )
                )
            self.send_response(status)
            if 300 <= status < 400:
                self.send_header("Location", receiver.url + "/moved")
            self.send_header("content-length", "0")
            self.end_headers()

        def log_message(self, format: str, *args: object) -> None:
            pass

    server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
    receiver = Receiver(f"http://127.0.0.1:{server.server_address[1]}/hook", list(statuses))
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    try:
        yield receiver
    finally:
        server.shutdown()
        server.server_close()
