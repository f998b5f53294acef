"""The outputs of a succeeded job: the video, its thumbnails, the sprite sheet and the WebVTT
track that maps time ranges to the sprite's tiles (what players use for scrubbing previews).

Files are served by Starlette's ``FileResponse``, which does ``Accept-Ranges``, single and
multiple ``Range`` requests and ``If-Range``; :mod:`service.api.http_headers` adds what it
leaves out: ``If-None-Match`` / ``If-Modified-Since`` (304) and problem+json for a bad or
unsatisfiable range (Starlette answers those in plain text).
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

from engine.media import (
    FILE_FORMATS,
    OUTPUT_FORMATS,
    POSTER_FORMATS,
    THUMBNAIL_FORMATS,
    SpriteSheet,
)
from service.api.deps import JobDep, PrincipalDep, SettingsDep
from service.api.http_headers import byte_ranges, not_modified
from service.api.problems import problems
from service.errors import Expired, JobNotDone, NotFound
from service.files import JobFiles
from service.schemas import ThumbnailList, video_filename
from service.store import JobRecord

router = APIRouter(prefix="/v1/jobs", tags=["outputs"])

# Each one-file format's media type, from the format table.
MEDIA_TYPES: dict[str, str] = {
    name: media_type
    for name in FILE_FORMATS
    if (media_type := OUTPUT_FORMATS[name].media_type) is not None
}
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


def _file_responses(*media_types: str) -> dict[int | str, dict[str, Any]]:
    content = {t: {"schema": {"type": "string", "format": "binary"}} for t in media_types}
    return {
        200: {"description": "The file.", "content": content},
        206: {"description": "The requested byte range.", "content": content},
        304: {"description": "Not modified (If-None-Match / If-Modified-Since)."},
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
    inline: Annotated[bool, Query(description="inline instead of attachment")] = False,
) -> Response:
    output = _output(job)
    folder = JobFiles(settings.files_path, job.id).folder
    return await file_response(
        request,
        folder / output["video"],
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
    files = JobFiles(settings.files_path, job.id)
    path = files.thumbnails_dir / f"{index:05d}.{THUMBNAIL_FORMATS[fmt]}"
    return await file_response(request, path, f"image/{fmt}")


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
async def sprite(request: Request, job: JobDep, settings: SettingsDep) -> Response:
    path = JobFiles(settings.files_path, job.id).folder / _sprite(job)["path"]
    return await file_response(request, path, "image/jpeg")


# The poster's media type by its file suffix.
_POSTER_MEDIA_TYPES: dict[str, str] = {
    f".{suffix}": f"image/{fmt}" for fmt, suffix in POSTER_FORMATS.items()
}


@router.get(
    "/{job_id}/poster",
    operation_id="get_poster",
    response_class=FileResponse,
    responses=_file_responses(*(f"image/{fmt}" for fmt in POSTER_FORMATS)),
    summary="The poster: the first frame that shows the whole image (PNG when transparent)",
)
async def poster(request: Request, job: JobDep, settings: SettingsDep) -> Response:
    name = _output(job).get("poster_path")
    if not name:
        raise NotFound(f"job {job.id} has no poster")
    path = JobFiles(settings.files_path, job.id).folder / name
    return await file_response(request, path, _POSTER_MEDIA_TYPES[Path(name).suffix])


def _timestamp(seconds: float) -> str:
    millis = round(seconds * 1000)
    hours, millis = divmod(millis, 3_600_000)
    minutes, millis = divmod(millis, 60_000)
    secs, millis = divmod(millis, 1000)
    return f"{hours:02d}:{minutes:02d}:{secs:02d}.{millis:03d}"


def _signed(request: Request, job: JobRecord, scope: str) -> str:
    signer = request.app.state.signer
    return str(signer.link(job.id, scope, signer.expiry(time.time())))


def webvtt(
    job_id: str, frames: int, fps: float, sprite: dict[str, Any], sprite_url: str | None = None
) -> str:
    """Cues of frame k, from k/fps to (k+1)/fps, pointing at its tile of the sprite (the
    engine's :meth:`SpriteSheet.tile`, rebuilt from the stored sprite mapping) at
    ``sprite_url`` (default the plain path; a signed link with auth on)."""
    sprite_url = sprite_url or f"/v1/jobs/{job_id}/sprite.jpg"
    sheet = SpriteSheet(
        Path(sprite["path"]),
        sprite["columns"],
        sprite["rows"],
        sprite["tile_width"],
        sprite["tile_height"],
    )
    lines = ["WEBVTT", ""]
    for k in range(frames):
        x, y, w, h = sheet.tile(k)
        lines += [
            f"{_timestamp(k / fps)} --> {_timestamp((k + 1) / fps)}",
            f"{sprite_url}#xywh={x},{y},{w},{h}",
            "",
        ]
    return "\n".join(lines)


@router.get(
    "/{job_id}/thumbnails.vtt",
    operation_id="get_thumbnails_vtt",
    response_class=PlainTextResponse,
    responses={
        200: {
            "description": "WebVTT: frame k covers k/fps .. (k+1)/fps.",
            "content": {"text/vtt": {"schema": {"type": "string"}}},
        },
        **problems(403, 404, 409, 410, 503),
    },
    summary="WebVTT track of sprite tiles, for scrubbing previews",
)
async def thumbnails_vtt(request: Request, job: JobDep, principal: PrincipalDep) -> Response:
    sprite_info = _sprite(job)
    output = _output(job)
    frames = _thumbnail_count(output) or int(output["frames"])
    sprite_url = _signed(request, job, "sprite") if principal.auth else None
    text = webvtt(job.id, frames, float(output["fps"]), sprite_info, sprite_url)
    return Response(text, media_type="text/vtt; charset=utf-8")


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
