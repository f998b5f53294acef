"""The job resource: submit, read, list, follow, cancel and delete jobs.

The outputs of a finished job (video, thumbnails, sprite sheet, WebVTT) are in
:mod:`service.api.outputs`.
"""

from __future__ import annotations

import logging
import time
from typing import Annotated

from fastapi import APIRouter, Header, Query, Request, Response
from fastapi.responses import StreamingResponse
from starlette.concurrency import run_in_threadpool

from service import submit
from service.api.deps import JobDep, PrincipalDep, QueueDep, SettingsDep, StoreDep
from service.api.problems import problems
from service.api.sse import job_events
from service.api.uploads import read_job_form
from service.errors import NotFound, ValidationFailed
from service.files import JobFiles
from service.schemas import CURSOR_PATTERN, Job, JobList, JobStatus, job_from_record
from service.store import JobRecord

log = logging.getLogger(__name__)

router = APIRouter(prefix="/v1/jobs", tags=["jobs"])

# The multipart body is read by service.api.uploads (streamed, size-limited), not by FastAPI, so
# its schema is described here.
_CREATE_BODY = {
    "requestBody": {
        "required": True,
        "content": {
            "multipart/form-data": {
                "schema": {
                    "type": "object",
                    "required": ["foreground"],
                    "properties": {
                        "foreground": {
                            "type": "string",
                            "format": "binary",
                            "description": "The image that skews in (or out).",
                        },
                        "background": {
                            "type": "string",
                            "format": "binary",
                            "description": "Optional image behind it.",
                        },
                        "spec": {
                            "type": "string",
                            "contentMediaType": "application/json",
                            "contentSchema": {"$ref": "#/components/schemas/JobSpec"},
                            "description": "A JSON object of JobSpec fields; unknown fields "
                            "are refused.",
                        },
                    },
                },
                "encoding": {"spec": {"contentType": "application/json"}},
            }
        },
    }
}


def _job_response(
    request: Request, record: JobRecord, status_code: int, headers: dict[str, str] | None = None
) -> Response:
    job = job_from_record(record, time.time(), request.app.state.signer)
    # pydantic-core writes the JSON itself, faster than model_dump() then json.dumps().
    return Response(
        job.model_dump_json(),
        status_code=status_code,
        headers=headers,
        media_type="application/json",
    )


@router.post(
    "",
    operation_id="create_job",
    status_code=202,
    response_model=Job,
    responses={
        202: {"description": "Queued: the new job; Location names it."},
        200: {
            "model": Job,
            "description": "Idempotency-Key seen before with the same request: the first job.",
        },
        **problems(400, 413, 415, 422, 429, 503, 507),
    },
    openapi_extra=_CREATE_BODY,
    summary="Submit a job",
)
async def create_job(
    request: Request,
    settings: SettingsDep,
    store: StoreDep,
    queue: QueueDep,
    principal: PrincipalDep,
    idempotency_key: Annotated[
        str | None,
        Header(
            alias="Idempotency-Key",
            min_length=1,
            max_length=256,
            # Printable ASCII, as the draft's sf-string: no control characters (which a
            # database may refuse to store) and no bytes a client could not send again.
            pattern=r"^[ -~]+$",
            description="A retried POST with the same key and the same request (spec and "
            "files) returns the first job (200); the key with another request is 422 "
            "idempotency-key-reused. Keys are remembered for idempotency_key_seconds (24 h).",
        ),
    ] = None,
) -> Response:
    """Upload the images and the spec; the job is queued and answered with 202 and Location.
    Every check (size, images, spec, limits, queue) happens before anything is stored.

    With an ``Idempotency-Key`` (IETF httpapi draft) the request's fingerprint (the
    normalised spec and the files' sha256) is remembered with the key for
    ``idempotency_key_seconds``: the same request again gets the first job (200) before the
    limits are checked, another request 422 ``idempotency-key-reused``."""
    form = await read_job_form(
        request,
        max_bytes=settings.max_upload_bytes,
        max_pixels=settings.max_image_pixels,
        max_images=settings.max_sequence_images,
    )
    job_request = submit.parse_spec(form.spec_text)
    owner = principal.owner
    idempotency = submit.idempotency_of(idempotency_key, job_request, form, settings, owner=owner)
    existing = await run_in_threadpool(submit.remembered_job, store, idempotency)
    if existing is not None:
        return _job_response(request, existing, 200, {"Location": f"/v1/jobs/{existing.id}"})
    submit.check_limits(job_request, form, settings)
    await run_in_threadpool(submit.check_webhook, job_request, settings)
    await run_in_threadpool(submit.check_queue, store, settings)
    record, created = await run_in_threadpool(
        lambda: submit.store_job(
            store, settings, job_request, form, idempotency=idempotency, owner=owner
        )
    )
    location = {"Location": f"/v1/jobs/{record.id}"}
    if not created:
        return _job_response(request, record, 200, location)
    try:
        await run_in_threadpool(queue.enqueue, record.id)
    except Exception:
        # The row is the source of truth: the sweeper re-enqueues a queued job nobody picked
        # up, so a queue that is down for a moment delays this job but does not lose it.
        log.exception("could not enqueue job %s; the sweeper will retry", record.id)
    return _job_response(request, record, 202, location)


