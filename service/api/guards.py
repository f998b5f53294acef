"""Request guards for a service reachable from browsers: Host, Origin, and the headers every
answer carries. One pure ASGI middleware, :class:`RequestGuards`, installed by ``create_app``
outside everything else, so that even an unknown route, a static file or an event stream goes
through it.

In order, for every HTTP request:

1. **Path.** A path holding a control character (NUL, a newline, ...) names nothing: 404
   ``not-found``, before any route sees it (Starlette's route patterns end in ``$``, which also
   matches before a final newline).
2. **Host** (DNS rebinding). A page on ``evil.example`` whose name is made to resolve to
   127.0.0.1 talks to a local service as its own origin; only the ``Host`` header tells. It
   must be in ``Settings.allowed_hosts`` (default: the loopback names ``localhost``,
   ``127.0.0.1``, ``[::1]``, any port, when ``Settings.host`` is a loopback address; any host
   otherwise; ``*`` allows any; ``*.example.com`` a domain's subdomains). A missing or other
   Host is **400** ``bad-request``: the request names an authority this server does not serve,
   which is a malformed request for it (RFC 9112 3.2 answers a missing or invalid Host with
   400; Django and Starlette's TrustedHostMiddleware do the same), not a matter of who asks.
3. **Origin** (cross-site request forgery). An unsafe request (POST, PUT, PATCH, DELETE) from
   a browser must come from the service's own origin (the request's scheme and Host) or one in
   ``Settings.allowed_origins`` (``*`` allows any), else **403** ``forbidden``. A browser says
   where a request comes from in ``Sec-Fetch-Site`` (``same-origin`` and ``none``, a request the
   user typed, pass) and in ``Origin``; a request with neither is not from a browser (curl, a
   pipeline) and passes, as nothing a web page can make omits both on an unsafe method. The
   rules follow Go 1.25's ``net/http.CrossOriginProtection``.
4. **Headers.** Every answer gets ``X-Content-Type-Options: nosniff``; an answer with no
   ``Cache-Control`` of its own gets ``no-store`` (job JSON, lists, problems, health: they
   change from one moment to the next and are nobody else's to keep; files and the page set
   their own, revalidated with ETags).

Refusals are problem+json like every error, and carry the same headers.
"""

from __future__ import annotations

import ipaddress
import json
from collections.abc import Iterable

from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.problems import PROBLEM_BASE, PROBLEM_MEDIA_TYPE
from service.errors import BadRequest, Forbidden, NotFound, ServiceError
from service.settings import Settings

UNSAFE_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})
LOOPBACK_HOSTS = ("localhost", "127.0.0.1", "[::1]")
_DEFAULT_PORTS = {"http": 80, "https": 443}
_CONTROL = frozenset(chr(c) for c in (*range(0x20), 0x7F))


def is_loopback(host: str) -> bool:
    """Whether a listening address is the loopback interface (127.0.0.0/8, ::1, localhost)."""
    name = host.strip().strip("[]").lower()
    if name == "localhost":
        return True
    try:
        return ipaddress.ip_address(name).is_loopback
    except ValueError:
        return False


def default_allowed_hosts(settings: Settings) -> list[str] | None:
    """The Host names accepted: the setting, else the loopback names when bound to loopback,
    else any (None)."""
    if settings.allowed_hosts is not None:
        return None if "*" in settings.allowed_hosts else list(settings.allowed_hosts)
    return list(LOOPBACK_HOSTS) if is_loopback(settings.host) else None


def split_host(value: str) -> tuple[str, int | None] | None:
    """``name[:port]`` or ``[v6]:port`` -> (lower-case name, port); None if malformed."""
    value = value.strip().lower()
    if not value:
        return None
    if value.startswith("["):
        end = value.find("]")
        if end < 0:
            return None
        name, rest = value[: end + 1], value[end + 1 :]
        if rest and not rest.startswith(":"):
            return None
        port_text = rest[1:] if rest else ""
    else:
        name, _, port_text = value.partition(":")
        if ":" in port_text:
            return None
    if not name or any(c in name for c in "/\\@?#% ") or any(c in _CONTROL for c in name):
        return None
    if port_text:
        if not (port_text.isascii() and port_text.isdigit()) or int(port_text) > 65535:
            return None
        return name, int(port_text)
    return name, None


def host_allowed(value: str, allowed: Iterable[str] | None) -> bool:
    """Whether a Host header value matches one of ``allowed`` (names, any port; ``name:port``
    for one port; ``*.domain`` for its subdomains); ``allowed`` None means any."""
    parsed = split_host(value)
    if parsed is None:
        return False
    if allowed is None:
        return True
    name, port = parsed
    for entry in allowed:
        entry = entry.strip().lower()
        if entry.startswith("*."):
            if name.endswith(entry[1:]) and len(name) > len(entry) - 1:
                return True
            continue
        wanted = split_host(entry)
        if wanted is not None and wanted[0] == name and wanted[1] in (None, port):
            return True
    return False


