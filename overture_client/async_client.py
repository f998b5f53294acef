"""The asyncio client: :class:`AsyncClient` and its :class:`AsyncJob` handles, the same API as
:mod:`overture_client.client` with ``await`` (``list`` is an async iterator). The rules
(retries, errors, parts, redirects, the event stream's format) are
:mod:`overture_client._http`'s, as for the blocking client."""

from __future__ import annotations

import asyncio
import contextlib
import time
from collections.abc import AsyncIterator, Awaitable, Callable, Sequence
from pathlib import Path
from typing import Any

import httpx

from overture_client import _http
from overture_client._http import RetryPolicy, SpecInput
from overture_client._jobview import JobView, download_target, outcome
from overture_client.errors import ConnectionFailed, NotFoundError, WaitTimeout
from overture_client.inputs import ImageInput
from overture_client.models import (
    JobInfo,
    JobList,
    JobStatus,
    Me,
    ThumbnailList,
    WebhookDeliveries,
    WebhookDelivery,
)

RetryHook = Callable[[int, float, "httpx.Response | Exception"], None]
#: ``on_progress(job)``: a plain function or a coroutine function.
ProgressHook = Callable[["AsyncJob"], "Awaitable[None] | None"]


class AsyncClient:
    """An asyncio client of one Overture service (see :class:`overture_client.Client`).

    ``base_url``: the service (``http://127.0.0.1:8000``); ``api_key``: sent as
    ``Authorization: Bearer`` (only to the service's own origin). ``retry``: how 429, 503 and
    failed connections are retried; ``on_retry(attempt, delay, cause)`` is called before each
    pause. ``http``: an ``httpx.AsyncClient`` of your own (its base URL and headers are used as
    they are). Use it as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        base_url: str,
        api_key: str | None = None,
        *,
        timeout: float = 30.0,
        retry: RetryPolicy | None = None,
        on_retry: RetryHook | None = None,
        http: httpx.AsyncClient | None = None,
    ) -> None:
        self.retry = retry or RetryPolicy()
        self.on_retry = on_retry
        self._http = http or httpx.AsyncClient(
            base_url=base_url, headers=_http.client_headers(api_key), timeout=timeout
        )

    async def __aenter__(self) -> AsyncClient:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.aclose()

    async def aclose(self) -> None:
        await self._http.aclose()

    # -- requests ------------------------------------------------------------------------

    async def send(
        self, request: httpx.Request, *, stream: bool = False, follow_redirects: bool = False
    ) -> httpx.Response:
        """Send ``request`` with the retry policy (a POST only when it has an
        Idempotency-Key); an error answer is raised as its :class:`ApiError`. With ``stream``
        the body is not read: close the response."""
        attempt = 0
        while True:
            try:
                response = await self._send_following(request, stream, follow_redirects)
            except httpx.TransportError as exc:
                delay = self.retry.delay(attempt, None) if _http.may_retry(request) else None
                if delay is None:
                    reason = str(exc) or type(exc).__name__
                    raise ConnectionFailed(f"cannot reach {request.url}: {reason}") from exc
                cause: httpx.Response | Exception = exc
            else:
                if response.status_code < 400:
                    return response
                await response.aread()
                await response.aclose()
                delay = None
                if response.status_code in _http.RETRY_STATUSES and _http.may_retry(request):
                    delay = self.retry.delay(attempt, _http.retry_after_seconds(response))
                if delay is None:
                    _http.check(response)
                cause = response
            assert delay is not None
            if self.on_retry is not None:
                self.on_retry(attempt + 1, delay, cause)
            await asyncio.sleep(delay)
            attempt += 1

    async def _send_following(
        self, request: httpx.Request, stream: bool, follow_redirects: bool
    ) -> httpx.Response:
        for _ in range(_http.MAX_REDIRECTS + 1):
            response = await self._http.send(request, stream=stream or follow_redirects)
            hop = _http.redirect_of(request, response) if follow_redirects else None
            if hop is None:
                if follow_redirects and not stream:
                    await response.aread()
                return response
            await response.aclose()
            request = hop
        raise ConnectionFailed(f"more than {_http.MAX_REDIRECTS} redirects from {request.url}")

    async def request(self, method: str, url: str, **kwargs: Any) -> httpx.Response:
        """One request to the service (``url`` relative to ``base_url``), retried and checked
        as :meth:`send` does."""
        return await self.send(self._http.build_request(method, url, **kwargs))

    def _job(self, response: httpx.Response) -> AsyncJob:
        return AsyncJob(self, JobInfo.model_validate_json(response.content))

    # -- jobs ----------------------------------------------------------------------------

    async def submit(
        self,
        foreground: ImageInput | Sequence[ImageInput],
        background: ImageInput | None = None,
        spec: SpecInput = None,
        idempotency_key: str | None = None,
    ) -> AsyncJob:
        """Upload the image(s) and the spec; the queued job (or, for a key seen before with
        the same request, the first job). ``foreground``: a path, bytes, a binary file, a
        PIL image, or a list of them for a sequence; ``spec``: a :class:`JobSpec` or a
        mapping of its fields. A key is made up when none is given, so that a retry after a
        lost answer never makes a second job."""
        files, data = _http.submit_parts(foreground, background, spec)
        key = idempotency_key or _http.new_idempotency_key()
        request = self._http.build_request(
            "POST", "/v1/jobs", files=files, data=data, headers={"Idempotency-Key": key}
        )
        return self._job(await self.send(request))

    async def me(self) -> Me:
        """Whether the service asks for keys now, and which key this client sends."""
        return Me.model_validate_json((await self.request("GET", "/v1/me")).content)

    async def get(self, job_id: str) -> AsyncJob:
        return self._job(await self.request("GET", f"/v1/jobs/{job_id}"))

    async def list(
        self, status: JobStatus | None = None, limit: int | None = None, *, page_size: int = 100
    ) -> AsyncIterator[AsyncJob]:
        """Jobs, newest first, ``status`` ones only when given, at most ``limit`` (all when
        None); pages of ``page_size`` (1..100) are fetched as the iteration needs them."""
        cursor: str | None = None
        left = limit
        while left is None or left > 0:
            size = page_size if left is None else min(page_size, left)
            params = {"limit": size, "status": status, "cursor": cursor}
            response = await self.request(
                "GET", "/v1/jobs", params={k: v for k, v in params.items() if v is not None}
            )
            page = JobList.model_validate_json(response.content)
            for info in page.items:
                yield AsyncJob(self, info)
            if left is not None:
                left -= len(page.items)
            cursor = page.next_cursor
            if cursor is None or not page.items:
                return

    async def cancel(self, job_id: str) -> AsyncJob:
        """Cancel a queued or running job; a finished one is answered as it is (the API's
        DELETE would delete it: a job that finishes between the two requests is deleted)."""
        job = await self.get(job_id)
        if job.info.is_final:
            return job
        response = await self.request("DELETE", f"/v1/jobs/{job_id}")
        return self._job(response) if response.status_code == 202 else job

    async def delete(self, job_id: str) -> None:
        """Delete a job and its files (a queued or running one is canceled first); an unknown
        job (or another key's) is :class:`NotFoundError`."""
        response = await self.request("DELETE", f"/v1/jobs/{job_id}")
        if response.status_code == 202:  # it was canceled: now delete it
            # Deleted meanwhile by someone else: gone all the same.
            with contextlib.suppress(NotFoundError):
                await self.request("DELETE", f"/v1/jobs/{job_id}")


class AsyncJob(JobView):
    """A job of an :class:`AsyncClient` (see :class:`overture_client.Job`)."""

    def __init__(self, client: AsyncClient, info: JobInfo) -> None:
        super().__init__(info)
        self.client = client

    async def refresh(self) -> AsyncJob:
        self.info = (await self.client.get(self.id)).info
        return self

    async def cancel(self) -> AsyncJob:
        self.info = (await self.client.cancel(self.id)).info
        return self

    async def delete(self) -> None:
        await self.client.delete(self.id)

    async def wait(
        self,
        timeout: float | None = None,
        on_progress: ProgressHook | None = None,
        *,
        poll_interval: float = 0.5,
    ) -> AsyncJob:
        """Follow the job until it is final; ``self`` once it succeeded.

        Follows the event stream (``links.events``), reconnecting when it drops and falling
        back to polling ``GET`` every ``poll_interval`` seconds when the stream is not to be
        had; ``on_progress(job)`` is called at each change. Raises :class:`JobFailed` /
        :class:`JobCanceled` for the other final statuses, :class:`WaitTimeout` after
        ``timeout`` seconds.
        """
        deadline = None if timeout is None else time.monotonic() + timeout
        if not self.info.is_final:
            await self._follow_events(deadline, on_progress)
        while not self.info.is_final:
            left = _left(deadline)
            if left is not None and left <= 0:
                raise WaitTimeout(f"job {self.id} is still {self.status} after {timeout} s")
            await asyncio.sleep(poll_interval if left is None else min(poll_interval, left))
            await self._update((await self.client.get(self.id)).info, on_progress)
        return outcome(self)

    async def _update(self, info: JobInfo, on_progress: ProgressHook | None) -> None:
        if self.changed_by(info) and on_progress is not None:
            self.info = info
            result = on_progress(self)
            if result is not None:
                await result
        self.info = info

    async def _follow_events(
        self, deadline: float | None, on_progress: ProgressHook | None
    ) -> None:
        """Follow the event stream until a final event, the deadline, or a stream that cannot
        be had (then the caller polls)."""
        failures = 0
        while not self.info.is_final and failures < self.STREAM_ATTEMPTS:
            left = _left(deadline)
            if left is not None and left <= 0:
                return
            request = self.client._http.build_request(
                "GET",
                self.links.events,
                headers={"Accept": "text/event-stream"},
                timeout=self.stream_timeout(left),
            )
            try:
                response = await self.client._http.send(request, stream=True)
            except httpx.TransportError:
                failures += 1
                continue
            try:
                if not self.is_event_stream(response):
                    await response.aread()
                    if response.status_code == 404:
                        _http.check(response)
                    return  # an answer that is no event stream: poll instead
                parser = _http.EventStreamParser()
                async for line in response.aiter_lines():
                    event = parser.feed(line)
                    if event is not None and event.data:
                        failures = 0
                        await self._update(self.parse_event(event), on_progress)
                        if self.info.is_final:
                            return
            except httpx.TransportError:
                failures += 1  # dropped, or no event for the read timeout: reconnect
            finally:
                await response.aclose()

    async def download(self, path: str | Path, *, resumes: int = 5) -> Path:
        """Write the video to ``path`` (a folder: under the output's file name); the path
        written. Streamed to ``<path>.part``, renamed when whole, removed on a failure; after a
        dropped connection the rest is asked for with ``Range`` (and ``If-Range``, so a changed
        file starts over), at most ``resumes`` times. Redirects are followed (without the API key
        when they leave the service's origin)."""
        target = download_target(Path(path), self.info)
        part = target.with_name(target.name + ".part")
        state = self.new_download()
        # The file is written in the event loop's thread: network-sized chunks to a local disk.
        try:
            with part.open("wb") as out:
                while True:
                    request = self.client._http.build_request(
                        "GET", self.links.video, headers=state.headers()
                    )
                    response = await self.client.send(request, stream=True, follow_redirects=True)
                    cause: Exception | None = None
                    try:
                        state.start(response, out)
                        async for chunk in response.aiter_raw():
                            state.write(out, chunk)
                        if state.complete():
                            break
                    except httpx.TransportError as exc:
                        cause = exc
                    finally:
                        await response.aclose()
                    state.dropped(resumes, cause)
        except BaseException:
            part.unlink(missing_ok=True)  # nothing half-written is left behind
            raise
        part.replace(target)
        return target

    async def thumbnails(self) -> list[bytes]:
        """Every frame's thumbnail (JPEG or PNG bytes), in frame order (fetched a few at a
        time)."""
        response = await self.client.request("GET", self.links.thumbnails)
        listing = ThumbnailList.model_validate_json(response.content)
        gate = asyncio.Semaphore(8)

        async def one(url: str) -> bytes:
            async with gate:
                return await self._media(url)

        return list(await asyncio.gather(*(one(url) for url in listing.items)))

    async def sprite(self) -> bytes:
        """The sprite sheet (JPEG): every frame's thumbnail in a grid."""
        return await self._media(self.links.sprite)

    async def webhooks(self) -> list[WebhookDelivery]:
        """The job's webhook deliveries (one per event) with their attempts."""
        response = await self.client.request("GET", f"{self.links.self}/webhooks")
        return WebhookDeliveries.model_validate_json(response.content).items

    async def redeliver(self) -> list[WebhookDelivery]:
        """Send the job's webhook again (same webhook-id: receivers deduplicate on it)."""
        response = await self.client.request("POST", f"{self.links.self}/webhooks/redeliver")
        return WebhookDeliveries.model_validate_json(response.content).items

    async def poster(self) -> bytes:
        """The poster: the first frame showing the whole image (JPEG, PNG when transparent)."""
        return await self._media(self._poster_link())

    async def input(self, role: str = "foreground") -> bytes:
        """An uploaded image as it was sent, while the service keeps it (``foreground``,
        ``sequence-N``, ``background``); NotFound once it is removed."""
        return await self._media(f"{self.links.self}/inputs/{role}")

    async def vtt(self) -> str:
        """The WebVTT track mapping each frame's time range to its tile of the sprite."""
        return (await self.client.request("GET", self.links.vtt)).text

    async def _media(self, url: str) -> bytes:
        request = self.client._http.build_request("GET", url)
        return (await self.client.send(request, follow_redirects=True)).content


def _left(deadline: float | None) -> float | None:
    return None if deadline is None else deadline - time.monotonic()