@router.get(
    "",
    operation_id="list_jobs",
    response_model=JobList,
    responses=problems(422, 503),
    summary="List jobs, newest first",
)
async def list_jobs(
    request: Request,
    store: StoreDep,
    principal: PrincipalDep,
    status: Annotated[JobStatus | None, Query(description="Only jobs in this status.")] = None,
    limit: Annotated[int, Query(ge=1, le=100)] = 20,
    cursor: Annotated[
        str | None,
        Query(pattern=CURSOR_PATTERN, description="next_cursor of the previous page."),
    ] = None,
) -> Response:
    try:
        page, next_cursor = await run_in_threadpool(
            lambda: store.list(
                status=status, limit=limit, cursor=cursor, owner=principal.list_owner
            )
        )
    except ValueError:
        raise ValidationFailed(f"malformed cursor {cursor!r}", field="cursor") from None
    now = time.time()
    signer = request.app.state.signer
    body = JobList(items=[job_from_record(r, now, signer) for r in page], next_cursor=next_cursor)
    return Response(body.model_dump_json(), media_type="application/json")


@router.get(
    "/{job_id}",
    operation_id="get_job",
    response_model=Job,
    responses=problems(404, 503),
    summary="A job's status, progress and links",
)
async def get_job(request: Request, job: JobDep) -> Response:
    return _job_response(request, job, 200)


@router.get(
    "/{job_id}/events",
    operation_id="job_events",
    response_class=StreamingResponse,
    responses={
        200: {
            "description": "event: status / event: progress, data: the Job JSON; ends after "
            "a final status.",
            "content": {"text/event-stream": {"schema": {"type": "string"}}},
        },
        **problems(404, 503),
    },
    summary="Follow a job with Server-Sent Events",
)
async def events(request: Request, store: StoreDep, job: JobDep) -> StreamingResponse:
    return StreamingResponse(
        job_events(request, store, job, signer=request.app.state.signer),
        media_type="text/event-stream",
        # no-store: the job JSON of the events is nobody else's to keep (issue 9, point 13).
        headers={"Cache-Control": "no-store", "X-Accel-Buffering": "no"},
    )


@router.delete(
    "/{job_id}",
    operation_id="delete_job",
    status_code=202,
    response_model=Job,
    responses={
        202: {"description": "The queued or running job, now canceled."},
        204: {"description": "The finished job and its files are deleted."},
        **problems(404, 503),
    },
    summary="Cancel a queued or running job (202), delete a finished one (204)",
)
async def delete_job(
    request: Request, job: JobDep, store: StoreDep, settings: SettingsDep
) -> Response:
    if not job.is_final and await run_in_threadpool(store.cancel, job.id):
        canceled = await run_in_threadpool(store.get, job.id)
        if canceled is not None:
            return _job_response(request, canceled, 202)
    # Finished (perhaps between our read and the cancel): delete it with its files.
    if not await run_in_threadpool(store.delete, job.id):
        raise NotFound(f"no job {job.id!r}")
    await run_in_threadpool(JobFiles(settings.files_path, job.id).remove)
    return Response(status_code=204)
