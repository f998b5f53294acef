"""Waiting in tests: poll a condition against a deadline (never a sleep as synchronisation),
and pick a free loopback port. Shared by the service, scale and browser test folders."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable
from typing import Any


def free_port() -> int:
    """A TCP port on 127.0.0.1 that nothing listens on right now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def wait_for(
    condition: Callable[[], Any],
    *,
    timeout: float,
    interval: float = 0.05,
    what: str = "",
    retry_on: tuple[type[BaseException], ...] = (Exception,),
) -> Any:
    """Poll ``condition`` until it returns something truthy and return that; fail after
    ``timeout`` seconds. An exception in ``retry_on`` counts as "not yet" (a server coming up
    or going down) and is shown if time runs out."""
    deadline = time.monotonic() + timeout
    last_error: BaseException | None = None
    while True:
        try:
            value = condition()
        except retry_on as exc:
            last_error, value = exc, None
        if value:
            return value
        if time.monotonic() > deadline:
            detail = f" (last error: {last_error!r})" if last_error else ""
            raise AssertionError(f"timed out after {timeout}s waiting for {what}{detail}")
        time.sleep(interval)
