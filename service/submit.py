"""From a validated upload to a queued job: the spec, the limits, the files, the row.

No HTTP here: :mod:`service.api.uploads` parses the request into a :class:`JobForm` of
decoded images, and the router (:mod:`service.api.jobs`) hands it to these functions.

The engine decides what a valid spec is (:meth:`service.jobspec.JobRequest.from_mapping`, over
the engine's :class:`~engine.spec.OvertureSpec` and :class:`~engine.output_spec.OutputSpec`);
this module only names the unknown fields and checks the configured limits, each reported with
its name and value.
"""

from __future__ import annotations

import hashlib
import json
import logging
import math
import shutil
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from sqlalchemy.exc import OperationalError

from engine.errors import EngineError
from engine.fit import output_size
from engine.media import ImageInfo
from engine.output_spec import check_format
from engine.spec import MAX_SIDE
from service.errors import (
    IdempotencyKeyReused,
    LimitExceeded,
    QueueFull,
    StorageFull,
    TooManyActiveJobs,
    UnknownSpecField,
    ValidationFailed,
)
from service.files import DISK_FULL_ERRNOS, JobFiles, job_key, job_prefix
from service.jobspec import JOB_SPEC_FIELDS, JobRequest
from service.settings import Settings
from service.ssrf import UnsafeUrl, check_url
from service.storage import Storage
from service.store import (
    Idempotency,
    IdempotencyConflict,
    JobRecord,
    JobStore,
    Quota,
    QuotaExceeded,
)

log = logging.getLogger(__name__)


# Pillow's format names -> the extension a stored input gets.
_EXTENSIONS: dict[str, str] = {"JPEG": ".jpg", "TIFF": ".tif", "MPO": ".jpg"}


@dataclass(frozen=True)
class ImageUpload:
    """One validated image: a file in the API's scratch folder (until the storage takes it),
    its length in bytes and sha256, what decoding found, and the extension to store it as."""

    role: str
    path: Path
    length: int
    sha256: str
    info: ImageInfo
    #: The file name the client gave, made safe for display only (:func:`display_name`).
    name: str | None = None

    def discard(self) -> None:
        """Remove the scratch file (gone already once the storage took it)."""
        self.path.unlink(missing_ok=True)

    @property
    def extension(self) -> str:
        fmt = self.info.format.upper()
        return _EXTENSIONS.get(fmt, f".{fmt.lower()}" if fmt else ".img")

    @property
    def size(self) -> tuple[int, int]:
        return (self.info.width, self.info.height)


#: The longest file name a job keeps for display (longer ones keep their end: the extension).
MAX_NAME_CHARS = 120


def display_name(filename: str | None) -> str | None:
    """The upload's file name as a label, never a path: the last component of either kind of
    slash, without control characters, at most :data:`MAX_NAME_CHARS` (None when empty).

    Only shown to people (the page's library, the download name's stem); files are always
    stored under names of the job's own (:class:`service.files.JobFiles`)."""
    if not filename:
        return None
    base = filename.replace("\\", "/").rsplit("/", 1)[-1]
    clean = "".join(ch for ch in base if ch.isprintable()).strip()
    if clean in ("", ".", ".."):
        return None
    return clean if len(clean) <= MAX_NAME_CHARS else "…" + clean[-(MAX_NAME_CHARS - 1) :]


@dataclass(frozen=True)
class JobForm:
    """A parsed upload: the foreground images in order (more than one: a sequence), the
    background, the spec's text."""

    foregrounds: tuple[ImageUpload, ...]
    background: ImageUpload | None
    spec_text: str | None

    @property
    def foreground(self) -> ImageUpload:
        """The first foreground (the one that decides the frame size with the background)."""
        return self.foregrounds[0]

    @property
    def uploads(self) -> list[ImageUpload]:
        return [u for u in (*self.foregrounds, self.background) if u is not None]

    def discard(self) -> None:
        """Remove what is left of the uploads in the scratch folder."""
        for upload in self.uploads:
            upload.discard()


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
    unknown = sorted(set(data) - set(JOB_SPEC_FIELDS))
    if unknown:
        raise UnknownSpecField(
            f"unknown spec field(s): {', '.join(unknown)}",
            errors=[{"field": name, "message": "unknown spec field"} for name in unknown],
        )
    try:
        return JobRequest.from_mapping(data)
    except EngineError as exc:
        errors = field_errors(data) or [{"field": exc.field or "spec", "message": exc.message}]
        raise ValidationFailed(
            exc.message,
            field=errors[0]["field"],
            errors=errors,
            value=_jsonable(exc.value),
        ) from None
    except (TypeError, ValueError) as exc:  # a value of a kind the engine did not expect
        raise ValidationFailed(f"invalid spec: {exc}", field="spec") from None


