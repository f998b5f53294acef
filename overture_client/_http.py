"""What the sync and async clients share, without doing any I/O: the retry policy, reading
an answer into a model or an :class:`~overture_client.errors.ApiError`, building a submit's
multipart parts, following a media redirect, and parsing a Server-Sent Events stream."""

from __future__ import annotations

import email.utils
import json
import random
import time
import uuid
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import httpx

from overture_client.errors import api_error, problem_of
from overture_client.inputs import ImageInput, image_part
from overture_client.models import JobSpec

USER_AGENT = "overture-client/0.1"
#: Answers worth retrying after a pause: the service is busy, not refusing the request.
RETRY_STATUSES = frozenset({429, 503})
REDIRECT_STATUSES = frozenset({301, 302, 303, 307, 308})
MAX_REDIRECTS = 5


@dataclass(frozen=True)
class RetryPolicy:
    """When to try a request again, and after how long.

    A 429 or 503, or a connection that failed, is retried up to ``retries`` times. The pause
    is the answer's ``Retry-After`` plus up to ``jitter`` of it again (so that the many
    clients a busy service told the same number do not come back at the same instant), or,
    without one, "full jitter" exponential backoff: uniform in ``0..min(max_backoff,
    backoff * 2**attempt)``. A ``Retry-After`` over ``max_retry_after`` is not waited for: the
    error is raised at once.
    """

    retries: int = 4
    backoff: float = 0.5
    max_backoff: float = 8.0
    jitter: float = 0.1
    max_retry_after: float = 60.0
    rng: random.Random = field(default_factory=random.Random, compare=False, repr=False)

    def delay(self, attempt: int, retry_after: float | None) -> float | None:
        """Seconds to wait before retry number ``attempt + 1``, or None to give up."""
        if attempt >= self.retries:
            return None
        if retry_after is not None:
            if retry_after > self.max_retry_after:
                return None
            return retry_after + self.rng.uniform(0, self.jitter * max(retry_after, 0.1))
        return self.rng.uniform(0, min(self.max_backoff, self.backoff * 2**attempt))


NO_RETRIES = RetryPolicy(retries=0)


def retry_after_seconds(response: httpx.Response, now: float | None = None) -> float | None:
    """The ``Retry-After`` header in seconds (delta-seconds or an HTTP date), or None."""
    value = response.headers.get("retry-after")
    if value is None:
        return None
    value = value.strip()
    if value.isdigit():
        return float(value)
    try:
        when = email.utils.parsedate_to_datetime(value)
    except (TypeError, ValueError):
        return None
    return max(when.timestamp() - (time.time() if now is None else now), 0.0)


def may_retry(request: httpx.Request) -> bool:
    """A request that is safe to send twice: all but a POST without an Idempotency-Key."""
    return request.method != "POST" or "idempotency-key" in request.headers


def check(response: httpx.Response) -> httpx.Response:
    """``response`` when it is a success, else its :class:`ApiError` raised (the body must
    have been read)."""
    if response.status_code < 400:
        return response
    try:
        body = response.json()
    except ValueError:
        body = None
    problem = problem_of(response.status_code, body, response.reason_phrase)
    raise api_error(problem, retry_after=retry_after_seconds(response))


def client_headers(api_key: str | None) -> dict[str, str]:
    headers = {"User-Agent": USER_AGENT, "Accept": "application/json"}
    if api_key:
        headers["Authorization"] = f"Bearer {api_key}"
    return headers


def new_idempotency_key() -> str:
    """A fresh key (a random UUID), for a submit whose caller gave none."""
    return str(uuid.uuid4())


SpecInput = JobSpec | Mapping[str, Any] | None


def spec_json(spec: SpecInput) -> str:
    """The ``spec`` part: the fields set, as JSON."""
    if spec is None:
        return "{}"
    fields = spec.to_request() if isinstance(spec, JobSpec) else dict(spec)
    return json.dumps(fields, separators=(",", ":"))


def submit_parts(
    foreground: ImageInput | Sequence[ImageInput],
    background: ImageInput | None,
    spec: SpecInput,
) -> tuple[list[tuple[str, tuple[str, bytes, str]]], dict[str, str]]:
    """The multipart ``files`` and ``data`` of ``POST /v1/jobs``: one ``foreground`` part per
    image (a list or tuple is a sequence, sent in order), ``background``, ``spec``."""
    images = list(foreground) if isinstance(foreground, list | tuple) else [foreground]
    if not images:
        raise ValueError("a submit needs at least one foreground image")
    files = [("foreground", image_part(image, "foreground")) for image in images]
    if background is not None:
        files.append(("background", image_part(background, "background")))
    return files, {"spec": spec_json(spec)}


def _origin(url: httpx.URL) -> tuple[str, str, int | None]:
    default = {"http": 80, "https": 443}.get(url.scheme)
    return (url.scheme, url.host, url.port or default)


def redirect_of(request: httpx.Request, response: httpx.Response) -> httpx.Request | None:
    """The request that follows a redirect answer to ``request`` (a media download: GET), or
    None when ``response`` is not one. ``Authorization`` is dropped when the redirect leaves
    the service's origin (a presigned storage URL needs none, and must not see the key);
    ``Range`` and ``If-Range`` go along, so a resumed download resumes there too."""
    location = response.headers.get("location")
    if response.status_code not in REDIRECT_STATUSES or not location:
        return None
    url = request.url.join(location)
    headers = httpx.Headers(request.headers)
    headers.pop("host", None)
    if _origin(url) != _origin(request.url):
        headers.pop("authorization", None)
    return httpx.Request("GET", url, headers=headers, extensions=request.extensions)


@dataclass
class ServerSentEvent:
    event: str = "message"
    data: str = ""
    id: str | None = None


class EventStreamParser:
    """The text/event-stream format (WHATWG HTML, "server-sent events"), one line at a time:
    :meth:`feed` returns an event when a blank line ends one."""

    def __init__(self) -> None:
        self._event = ""
        self._data: list[str] = []
        self.last_id: str | None = None
        self.retry_ms: int | None = None

    def feed(self, line: str) -> ServerSentEvent | None:
        if not line:
            if not self._data:
                self._event = ""
                return None
            event = ServerSentEvent(self._event or "message", "\n".join(self._data), self.last_id)
            self._event, self._data = "", []
            return event
        if line.startswith(":"):
            return None
        name, _, value = line.partition(":")
        value = value.removeprefix(" ")
        if name == "event":
            self._event = value
        elif name == "data":
            self._data.append(value)
        elif name == "id" and "\0" not in value:
            self.last_id = value
        elif name == "retry" and value.isdigit():
            self.retry_ms = int(value)
        return None
