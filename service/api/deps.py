"""Dependencies of the routes, as ``Annotated`` aliases.

The settings, job store and queue are built once by :func:`service.api.app.create_app` (in its
lifespan) and kept on ``app.state``; these functions only hand them out. :data:`JobDep` loads
the job named by the path, so no handler repeats the 404 check. The trivial ones are ``async``
so that FastAPI does not send them through the thread pool.
"""

from __future__ import annotations

from typing import Annotated, Protocol

from fastapi import Depends, Path, Request
from starlette.concurrency import run_in_threadpool

from service.api.auth import Principal, principal_of
from service.deliveries import DeliveryStore
from service.errors import NotFound
from service.files import is_job_id
from service.links import LinkSigner
from service.settings import Settings
from service.store import JobRecord, JobStore


class Queue(Protocol):
    """What the API needs of :class:`service.queue.JobQueue`."""

    def enqueue(self, job_id: str) -> None: ...

    def ping(self) -> None: ...

    def depth(self) -> int: ...


async def get_settings(request: Request) -> Settings:
    return request.app.state.settings


async def get_store(request: Request) -> JobStore:
    return request.app.state.store


async def get_queue(request: Request) -> Queue:
    return request.app.state.queue


async def get_principal(request: Request) -> Principal:
    return principal_of(request.scope)


async def get_signer(request: Request) -> LinkSigner:
    return request.app.state.signer


async def get_deliveries(request: Request) -> DeliveryStore:
    return request.app.state.deliveries


SettingsDep = Annotated[Settings, Depends(get_settings)]
PrincipalDep = Annotated[Principal, Depends(get_principal)]
SignerDep = Annotated[LinkSigner, Depends(get_signer)]
DeliveriesDep = Annotated[DeliveryStore, Depends(get_deliveries)]
StoreDep = Annotated[JobStore, Depends(get_store)]
QueueDep = Annotated[Queue, Depends(get_queue)]


async def get_job(
    request: Request,
    job_id: Annotated[str, Path(description="The job's id (32 hex digits).")],
) -> JobRecord:
    """The job of the path, or a 404 problem (malformed ids too: they name no job)."""
    if not is_job_id(job_id):
        raise NotFound(f"no job {job_id!r}: a job id is 32 hexadecimal digits")
    # The store straight from the app, not through StoreDep: one dependency less to solve on
    # GET /v1/jobs/{id}, the hottest route.
    store: JobStore = request.app.state.store
    if store.reads_inline:
        record = store.get(job_id)
    else:
        record = await run_in_threadpool(store.get, job_id)
    # Another key's job is the same 404 as a job that does not exist: nothing tells them apart.
    if record is None or not principal_of(request.scope).sees(record.id, record.owner):
        raise NotFound(f"no job {job_id!r}")
    return record


JobDep = Annotated[JobRecord, Depends(get_job)]