# Fields whose rules depend on another one: each is checked together with its partner.
_CHECKED_TOGETHER: dict[str, tuple[str, ...]] = {
    "width": ("width", "height"),
    "height": ("width", "height"),
    "edge": ("axis", "edge"),
    # The codecs are the format's, the crf range and presets the codec's.
    "codec": ("format", "codec"),
    "crf": ("format", "codec", "crf"),
    "preset": ("format", "codec", "preset"),
}


def field_errors(data: dict[str, Any]) -> list[dict[str, str]]:
    """Every invalid field of ``data`` at once, not only the first the engine meets: each
    field is validated alone (with the field it depends on), so ``frames=1, hold=-1, fps=0``
    names all three. Empty when no field is invalid by itself (a rule across fields)."""
    errors: dict[str, str] = {}
    for name in data:
        together = _CHECKED_TOGETHER.get(name, (name,))
        try:
            JobRequest.from_mapping({key: data[key] for key in together if key in data})
        except EngineError as exc:
            field = exc.field or name
            if field in together and field not in errors:
                errors[field] = exc.message
        except (TypeError, ValueError) as exc:
            errors.setdefault(name, f"invalid value: {exc}")
    return [{"field": field, "message": message} for field, message in errors.items()]


def _jsonable(value: object) -> Any:
    """``value`` if a problem+json body can quote it as it is, else its ``repr``."""
    try:
        # As the response will encode it: no NaN, no lone surrogates (UnicodeEncodeError).
        json.dumps(value, allow_nan=False, ensure_ascii=False).encode("utf-8")
    except (TypeError, ValueError):
        return repr(value)
    return value


def check_limits(request: JobRequest, form: JobForm, settings: Settings) -> None:
    """Frames, the output frame's pixels and sides against the limits (422 ``limit-exceeded``
    naming the limit), and the fps against the format (422 ``validation-error``).

    Every size a worker derives follows from what is checked here (docs/design.md, "Bounds"):
    the inputs (``max_image_pixels``, checked by the upload), the frame (``max_output_pixels``,
    sides up to ``max_output_side`` = :data:`engine.spec.MAX_SIDE`), the thumbnails (a box
    ``thumbnail_width x 4 thumbnail_width``, the width from ``min_thumbnail_width`` to
    ``max_thumbnail_width``) and the sprite sheet (at most
    :data:`engine.pipeline.SPRITE_MAX_PIXELS`, else none is written).
    """
    try:
        check_format(request.spec, request.output.format)
    except EngineError as exc:
        raise ValidationFailed(
            exc.message, field=exc.field or "fps", value=_jsonable(exc.value)
        ) from None
    try:
        total = request.spec.sequence_frames(len(form.foregrounds))
    except EngineError as exc:  # more steps than images
        raise ValidationFailed(
            exc.message, field=exc.field or "steps", value=_jsonable(exc.value)
        ) from None
    if total > settings.max_frames:
        what = "lead + skew frames + hold"
        if len(form.foregrounds) > 1:
            what = f"the sequence's lead + skew frames + hold of {len(form.foregrounds)} images"
        raise LimitExceeded(
            f"{what} = {total} frames, over the limit of {settings.max_frames}",
            limit="max_frames",
            limit_value=settings.max_frames,
            field="frames",
        )
    check_thumbnail_width(request, settings)
    background = form.background.size if form.background is not None else None
    try:
        width, height = output_size(form.foreground.size, background, request.spec)
    except ValueError as exc:
        raise ValidationFailed(str(exc), field="foreground") from None
    field = "width" if request.spec.width is not None else "foreground"
    if background is not None and request.spec.width is None:
        field = "background"
    if max(width, height) > MAX_SIDE:
        raise LimitExceeded(
            f"the output of {width}x{height} has a side over {MAX_SIDE} pixels (the longest "
            "side a video encoder takes); crop the image or give width and height",
            limit="max_output_side",
            limit_value=MAX_SIDE,
            field=field,
        )
    if width * height > settings.max_output_pixels:
        raise LimitExceeded(
            f"the output of {width}x{height} = {width * height} pixels is over the limit of "
            f"{settings.max_output_pixels}",
            limit="max_output_pixels",
            limit_value=settings.max_output_pixels,
            field=field,
        )


def check_thumbnail_width(request: JobRequest, settings: Settings) -> None:
    """The thumbnail width within ``min_thumbnail_width``..``max_thumbnail_width`` (422
    ``limit-exceeded`` naming the limit)."""
    low, high = settings.min_thumbnail_width, settings.max_thumbnail_width
    width = request.output.thumbnail_width
    if not low <= width <= high:
        name, limit = ("min_thumbnail_width", low) if width < low else ("max_thumbnail_width", high)
        raise LimitExceeded(
            f"thumbnail_width {width} is outside the limits {low}..{high}",
            limit=name,
            limit_value=limit,
            field="thumbnail_width",
        )


