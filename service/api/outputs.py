"""The outputs of a succeeded job: the video, its thumbnails, the sprite sheet and the WebVTT
track that maps time ranges to the sprite's tiles (what players use for scrubbing previews).

Local files are served by Starlette's ``FileResponse``, which does ``Accept-Ranges``, single
and multiple ``Range`` requests and ``If-Range``; :mod:`service.api.http_headers` adds what it
leaves out: ``If-None-Match`` / ``If-Modified-Since`` (304) and problem+json for a bad or
unsatisfiable range (Starlette answers those in plain text). Objects in a bucket are a 307 to
a presigned URL, or streamed through the API with ``OVERTURE_S3_PROXY`` (:mod:`.objects`).
"""

from __future__ import annotations

import os
import time
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Query, Request, Response
from fastapi import Path as PathParam
from fastapi.responses import FileResponse, JSONResponse, PlainTextResponse
from starlette.concurrency import run_in_threadpool

from engine.media import POSTER_FORMATS, THUMBNAIL_FORMATS
from service.api.deps import JobDep, PrincipalDep, SettingsDep, StorageDep
from service.api.http_headers import byte_ranges, not_modified
from service.api.objects import object_response
from service.api.problems import problems
from service.errors import Expired, JobNotDone, NotFound
from service.files import job_key
from service.media_types import MEDIA_TYPES, content_disposition, media_type_of, video_filename
from service.schemas import ThumbnailList
from service.settings import Settings
from service.storage import Storage
from service.store import JobRecord
from service.webvtt import VTT_NAME, track_of

# The thumbnails' folder in a job's outputs (the engine writes them there, the sprite too).
THUMBNAILS = "thumbnails"
VTT_MEDIA_TYPE = "text/vtt; charset=utf-8"

router = APIRouter(prefix="/v1/jobs", tags=["outputs"])

# Outputs never change once a job succeeded; a client still revalidates with the ETag, since
# a deleted job's id could in principle be reused.
_CACHE_CONTROL = "private, max-age=0, must-revalidate"
# A thumbnail's index: decimal digits, no "+", space, "_" or leading zero (ECMA-262 and Rust
# regex alike: "$" is the end of the text, not before a final newline). A negative one is
# well-formed and names no thumbnail: 404, like one past the end.
THUMBNAIL_INDEX_PATTERN = r"^(0|-?[1-9][0-9]{0,8})$"


def _output(job: JobRecord) -> dict[str, Any]:
    if job.is_expired(time.time()):
        raise Expired(
            f"the outputs of job {job.id} have expired (its retention ended) and are deleted"
        )
    if job.status != "succeeded" or job.output is None:
        raise JobNotDone(
            f"job {job.id} is {job.status}; its outputs exist once it has succeeded",
            job_status=job.status,
        )
    return job.output


async def file_response(
    request: Request,
    path: Path,
    media_type: str,
    *,
    filename: str | None = None,
    disposition: str = "attachment",
) -> Response:
    """Serve a file with ETag / Last-Modified, 304 on a matching validator, ranges by
    Starlette, and a 404 problem if the file is missing."""
    try:
        stat = await run_in_threadpool(os.stat, path)
    except FileNotFoundError:
        raise NotFound(f"the file {path.name} of this job is missing") from None
    response = FileResponse(
        path,
        media_type=media_type,
        filename=filename,
        stat_result=stat,
        content_disposition_type=disposition,
        headers={"Cache-Control": _CACHE_CONTROL},
    )
    unchanged = not_modified(request, response, stat.st_mtime)
    if unchanged is not None:
        return unchanged
    http_range = request.headers.get("range")
    if http_range is not None:
        byte_ranges(http_range, stat.st_size)  # a bad one is a problem+json, not plain text
    return response


async def stored_file(
    request: Request,
    storage: Storage,
    settings: Settings,
    job_id: str,
    name: str,
    media_type: str,
    *,
    filename: str | None = None,
    disposition: str = "attachment",
) -> Response:
    """The job's stored file ``name``: served from the files folder, or (objects) a redirect
    to it or its bytes proxied (:func:`service.api.objects.object_response`)."""
    key = job_key(job_id, name)
    path = storage.local_path(key)
    if path is not None:
        return await file_response(
            request, path, media_type, filename=filename, disposition=disposition
        )
    kind = disposition if filename is not None else "inline"
    return await object_response(
        request, storage, settings, key, media_type, content_disposition(kind, filename)
    )


_REDIRECT = {
    "description": "With objects in a bucket: a presigned URL of the file, valid for "
    "signed_url_seconds (the bytes come from the storage).",
    "headers": {"Location": {"schema": {"type": "string", "format": "uri"}}},
}


def _file_responses(*media_types: str) -> dict[int | str, dict[str, Any]]:
    content = {t: {"schema": {"type": "string", "format": "binary"}} for t in media_types}
    return {
        200: {"description": "The file.", "content": content},
        206: {"description": "The requested byte range.", "content": content},
        304: {"description": "Not modified (If-None-Match / If-Modified-Since)."},
        307: _REDIRECT,
        **problems(403, 404, 409, 410, 416, 503),
    }


@router.get(
    "/{job_id}/video",
    operation_id="get_video",
    response_class=FileResponse,
    responses=_file_responses(*sorted(set(MEDIA_TYPES.values()))),
    summary="The rendered video (Range requests supported)",
)
async def video(
    request: Request,
    job: JobDep,
    settings: SettingsDep,
    storage: StorageDep,
    inline: Annotated[bool, Query(description="inline instead of attachment")] = False,
) -> Response:
    output = _output(job)
    return await stored_file(
        request,
        storage,
        settings,
        job.id,
        output["video"],
        MEDIA_TYPES[output["format"]],
        filename=video_filename(job.id, output["format"], job.inputs.get("foreground_name")),
        disposition="inline" if inline else "attachment",
    )


