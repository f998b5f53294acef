"""From a validated upload to a queued job: the spec, the limits, the files, the row.

The engine decides what a valid spec is (:meth:`engine.spec.OvertureSpec.from_mapping`); this
module only splits off the service's own fields (``format``, ``thumbnail_width``), names the
unknown ones, and checks the configured limits, each reported with its name and value.
"""

from __future__ import annotations

import json
import logging
import math
import uuid
from dataclasses import dataclass
from typing import Any

from engine.errors import EngineError
from engine.fit import output_size
from engine.spec import OvertureSpec
from service.errors import LimitExceeded, QueueFull, UnknownSpecField, ValidationFailed
from service.files import VIDEO_EXTENSIONS, JobFiles
from service.schemas import (
    DEFAULT_FORMAT,
    DEFAULT_THUMBNAIL_WIDTH,
    ENGINE_SPEC_FIELDS,
    SERVICE_SPEC_FIELDS,
    THUMBNAIL_WIDTH_RANGE,
)
from service.settings import Settings
from service.store import JobRecord, JobStore
from service.uploads import ImageUpload, JobForm

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class JobRequest:
    """A spec that passed the engine's validation, with the service's fields."""

    spec: OvertureSpec
    format: str
    thumbnail_width: int

    def to_mapping(self) -> dict[str, Any]:
        """What the job row stores: the engine's mapping plus the service's fields."""
        return {
            **self.spec.to_mapping(),
            "format": self.format,
            "thumbnail_width": self.thumbnail_width,
        }


# The spec is flat but for two lists (angles, background_color); a few more levels leave room
# and still stop a deeply nested document before the JSON decoder recurses into it.
MAX_SPEC_DEPTH = 8


class _NonFinite:
    """What NaN, Infinity and numbers past float64's range decode to, so the field is named."""

    def __init__(self, text: str) -> None:
        self.text = text


def _parse_float(text: str) -> float | _NonFinite:
    value = float(text)
    return value if math.isfinite(value) else _NonFinite(text)


def _nesting_depth(text: str) -> int:
    """The deepest nesting of arrays and objects in JSON ``text``, brackets in strings aside.

    A plain scan (the spec part is at most 64 KiB): :func:`json.loads` recurses once per level
    and fails with RecursionError, not ValueError, thousands of levels down."""
    depth = deepest = 0
    in_string = escaped = False
    for char in text:
        if in_string:
            if escaped:
                escaped = False
            elif char == "\\":
                escaped = True
            elif char == '"':
                in_string = False
        elif char == '"':
            in_string = True
        elif char in "[{":
            depth += 1
            deepest = max(deepest, depth)
        elif char in "]}":
            depth -= 1
    return deepest


def _is_valid_unicode(text: str) -> bool:
    # A JSON escape like "\\ud800" decodes to a lone surrogate, which no UTF-8 text can hold.
    try:
        text.encode("utf-8")
    except UnicodeEncodeError:
        return False
    return True


def _bad_value(value: Any) -> str | None:
    """Why a decoded JSON value cannot be taken (a non-finite number, invalid Unicode)."""
    if isinstance(value, _NonFinite):
        return f"{value.text} is not a finite number"
    if isinstance(value, str):
        return None if _is_valid_unicode(value) else "a string is not valid Unicode"
    if isinstance(value, list):
        return next((why for why in map(_bad_value, value) if why), None)
    if isinstance(value, dict):
        for key, item in value.items():
            why = _bad_value(key) or _bad_value(item)
            if why:
                return why
    return None


def _load_spec_json(text: str) -> Any:
    """``json.loads`` for the spec, refusing (422) what Python's decoder takes but JSON (RFC
    8259) or the spec cannot hold: NaN / Infinity / 1e400, lone surrogates, deep nesting."""
    if _nesting_depth(text) > MAX_SPEC_DEPTH:
        raise ValidationFailed(
            f"spec is nested more than {MAX_SPEC_DEPTH} levels deep", field="spec"
        )
    try:
        data = json.loads(text, parse_float=_parse_float, parse_constant=_NonFinite)
    except RecursionError:  # the scan above should make this unreachable; never a 500
        raise ValidationFailed("spec is nested too deeply", field="spec") from None
    except ValueError as exc:
        # The decoder's message quotes a position, not the text: safe to show.
        raise ValidationFailed(f"spec is not valid JSON: {exc}", field="spec") from None
    if isinstance(data, dict):
        for key in data:
            if not _is_valid_unicode(key):
                raise ValidationFailed("a spec field name is not valid Unicode", field="spec")
        for key, value in data.items():
            why = _bad_value(value)
            if why:
                raise ValidationFailed(f"{key}: {why}", field=key)
    else:
        why = _bad_value(data)
        if why:
            raise ValidationFailed(f"spec: {why}", field="spec")
    return data


