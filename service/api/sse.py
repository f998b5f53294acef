"""Server-Sent Events of a job: every change of its progress or status, until a final status.

The job table is the source of truth, so the stream polls it (one indexed SELECT every
:data:`POLL_SECONDS`) and sends an event when the row changed: ``event: status`` when the
status moved (and first, with the job as it is), ``event: progress`` otherwise, each with the
Job JSON as ``data``. A comment line every :data:`KEEPALIVE_SECONDS` keeps proxies from
closing an idle stream. The stream ends after a final status, when the job is deleted, or
when the client goes away.
"""

from __future__ import annotations

import asyncio
import time
from collections.abc import AsyncIterator

from fastapi import Request
from starlette.concurrency import run_in_threadpool

from service.links import LinkSigner
from service.schemas import job_from_record
from service.store import JobRecord, JobStore

POLL_SECONDS = 0.25
KEEPALIVE_SECONDS = 15.0
# Tells EventSource how long to wait before reconnecting after a dropped connection.
RETRY_MILLISECONDS = 1000


def _event(name: str, event_id: int, data: str) -> str:
    return f"event: {name}\nid: {event_id}\ndata: {data}\n\n"


def _signature(record: JobRecord) -> tuple[object, ...]:
    return (record.status, record.frames_done, record.frames_total, record.attempts)


async def job_events(
    request: Request,
    store: JobStore,
    first: JobRecord,
    *,
    poll_seconds: float | None = None,
    keepalive_seconds: float | None = None,
    signer: LinkSigner | None = None,
) -> AsyncIterator[str]:
    """The event stream of a job, starting with ``first`` (already loaded by the route);
    the intervals default to the module's :data:`POLL_SECONDS` and :data:`KEEPALIVE_SECONDS`;
    with a ``signer`` each Job carries its signed links."""
    poll_seconds = POLL_SECONDS if poll_seconds is None else poll_seconds
    keepalive_seconds = KEEPALIVE_SECONDS if keepalive_seconds is None else keepalive_seconds
    record: JobRecord | None = first
    yield f"retry: {RETRY_MILLISECONDS}\n\n"
    last: tuple[object, ...] | None = None
    last_status: str | None = None
    event_id = 0
    last_sent = time.monotonic()
    while record is not None:
        signature = _signature(record)
        if signature != last:
            event_id += 1
            name = "status" if record.status != last_status else "progress"
            yield _event(
                name, event_id, job_from_record(record, time.time(), signer).model_dump_json()
            )
            last, last_status, last_sent = signature, record.status, time.monotonic()
            if record.is_final:
                return
        elif time.monotonic() - last_sent >= keepalive_seconds:
            yield ": keep-alive\n\n"
            last_sent = time.monotonic()
        await asyncio.sleep(poll_seconds)
        if await request.is_disconnected():
            return
        record = await run_in_threadpool(store.get, first.id)