def _thumbnail_count(output: dict[str, Any]) -> int:
    thumbnails = output["thumbnails"]
    return int(thumbnails["count"]) if thumbnails else 0


@router.get(
    "/{job_id}/thumbnails",
    operation_id="list_thumbnails",
    response_model=ThumbnailList,
    responses=problems(404, 409, 410, 503),
    summary="URLs of the per-frame thumbnails, in frame order",
)
async def thumbnails(request: Request, job: JobDep, principal: PrincipalDep) -> Response:
    count = _thumbnail_count(_output(job))
    # With auth on, signed: an <img> sends no Authorization header.
    template = _signed(request, job, "thumbnails") if principal.auth else None
    items = [
        template.replace("{k}", str(k)) if template else f"/v1/jobs/{job.id}/thumbnails/{k}"
        for k in range(count)
    ]
    return JSONResponse(ThumbnailList(count=count, items=items).model_dump())


@router.get(
    "/{job_id}/thumbnails/{k}",
    operation_id="get_thumbnail",
    response_class=FileResponse,
    responses=_file_responses(*(f"image/{fmt}" for fmt in THUMBNAIL_FORMATS)),
    summary="The thumbnail of frame k (from 0)",
)
async def thumbnail(
    request: Request,
    job: JobDep,
    settings: SettingsDep,
    storage: StorageDep,
    k: Annotated[
        str,
        # Digits only, no leading zero: a bare int would also take " 1", "1\n", "+1", "1_0" and
        # "1.0" (pydantic's lax parsing), several URLs for one file.
        PathParam(
            pattern=THUMBNAIL_INDEX_PATTERN,
            description="The frame's index, from 0, in decimal without leading zeros; one "
            "outside 0..count-1 is 404.",
        ),
    ],
) -> Response:
    output = _output(job)
    count = _thumbnail_count(output)
    index = int(k)
    if not 0 <= index < count:
        raise NotFound(f"job {job.id} has {count} thumbnails (0..{count - 1}); no {k}")
    fmt = output["thumbnails"]["format"]
    name = f"{THUMBNAILS}/{index:05d}.{THUMBNAIL_FORMATS[fmt]}"
    return await stored_file(request, storage, settings, job.id, name, f"image/{fmt}")


def _sprite(job: JobRecord) -> dict[str, Any]:
    sprite = _output(job).get("sprite")
    if not sprite:
        raise NotFound(f"job {job.id} has no sprite sheet")
    return sprite


@router.get(
    "/{job_id}/sprite.jpg",
    operation_id="get_sprite",
    response_class=FileResponse,
    responses=_file_responses("image/jpeg"),
    summary="All thumbnails on one sheet, row by row",
)
async def sprite(
    request: Request, job: JobDep, settings: SettingsDep, storage: StorageDep
) -> Response:
    name = _sprite(job)["path"]
    return await stored_file(request, storage, settings, job.id, name, "image/jpeg")


@router.get(
    "/{job_id}/poster",
    operation_id="get_poster",
    response_class=FileResponse,
    responses=_file_responses(*(f"image/{fmt}" for fmt in POSTER_FORMATS)),
    summary="The poster: the first frame that shows the whole image (PNG when transparent)",
)
async def poster(
    request: Request, job: JobDep, settings: SettingsDep, storage: StorageDep
) -> Response:
    name = _output(job).get("poster_path")
    if not name:
        raise NotFound(f"job {job.id} has no poster")
    return await stored_file(request, storage, settings, job.id, name, media_type_of(name))


def _signed(request: Request, job: JobRecord, scope: str) -> str:
    signer = request.app.state.signer
    return str(signer.link(job.id, scope, signer.expiry(time.time())))


@router.get(
    "/{job_id}/thumbnails.vtt",
    operation_id="get_thumbnails_vtt",
    response_class=PlainTextResponse,
    responses={
        200: {
            "description": "WebVTT: frame k covers k/fps .. (k+1)/fps.",
            "content": {"text/vtt": {"schema": {"type": "string"}}},
        },
        307: _REDIRECT,
        **problems(403, 404, 409, 410, 503),
    },
    summary="WebVTT track of sprite tiles, for scrubbing previews",
)
async def thumbnails_vtt(
    request: Request,
    job: JobDep,
    settings: SettingsDep,
    storage: StorageDep,
    principal: PrincipalDep,
) -> Response:
    _sprite(job)
    output = _output(job)
    if storage.remote and not principal.auth:
        # The worker stored the track beside the sprite: the same text, from the storage.
        # With auth on the cues carry signed links of this moment, so the API writes them.
        return await object_response(
            request, storage, settings, job_key(job.id, VTT_NAME), VTT_MEDIA_TYPE, "inline"
        )
    sprite_url = _signed(request, job, "sprite") if principal.auth else None
    text = track_of(job.id, output, sprite_url)
    return Response(text, media_type=VTT_MEDIA_TYPE)


# HEAD on the files, answered by FileResponse with the GET's headers and no body (a player
# probing the size, a download manager checking the validators). Left out of the OpenAPI
# document: HTTP gives every GET resource its HEAD.
for _path, _endpoint in (
    ("/{job_id}/video", video),
    ("/{job_id}/thumbnails/{k}", thumbnail),
    ("/{job_id}/sprite.jpg", sprite),
    ("/{job_id}/poster", poster),
):
    router.add_api_route(_path, _endpoint, methods=["HEAD"], include_in_schema=False)