def parse_spec(text: str | None) -> JobRequest:
    """Parse the ``spec`` form field (JSON); an absent or empty one means every default."""
    if text is None or not text.strip():
        data: Any = {}
    else:
        data = _load_spec_json(text)
    if not isinstance(data, dict):
        raise ValidationFailed(
            f"spec must be a JSON object, got {type(data).__name__}", field="spec"
        )
    unknown = sorted(set(data) - ENGINE_SPEC_FIELDS - SERVICE_SPEC_FIELDS)
    if unknown:
        raise UnknownSpecField(
            f"unknown spec field(s): {', '.join(unknown)}",
            errors=[{"field": name, "message": "unknown spec field"} for name in unknown],
        )
    engine_fields = {k: v for k, v in data.items() if k in ENGINE_SPEC_FIELDS}
    try:
        spec = OvertureSpec.from_mapping(engine_fields)
    except EngineError as exc:
        raise ValidationFailed(
            exc.message, field=exc.field or "spec", value=_jsonable(exc.value)
        ) from None
    except (TypeError, ValueError) as exc:  # a value of a kind the engine did not expect
        raise ValidationFailed(f"invalid spec: {exc}", field="spec") from None
    fmt = data.get("format", DEFAULT_FORMAT)
    if fmt is None:
        fmt = DEFAULT_FORMAT
    if not isinstance(fmt, str) or fmt not in VIDEO_EXTENSIONS:
        raise ValidationFailed(
            f"format must be one of {', '.join(VIDEO_EXTENSIONS)}; got {fmt!r}",
            field="format",
            value=_jsonable(fmt),
        )
    width = data.get("thumbnail_width", DEFAULT_THUMBNAIL_WIDTH)
    if width is None:
        width = DEFAULT_THUMBNAIL_WIDTH
    low, high = THUMBNAIL_WIDTH_RANGE
    if isinstance(width, bool) or not isinstance(width, int) or not low <= width <= high:
        raise ValidationFailed(
            f"thumbnail_width must be an integer {low}..{high}, got {width!r}",
            field="thumbnail_width",
            value=_jsonable(width),
        )
    return JobRequest(spec=spec, format=fmt, thumbnail_width=width)


def _jsonable(value: object) -> Any:
    """``value`` if a problem+json body can quote it as it is, else its ``repr``."""
    try:
        # As the response will encode it: no NaN, no lone surrogates (UnicodeEncodeError).
        json.dumps(value, allow_nan=False, ensure_ascii=False).encode("utf-8")
    except (TypeError, ValueError):
        return repr(value)
    return value


def check_limits(request: JobRequest, form: JobForm, settings: Settings) -> None:
    """Frames and output pixels against the settings; 422 ``limit-exceeded`` naming the limit."""
    total = request.spec.total_frames
    if total > settings.max_frames:
        raise LimitExceeded(
            f"lead + skew frames + hold = {total} frames, over the limit of {settings.max_frames}",
            limit="max_frames",
            limit_value=settings.max_frames,
            field="frames",
        )
    background = form.background.size if form.background is not None else None
    try:
        width, height = output_size(form.foreground.size, background, request.spec)
    except ValueError as exc:
        raise ValidationFailed(str(exc), field="foreground") from None
    if width * height > settings.max_output_pixels:
        raise LimitExceeded(
            f"the output of {width}x{height} = {width * height} pixels is over the limit of "
            f"{settings.max_output_pixels}",
            limit="max_output_pixels",
            limit_value=settings.max_output_pixels,
            field="width" if request.spec.width is not None else "foreground",
        )


def check_queue(store: JobStore, settings: Settings) -> None:
    """429 ``queue-full`` when as many jobs are queued as the limit allows."""
    queued = store.count_queued()
    if queued >= settings.max_queued_jobs:
        raise QueueFull(
            f"{queued} jobs are queued, the limit is {settings.max_queued_jobs}; retry later",
            limit="max_queued_jobs",
            limit_value=settings.max_queued_jobs,
        )


def store_job(
    store: JobStore,
    settings: Settings,
    request: JobRequest,
    form: JobForm,
    *,
    idempotency_key: str | None,
) -> tuple[JobRecord, bool]:
    """Write the inputs under a new job's folder, then insert its row (blocking; run it in a
    thread). Returns ``(job, created)``; a concurrent request with the same idempotency key
    that won the race gives its job and ``created=False``, and this one's files are removed."""
    job_id = uuid.uuid4().hex
    files = JobFiles(settings.files_path, job_id)
    inputs: dict[str, str | None] = {"foreground": None, "background": None}
    try:
        for upload in (form.foreground, form.background):
            if upload is not None:
                inputs[upload.role] = _write_input(files, upload)
        job, created = store.create(
            request.to_mapping(),
            inputs,
            frames_total=request.spec.total_frames,
            max_attempts=settings.max_attempts,
            idempotency_key=idempotency_key,
            job_id=job_id,
        )
    except BaseException:
        files.remove()
        raise
    if not created:
        files.remove()
    return job, created


def _write_input(files: JobFiles, upload: ImageUpload) -> str:
    path = files.input_path(upload.role, upload.extension)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_bytes(upload.data)
    return path.relative_to(files.folder).as_posix()