def fingerprint(request: JobRequest, form: JobForm) -> str:
    """The request's fingerprint for its Idempotency-Key (IETF httpapi draft): sha256 of the
    normalised spec mapping (every default filled in, so ``{}`` and the defaults spelt out
    are one request) and of each uploaded file's sha256. File names and the order of the
    parts do not count, except the order of a sequence's foregrounds (another order is
    another video): the same pictures with the same spec are the same job."""

    def digest(upload: ImageUpload | None) -> str | None:
        return upload.sha256 if upload is not None else None

    canonical = json.dumps(
        {
            "spec": request.to_mapping(),
            "foreground": digest(form.foreground),
            "background": digest(form.background),
            **(
                {"sequence": [digest(u) for u in form.foregrounds[1:]]}
                if len(form.foregrounds) > 1
                else {}
            ),
        },
        sort_keys=True,
        separators=(",", ":"),
    )
    return hashlib.sha256(canonical.encode()).hexdigest()


def idempotency_of(
    key: str | None,
    request: JobRequest,
    form: JobForm,
    settings: Settings,
    *,
    owner: str | None = None,
) -> Idempotency | None:
    """The key with this request's fingerprint and the configured lifetime (None: no key).
    With an ``owner`` (the API key) the stored key is scoped to it: two API keys using the
    same Idempotency-Key never meet (``<owner>:<sha256 of the key>``, which also fits the
    column whatever the key's length)."""
    if key is None:
        return None
    stored = key if owner is None else f"{owner}:{hashlib.sha256(key.encode()).hexdigest()}"
    return Idempotency(
        key=stored,
        fingerprint=fingerprint(request, form),
        seconds=settings.idempotency_key_seconds,
    )


def check_webhook(request: JobRequest, settings: Settings) -> None:
    """422 ``validation-error`` on ``webhook_url`` unless it is http(s) to a public address
    (blocking: it resolves the host; see :mod:`service.ssrf`)."""
    if request.webhook_url is None:
        return
    try:
        check_url(request.webhook_url, allow_private=settings.webhook_allow_private)
    except UnsafeUrl as exc:
        raise ValidationFailed(
            f"webhook_url is refused: {exc.reason}", field="webhook_url"
        ) from None


def retention_of(request: JobRequest, settings: Settings) -> float:
    """How long the job's files stay after it finishes: what it asks, at most the setting."""
    if request.retention_seconds is None:
        return settings.retention_seconds
    return min(float(request.retention_seconds), settings.retention_seconds)


def active_quota(settings: Settings, owner: str) -> Quota:
    """An API key's queued plus running jobs, as the store enforces it."""
    return Quota(
        name="max_active_jobs_per_key",
        limit=settings.max_active_jobs_per_key,
        statuses=("queued", "running"),
        where=(("owner", owner),),
    )


def remembered_job(store: JobStore, idempotency: Idempotency | None) -> JobRecord | None:
    """The first job of a live key sent with the same request (blocking); 422
    ``idempotency-key-reused`` when the key was used for another request."""
    if idempotency is None:
        return None
    try:
        return store.get_by_idempotency_key(idempotency)
    except IdempotencyConflict as exc:
        raise _key_reused(exc) from None


def _key_reused(exc: IdempotencyConflict) -> IdempotencyKeyReused:
    return IdempotencyKeyReused(
        f"the Idempotency-Key {exc.key!r} was used for another request (other images or "
        "spec); send this request with a new key",
        field="Idempotency-Key",
    )


def queue_quota(settings: Settings) -> Quota:
    """The queue limit as the store enforces it (atomically with the insert)."""
    return Quota(name="max_queued_jobs", limit=settings.max_queued_jobs)


def check_queue(store: JobStore, settings: Settings) -> None:
    """429 ``queue-full`` early, when as many jobs are queued as the limit allows, before the
    upload is written. Only a shortcut: two requests can both pass it, and the store's
    atomic check in :func:`store_job` is what holds the limit."""
    queued = store.count_queued()
    if queued >= settings.max_queued_jobs:
        raise _queue_full(queued, settings)


def _queue_full(queued: int, settings: Settings) -> QueueFull:
    return QueueFull(
        f"{queued} jobs are queued, the limit is {settings.max_queued_jobs}; retry later",
        limit="max_queued_jobs",
        limit_value=settings.max_queued_jobs,
    )


