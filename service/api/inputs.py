"""A job's stored inputs: GET /v1/jobs/{id}/inputs/{role}, the uploaded images as they were
sent, while they are kept (every job but a canceled one, until its retention ends), so that a
client that did not keep them (the page reopened in a fresh tab) can edit a render again.

Owner-checked like every job route (another key's job is 404), openable by a signed link of
scope ``inputs`` (:mod:`service.links`). Local files are served like the outputs (Range,
validators); objects in a bucket are always streamed through the API
(:func:`.objects.proxied_response`), never redirected: the page ``fetch()``es them to upload
again, and a redirect to the bucket's origin would need the bucket to answer CORS. They are
images of at most ``max_upload_bytes``, read once per edit.
"""

from __future__ import annotations

import time
from typing import Annotated

from fastapi import APIRouter, Request, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse

from service.api.deps import JobDep, StorageDep
from service.api.objects import proxied_response
from service.api.outputs import _file_responses, file_response
from service.errors import NotFound
from service.files import job_key
from service.media_types import content_disposition, media_type_of
from service.schemas import input_roles, inputs_kept

router = APIRouter(prefix="/v1/jobs", tags=["inputs"])

#: An input's role: foreground, background, or sequence-N (N from 1, no leading zero).
ROLE_PATTERN = r"^(foreground|background|sequence-[1-9][0-9]{0,3})$"


@router.get(
    "/{job_id}/inputs/{role}",
    operation_id="get_input",
    response_class=FileResponse,
    # Never a redirect (see the module): the file answers without the 307.
    responses={
        code: answer
        for code, answer in _file_responses(
            "image/png", "image/jpeg", "image/webp", "image/gif", "image/bmp", "image/tiff"
        ).items()
        if code != 307
    },
    summary="An uploaded image of the job, while it is kept (404 once removed)",
)
async def job_input(
    request: Request,
    job: JobDep,
    storage: StorageDep,
    role: Annotated[
        str,
        PathParam(
            pattern=ROLE_PATTERN,
            description="foreground, background, or sequence-N: image N+1 of a sequence "
            "(N from 1), as the job's inputs list them.",
        ),
    ],
) -> Response:
    """The bytes as uploaded, with the Content-Type of their decoded format and the client's
    file name in Content-Disposition (``inline``)."""
    if not inputs_kept(job, time.time()):
        why = "canceled" if job.status == "canceled" else "past its retention"
        raise NotFound(f"the inputs of job {job.id} are removed (the job is {why})")
    stored = {name: (path, display) for name, path, display in input_roles(job)}
    if role not in stored:
        raise NotFound(f"job {job.id} has no input {role!r}")
    path_name, display = stored[role]
    media_type = media_type_of(path_name)
    key = job_key(job.id, path_name)
    local = storage.local_path(key)
    if local is not None:
        response = await file_response(request, local, media_type, disposition="inline")
        response.headers["Content-Disposition"] = content_disposition("inline", display)
        return response
    return await proxied_response(
        request, storage, key, media_type, content_disposition("inline", display)
    )


router.add_api_route(
    "/{job_id}/inputs/{role}", job_input, methods=["HEAD"], include_in_schema=False
)