def normalise_origin(origin: str) -> str | None:
    """``scheme://host[:port]`` in lower case with a default port dropped; None if it is not
    one (``null``, a path, garbage)."""
    scheme, sep, authority = origin.strip().lower().partition("://")
    if not sep or scheme not in _DEFAULT_PORTS:
        return None
    parsed = split_host(authority)
    if parsed is None:
        return None
    name, port = parsed
    if port is None or port == _DEFAULT_PORTS[scheme]:
        return f"{scheme}://{name}"
    return f"{scheme}://{name}:{port}"


class RequestGuards:
    """The pure ASGI middleware of this module's docstring."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.allowed_hosts = default_allowed_hosts(settings)
        origins = settings.allowed_origins or []
        self.any_origin = "*" in origins
        self.allowed_origins = {o for o in map(normalise_origin, origins) if o is not None}

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        refusal = self.refusal(scope)
        if refusal is not None:
            await send_problem(send, scope, refusal)
            return
        await self.app(scope, receive, _with_headers(send))

    def refusal(self, scope: Scope) -> ServiceError | None:
        """The problem a refused request is answered with, or None."""
        path: str = scope.get("path", "")
        if any(c in _CONTROL for c in path):
            return NotFound("no such resource: the path holds a control character")
        headers = _headers(scope)
        host = headers.get("host")
        if host is None:
            if self.allowed_hosts is not None:
                return BadRequest("the Host header is required", field="Host")
        elif not host_allowed(host, self.allowed_hosts):
            return BadRequest(
                f"this service does not answer for the host {host[:100]!r} (see "
                "OVERTURE_ALLOWED_HOSTS)",
                field="Host",
            )
        if scope.get("method", "GET") in UNSAFE_METHODS and not self.origin_allowed(scope, headers):
            origin = headers.get("origin")
            whence = f"the origin {origin[:100]!r}" if origin else "another site"
            return Forbidden(
                f"a {scope['method']} from {whence} is not allowed (see OVERTURE_ALLOWED_ORIGINS)",
                field="Origin",
            )
        return None

    def origin_allowed(self, scope: Scope, headers: dict[str, str]) -> bool:
        origin = headers.get("origin")
        if origin is not None and (
            self.any_origin or normalise_origin(origin) in self.allowed_origins
        ):
            return True
        fetch_site = headers.get("sec-fetch-site")
        if fetch_site is not None:
            # The browser's own word: same-origin, or none (typed by the user, a bookmark).
            return fetch_site.strip().lower() in ("same-origin", "none")
        if origin is None:
            return True  # neither header: not a browser, so not a forged request
        own = normalise_origin(f"{scope.get('scheme', 'http')}://{headers.get('host', '')}")
        return own is not None and normalise_origin(origin) == own


def _headers(scope: Scope) -> dict[str, str]:
    # Latin-1, as HTTP/1.1 carries header bytes; a repeated header keeps its first value.
    found: dict[str, str] = {}
    for name, value in scope.get("headers", ()):
        found.setdefault(name.decode("latin-1").lower(), value.decode("latin-1"))
    return found


def _with_headers(send: Send) -> Send:
    async def sending(message: Message) -> None:
        if message["type"] == "http.response.start":
            headers = list(message.get("headers", ()))
            names = {name.lower() for name, _ in headers}
            if b"x-content-type-options" not in names:
                headers.append((b"x-content-type-options", b"nosniff"))
            if b"cache-control" not in names:
                headers.append((b"cache-control", b"no-store"))
            message = {**message, "headers": headers}
        await send(message)

    return sending


async def send_problem(
    send: Send,
    scope: Scope,
    error: ServiceError,
    *,
    extra_headers: Iterable[tuple[bytes, bytes]] = (),
) -> None:
    """A problem+json answer written outside the application (and its handler), with the
    headers the guards add to every other answer, the error's own (``WWW-Authenticate``,
    ``Retry-After``) and ``extra_headers``."""
    body = {
        "type": PROBLEM_BASE + error.slug,
        "title": error.title,
        "status": error.status,
        "detail": error.detail,
        "instance": scope.get("path", "").encode("utf-8", "backslashreplace").decode(),
        **error.extensions,
    }
    payload = json.dumps(body, ensure_ascii=True).encode()
    await send(
        {
            "type": "http.response.start",
            "status": error.status,
            "headers": [
                (b"content-type", PROBLEM_MEDIA_TYPE.encode()),
                (b"content-length", str(len(payload)).encode()),
                (b"x-content-type-options", b"nosniff"),
                (b"cache-control", b"no-store"),
                *(
                    (k.lower().encode("latin-1"), v.encode("latin-1"))
                    for k, v in error.headers.items()
                ),
                *extra_headers,
            ],
        }
    )
    await send({"type": "http.response.body", "body": payload})