def store_job(
    store: JobStore,
    storage: Storage,
    settings: Settings,
    request: JobRequest,
    form: JobForm,
    *,
    idempotency: Idempotency | None,
    owner: str | None = None,
) -> tuple[JobRecord, bool]:
    """Hand the inputs to the storage under a new job's prefix, then insert its row
    (blocking; run it in a thread). Returns ``(job, created)``; a concurrent request with the
    same idempotency key and request that won the race gives its job and ``created=False``,
    and this one's inputs are removed. The queue limit is checked with the insert, atomically
    (429 ``queue-full``), and so is an API key's ``max_active_jobs_per_key`` (429
    ``too-many-active-jobs``); a key that meanwhile went to another request is 422."""
    uploads = form.uploads
    check_free_space(settings, need=sum(u.length for u in uploads))
    job_id = uuid.uuid4().hex
    files = _JobInputs(storage, settings, job_id)
    inputs: dict[str, Any] = {"foreground": None, "background": None}
    try:
        inputs["foreground"] = files.write(form.foreground)
        if form.background is not None:
            inputs["background"] = files.write(form.background)
        if len(form.foregrounds) > 1:
            # The later images of a sequence, in order (the first is "foreground").
            inputs["sequence"] = [
                files.write(upload, index)
                for index, upload in enumerate(form.foregrounds[1:], start=1)
            ]
        # The names the client gave, for display only (display_name), never as paths.
        for upload in (form.foreground, form.background):
            if upload is not None and upload.name is not None:
                inputs[f"{upload.role}_name"] = upload.name
        if len(form.foregrounds) > 1 and any(u.name for u in form.foregrounds[1:]):
            inputs["sequence_names"] = [upload.name for upload in form.foregrounds[1:]]
        job, created = store.create(
            request.to_mapping(),
            inputs,
            frames_total=request.spec.sequence_frames(len(form.foregrounds)),
            max_attempts=settings.max_attempts,
            idempotency=idempotency,
            quotas=(queue_quota(settings),)
            + ((active_quota(settings, owner),) if owner is not None else ()),
            job_id=job_id,
            owner=owner,
            webhook_url=request.webhook_url,
            retention_seconds=retention_of(request, settings),
        )
    except QuotaExceeded as exc:
        files.remove()
        if exc.quota.name == "max_active_jobs_per_key":
            raise TooManyActiveJobs(
                f"this API key has {exc.count} queued or running jobs, the limit is "
                f"{exc.quota.limit}; retry when one has finished",
                limit=exc.quota.name,
                limit_value=exc.quota.limit,
            ) from None
        raise _queue_full(exc.count, settings) from None
    except IdempotencyConflict as exc:
        files.remove()
        raise _key_reused(exc) from None
    except OSError as exc:
        files.remove()  # a half-written input must not stay, nor count as a job's
        if exc.errno in DISK_FULL_ERRNOS:
            raise storage_full(settings) from None
        raise
    except OperationalError as exc:
        files.remove()
        # SQLite's SQLITE_FULL: the job table shares the full disk. Not "database down".
        if "disk is full" in str(exc.orig):
            raise storage_full(settings) from None
        raise
    except BaseException:
        files.remove()
        raise
    if not created:
        files.remove()
    return job, created


def free_bytes(settings: Settings) -> int:
    """Free space (for an unprivileged writer) on the file system of the files folder, or
    with objects in a bucket, of the scratch folder (where uploads are checked and renders
    written)."""
    folder = settings.files_path if settings.storage_kind == "file" else settings.scratch_path
    return shutil.disk_usage(folder).free


def check_free_space(settings: Settings, *, need: int = 0) -> None:
    """507 ``storage-full`` unless ``need`` bytes fit with ``min_free_bytes`` to spare: the
    room the service keeps for the videos of jobs already accepted."""
    if free_bytes(settings) - need < settings.min_free_bytes:
        raise storage_full(settings)


def storage_full(settings: Settings) -> StorageFull:
    return StorageFull(
        "the service has no room to store new jobs right now; retry later",
        limit="min_free_bytes",
        limit_value=settings.min_free_bytes,
    )


class _JobInputs:
    """The inputs of a job being stored: moved into the storage under the names
    :class:`JobFiles` decides, and removed (the job's prefix) when it is not created."""

    def __init__(self, storage: Storage, settings: Settings, job_id: str) -> None:
        self.storage = storage
        self.job_id = job_id
        self.names = JobFiles(settings.files_path, job_id)

    def write(self, upload: ImageUpload, index: int = 0) -> str:
        """Move the checked upload into the storage; returns its name relative to the job."""
        path = self.names.input_path(upload.role, upload.extension, index)
        name = path.relative_to(self.names.folder).as_posix()
        content_type = f"image/{upload.info.format.lower() or 'octet-stream'}"
        self.storage.put_file(
            job_key(self.job_id, name), upload.path, content_type=content_type, move=True
        )
        return name

    def remove(self) -> None:
        try:
            self.storage.delete_prefix(job_prefix(self.job_id))
        except Exception:
            # Leftover inputs of a job that does not exist cost room, not correctness.
            log.exception("could not remove the inputs of job %s", self.job_id)
