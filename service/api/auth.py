"""Who is asking: API keys (``Authorization: Bearer ov_...``), signed links, the request rate.

One pure ASGI middleware, :class:`Authentication`, inside the guards (:mod:`service.api.guards`)
and outside the routes, so that every route (an unknown one too) is covered and no handler can
forget. For each HTTP request:

1. **Open paths** (``/healthz``, ``/readyz``, the page and its static files, the OpenAPI
   document) pass as they are.
2. **Signed links.** A request with ``signature`` (or ``expires``) in its query, on a path a
   link may open (:func:`service.links.scope_of`), is checked: a good one reads that one job
   (GET / HEAD) without a key; a tampered one is 403 ``forbidden``, an expired one 403
   ``link-expired``.
3. **Keys.** With auth on (:meth:`AuthState.auth_on`: ``OVERTURE_AUTH`` ``required``, or
   ``auto`` while the API is not bound to loopback or a key exists), a missing, unknown or
   revoked key is 401 ``unauthorized`` with ``WWW-Authenticate: Bearer``. Keys are looked up
   at most once a second per process (so a revoked key stops within about a second on every
   API process), and ``auto`` asks whether a key exists at most once a second.
   ``/metrics`` needs an admin key unless ``OVERTURE_METRICS_PUBLIC``.
4. **Rate.** Each request of a key (or, with auth off, of a client address) counts against
   ``OVERTURE_RATE_LIMIT_PER_MINUTE`` in storage every API process shares
   (:mod:`service.ratelimit`); over it, 429 ``rate-limited`` with ``Retry-After``. Every
   answer counted (to a key, or to an address with auth off) carries ``RateLimit-Policy``
   and ``RateLimit`` (IETF httpapi draft). A signed link counts against its client address.

The :class:`Principal` is left in the scope (:func:`principal_of`) for the routes: a key sees
its own jobs, an admin key every job, a link its one job; anything else is the same 404 as a
job that does not exist.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qs

import anyio.to_thread
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from service.api.guards import is_loopback, send_problem
from service.errors import (
    Forbidden,
    LinkExpired,
    RateLimited,
    ServiceError,
    ServiceUnavailable,
    Unauthorized,
)
from service.keys import ApiKey, KeyStore, key_hash
from service.links import LinkSigner, scope_of
from service.ratelimit import RateLimiter, RateState
from service.settings import Settings

SCOPE_KEY = "overture.principal"
OPEN_PATHS = frozenset({"/healthz", "/readyz", "/", "/openapi.json", "/v1/formats"})
# How long a process trusts what it read of the keys: a revoked key stops, and auto turns on
# after the first key, within this (plus a request) on every API process.
CACHE_SECONDS = 1.0
# last_used_at is written at most this often per key and process.
TOUCH_SECONDS = 60.0
_READ_METHODS = frozenset({"GET", "HEAD"})


@dataclass(frozen=True)
class Principal:
    """Who a request is from: ``auth`` on or off, the key (None with auth off or for a
    link), and for a signed link the one job it opens."""

    auth: bool
    key: ApiKey | None = None
    link_job: str | None = None

    @property
    def owner(self) -> str | None:
        """The owner a new job gets (None with auth off)."""
        return self.key.id if self.key is not None else None

    @property
    def sees_all(self) -> bool:
        return not self.auth or (self.key is not None and self.key.admin)

    def sees(self, job_id: str, owner: str | None) -> bool:
        """Whether this principal may see the job ``job_id`` owned by ``owner``."""
        if self.link_job is not None:
            return job_id == self.link_job
        return self.sees_all or (self.key is not None and owner == self.key.id)

    @property
    def list_owner(self) -> str | None:
        """The owner a list is narrowed to (None: every job)."""
        return None if self.sees_all else (self.key.id if self.key is not None else "")


ANONYMOUS = Principal(auth=False)


def principal_of(scope: Scope) -> Principal:
    """The request's principal (anonymous with auth off when none was set: an app built
    without the middleware, as in a unit test of a route)."""
    found = scope.get(SCOPE_KEY)
    return found if isinstance(found, Principal) else ANONYMOUS


class AuthState:
    """What the middleware reads of the key table, with its short-lived caches."""

    def __init__(
        self,
        settings: Settings,
        keys: KeyStore,
        *,
        inline: bool,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.settings = settings
        self.keys = keys
        self.inline = inline
        self._clock = clock
        self._loopback = is_loopback(settings.host)
        self._keys_exist: tuple[bool, float] | None = None
        self._cache: dict[str, tuple[ApiKey | None, float]] = {}
        self._touched: dict[str, float] = {}

    async def _run(self, function: Callable[..., Any], *args: Any) -> Any:
        # SQLite reads are faster inline than a thread hand-off; a server may make us wait.
        if self.inline:
            return function(*args)
        return await anyio.to_thread.run_sync(function, *args)

    async def auth_on(self) -> bool:
        mode = self.settings.auth
        if mode != "auto":
            return mode == "required"
        if not self._loopback:
            return True
        now = self._clock()
        if self._keys_exist is None or (not self._keys_exist[0] and self._keys_exist[1] <= now):
            exists = bool(await self._run(self.keys.any_key))
            self._keys_exist = (exists, now + CACHE_SECONDS)
        return self._keys_exist[0]

    async def lookup(self, token: str) -> ApiKey | None:
        """The active key of ``token``, read at most once a second per token."""
        digest = key_hash(token)
        now = self._clock()
        cached = self._cache.get(digest)
        if cached is not None and cached[1] > now:
            return cached[0]
        found: ApiKey | None = await self._run(self.keys.authenticate, token)
        if len(self._cache) > 10_000:  # a flood of made-up keys must not grow memory
            self._cache.clear()
        self._cache[digest] = (found, now + CACHE_SECONDS)
        if found is not None and self._touched.get(found.id, -TOUCH_SECONDS) + TOUCH_SECONDS <= now:
            self._touched[found.id] = now
            # A write, which may wait for another process's lock: never on the event loop.
            await anyio.to_thread.run_sync(self.keys.touch, found.id)
        return found


def _bearer(scope: Scope) -> str | None:
    for name, value in scope.get("headers", ()):
        if name.lower() == b"authorization":
            scheme, _, token = value.decode("latin-1").strip().partition(" ")
            if scheme.lower() == "bearer" and token.strip():
                return token.strip()
            return ""
    return None


def _is_open(path: str) -> bool:
    return path in OPEN_PATHS or path.startswith("/static/")


@dataclass
class _Answer:
    principal: Principal
    rate_bucket: str | None


class Authentication:
    """The pure ASGI middleware of this module's docstring."""

    def __init__(self, app: ASGIApp, settings: Settings) -> None:
        self.app = app
        self.settings = settings

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        path = scope.get("path", "") if scope["type"] == "http" else ""
        if (
            scope["type"] != "http"
            or _is_open(path)
            or (path == "/metrics" and self.settings.metrics_public)
        ):
            await self.app(scope, receive, send)
            return
        state = scope["app"].state
        auth: AuthState | None = getattr(state, "auth", None)
        if auth is None:  # the lifespan has not run (a schema-only app)
            await self.app(scope, receive, send)
            return
        try:
            answer = await self._identify(scope, auth, state.signer)
        except ServiceError as error:
            await send_problem(send, scope, error)
            return
        except Exception:  # the key table unreachable: the database is down
            await send_problem(
                send, scope, ServiceUnavailable("the job database cannot be reached; retry")
            )
            return
        scope[SCOPE_KEY] = answer.principal
        limiter: RateLimiter | None = getattr(state, "limiter", None)
        headers: list[tuple[bytes, bytes]] = []
        if limiter is not None and answer.rate_bucket is not None:
            try:
                rate = await limiter.hit(answer.rate_bucket)
            except Exception:
                rate = None  # the counters' storage is away: serve rather than refuse
            if rate is not None:
                headers = rate_headers(rate)
                if rate.exceeded:
                    await send_problem(
                        send,
                        scope,
                        RateLimited(
                            f"more than {rate.limit} requests in {rate.window} s; retry in "
                            f"{rate.reset} s",
                            limit_value=rate.limit,
                            retry_after=rate.reset,
                        ),
                        extra_headers=headers,
                    )
                    return
        if headers:
            send = _adding(send, headers)
        await self.app(scope, receive, send)

    async def _identify(self, scope: Scope, auth: AuthState, signer: LinkSigner) -> _Answer:
        path = scope.get("path", "")
        query = parse_qs(scope.get("query_string", b"").decode("latin-1"))
        if "signature" in query or "expires" in query:
            scoped = scope_of(path)
            if scoped is not None:
                return self._link(scope, signer, scoped, query)
        client = scope.get("client")
        address = client[0] if client else "unknown"
        if not await auth.auth_on():
            return _Answer(ANONYMOUS, f"addr:{address}")
        token = _bearer(scope)
        if not token:
            raise Unauthorized("an API key is required: send Authorization: Bearer <key>")
        key = await auth.lookup(token)
        if key is None:
            raise Unauthorized("the API key is unknown or revoked", invalid=True)
        if path == "/metrics" and not key.admin:
            raise Forbidden("/metrics needs an admin key (or OVERTURE_METRICS_PUBLIC=true)")
        return _Answer(Principal(auth=True, key=key), f"key:{key.id}")

    def _link(
        self, scope: Scope, signer: LinkSigner, scoped: tuple[str, str], query: dict[str, list[str]]
    ) -> _Answer:
        job_id, what = scoped
        expires = query.get("expires", [""])[0]
        signature = query.get("signature", [""])[0]
        why = signer.check(job_id, what, expires, signature, time.time())
        if why == "expired":
            raise LinkExpired("this signed link has expired; get a new one from the job")
        if why is not None or scope.get("method", "GET") not in _READ_METHODS:
            raise Forbidden("this signed link is not valid (tampered with, or for another file)")
        client = scope.get("client")
        return _Answer(Principal(auth=True, link_job=job_id), f"addr:{client[0] if client else ''}")


def rate_headers(rate: RateState) -> list[tuple[bytes, bytes]]:
    """IETF httpapi ratelimit-headers draft: the policy, and what is left of it."""
    return [
        (b"ratelimit-policy", f'"default";q={rate.limit};w={rate.window}'.encode()),
        (b"ratelimit", f'"default";r={rate.remaining};t={rate.reset}'.encode()),
    ]


def _adding(send: Send, extra: list[tuple[bytes, bytes]]) -> Send:
    async def sending(message: Message) -> None:
        if message["type"] == "http.response.start":
            message = {**message, "headers": [*message.get("headers", ()), *extra]}
        await send(message)

    return sending
