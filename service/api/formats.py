"""GET /v1/formats: the output formats a job may ask for, with their codecs, crf ranges and
presets, read from the engine's one table (:data:`engine.media.formats.OUTPUT_FORMATS`), so
that a client (the page's form) offers only what a format allows without a copy of its own.
"""

from __future__ import annotations

import functools

from fastapi import APIRouter, Response

from service.schemas import FormatList, format_list

router = APIRouter(prefix="/v1", tags=["formats"])


@functools.cache
def _body() -> str:
    return format_list().model_dump_json()


@router.get(
    "/formats",
    operation_id="list_formats",
    response_model=FormatList,
    summary="The output formats, their codecs, crf ranges and presets",
)
async def list_formats() -> Response:
    """The same for every caller and every request of a running service: open (no key
    needed), like the OpenAPI document."""
    return Response(_body(), media_type="application/json")
