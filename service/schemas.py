"""What the HTTP API reads and writes, kept apart from the job table's rows.

:class:`JobSpec` is the pydantic view of :class:`service.jobspec.JobRequest` for the
OpenAPI document: one line per field of :data:`service.jobspec.JOB_SPEC_FIELDS` (the
engine's :class:`engine.spec.OvertureSpec` and the job fields of
:class:`engine.output_spec.OutputSpec`; a test holds them equal). It holds no rules of its own:
requests are validated by ``JobRequest.from_mapping``, the defaults quoted in the descriptions
are read from the engine's dataclasses and the thumbnail width range from :class:`Settings`.
"""

from __future__ import annotations

import functools
from datetime import UTC, datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field

from engine.media.formats import ALPHA_FORMATS, CODECS, FILE_FORMATS, OUTPUT_FORMATS
from engine.output_spec import OutputSpec
from engine.spec import Axis, Composite, Direction, Easing, Edge, Fit, Interpolation, OvertureSpec
from service.links import LinkSigner
from service.media_types import video_filename
from service.settings import Settings
from service.store import JobRecord

JobStatus = Literal["queued", "running", "succeeded", "failed", "canceled"]
# The format table's one-file formats, as an enum of the OpenAPI document.
VideoFormat = Literal[FILE_FORMATS]  # type: ignore[valid-type]
# A list cursor is unpadded base64url (service.store encodes "created_at:job_id"); the API
# refuses any other text with 422 before decoding, as base64 decoding would skip stray
# characters. 200 characters leave room over the ~70 a cursor takes.
CURSOR_PATTERN = r"^[A-Za-z0-9_-]{1,200}$"


def _spec_field(name: str, description: str, of: type = OvertureSpec) -> Any:
    """A JSON spec field, None by default, described with the engine's default."""
    default = of.__dataclass_fields__[name].default  # type: ignore[attr-defined]
    return Field(default=None, description=f"{description} Default {default!r}.")


def _setting(name: str) -> Any:
    return Settings.model_fields[name].default


class SequenceStep(BaseModel):
    """One step of a sequence: image k entering over image k-1. Omitted fields take the
    spec's top-level values."""

    model_config = ConfigDict(extra="forbid")

    axis: Axis | None = None
    direction: Direction | None = None
    edge: Edge | None = None
    sign: int | None = None
    frames: int | None = None
    hold: int | None = None
    easing: Easing | None = None


class JobSpec(BaseModel):
    """The overture to render; named like the command line's options. Omitted fields take
    the engine's defaults (the paper's choices)."""

    model_config = ConfigDict(extra="forbid")

    axis: Axis | None = _spec_field("axis", "Skew axis: vertical m' = m + n tan(phi).")
    direction: Direction | None = _spec_field(
        "direction", "in: angles 90 -> 0, the image forms; out: 0 -> 90."
    )
    frames: int | None = _spec_field("frames", "N1, the number of skew frames (>= 2).")
    hold: int | None = _spec_field("hold", "N2, repeats of the full image.")
    lead: int | None = _spec_field("lead", "Frames of the background alone.")
    fps: float | None = _spec_field("fps", "Frames per second, 0.01..240 (gif: up to 50).")
    interpolation: Interpolation | None = _spec_field("interpolation", "Resampling.")
    composite: Composite | None = _spec_field(
        "composite", "How the skewed foreground meets a background image."
    )
    background_color: str | list[int] | None = _spec_field(
        "background_color",
        "Fill without a background image: #rrggbb, a CSS name or r,g,b; or 'transparent' "
        "(RGBA frames, alpha = the skewed foreground's coverage; formats with alpha only: "
        f"{', '.join(ALPHA_FORMATS)}).",
    )
    fit: Fit | None = _spec_field("fit", "How a foreground of another size is fitted.")
    width: int | None = _spec_field("width", "Output width (with height), 1..16384.")
    height: int | None = _spec_field("height", "Output height (with width).")
    edge: Edge | None = _spec_field("edge", "The fixed line; null is the paper's (left / top).")
    sign: int | None = _spec_field("sign", "1 (the paper's positive tan) or -1.")
    angles: list[float] | None = _spec_field("angles", "Explicit skew angles, each 0..90.")
    easing: Easing | None = _spec_field("easing", "Spacing of the schedule.")
    steps: list[SequenceStep] | None = _spec_field(
        "steps",
        "A sequence (several foreground parts): step k's own fields, in order; a missing "
        "entry or field takes the values above.",
    )
    format: VideoFormat | None = _spec_field("format", "Output container.", OutputSpec)
    codec: str | None = _spec_field(
        "codec",
        "mp4: h264, hevc (libx265, tagged hvc1) or av1 (SVT-AV1); each other format has one.",
        OutputSpec,
    )
    crf: int | None = _spec_field(
        "crf",
        "Constant rate factor: h264 / hevc 0..51 (defaults 20 / 24), av1 / webm 0..63 "
        "(default 32); mp4 and webm only.",
        OutputSpec,
    )
    preset: str | int | None = _spec_field(
        "preset",
        "Encoder speed: h264 / hevc ultrafast..placebo (default veryfast), av1 0..13 (default "
        "8, higher is faster); mp4 only.",
        OutputSpec,
    )
    thumbnail_width: int | None = _spec_field(
        "thumbnail_width",
        f"Width of the per-frame thumbnails, {_setting('min_thumbnail_width')}.."
        f"{_setting('max_thumbnail_width')}.",
        OutputSpec,
    )
    webhook_url: str | None = Field(
        default=None,
        description="http(s) URL POSTed a Standard Webhooks event when the job succeeds, fails "
        "or is canceled (see the document's webhooks); a host on a loopback, private, "
        "link-local, multicast or reserved address is refused (422).",
    )
    retention_seconds: int | None = Field(
        default=None,
        ge=1,
        description="Keep the outputs and inputs this long after the job finishes, at most "
        f"the service's retention_seconds (default {int(_setting('retention_seconds'))}).",
    )


class Progress(BaseModel):
    frames_done: int
    frames_total: int
    eta_seconds: float | None = Field(
        description="While running: seconds until the end its worker expects (each frame "
        "weighed by its cost, at the rate measured so far); else null."
    )


class JobErrorInfo(BaseModel):
    type: str = Field(description="Slug of the failure, e.g. invalid-image or worker-lost.")
    detail: str


class JobOutput(BaseModel):
    format: str
    poster: int = Field(description="The index of the frame the poster shows.")
    width: int
    height: int
    frames: int
    fps: float
    duration: float
    bytes: int
    filename: str


class JobLinks(BaseModel):
    self: str
    events: str
    video: str
    thumbnails: str
    sprite: str
    vtt: str
    poster: str


class SignedLinks(BaseModel):
    """Links that work without an Authorization header until ``expires`` (their query):
    to hand to a browser's <video> or EventSource, or to another program."""

    events: str
    video: str | None = None
    poster: str | None = None
    sprite: str | None = None
    vtt: str | None = None
    thumbnails: str | None = Field(
        default=None, description="A template: put the frame's index in place of {k}."
    )
    inputs: str | None = Field(
        default=None,
        description="While the job's inputs are kept: a template, put an input's role in "
        "place of {role} (each of Job.inputs has its own signed_link too).",
    )


class JobInput(BaseModel):
    """One stored input of a job (an uploaded image), while it is kept: every job but a
    canceled one, until its retention ends."""

    role: str = Field(
        description="foreground (the first image), background, or sequence-N: the image N+1 "
        "of a sequence (N from 1)."
    )
    name: str | None = Field(description="The file name the client gave (display only).")
    link: str = Field(description="GET it: the bytes as uploaded, with their Content-Type.")
    signed_link: str | None = Field(
        default=None, description="The same, without an Authorization header, until it expires."
    )


class Job(BaseModel):
    id: str
    status: JobStatus
    spec: JobSpec = Field(description="The spec as stored, every field filled in.")
    attempts: int
    progress: Progress
    error: JobErrorInfo | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime
    output: JobOutput | None
    links: JobLinks
    expires_at: datetime | None = Field(
        description="When the job's files are deleted (its outputs then answer 410); null "
        "until it finishes."
    )
    signed_links: SignedLinks | None = Field(
        description="Expiring links that need no key; video, sprite, vtt and thumbnails once "
        "the outputs exist."
    )
    foreground_name: str | None = Field(
        default=None,
        description="The uploaded foreground's file name, for display only (at most 120 "
        "characters, no path); null when the client gave none.",
    )
    background_name: str | None = Field(
        default=None, description="The uploaded background's file name, as foreground_name."
    )
    inputs: list[JobInput] = Field(
        default_factory=list,
        description="The job's uploaded images while they are kept (empty once canceled or "
        "past retention): the foreground, the later images of a sequence, the background.",
    )


class JobList(BaseModel):
    items: list[Job]
    next_cursor: str | None = Field(
        description="Pass as cursor for the next page; null at the end."
    )


class ThumbnailList(BaseModel):
    count: int
    items: list[str] = Field(description="URLs of the thumbnails in frame order.")


class Health(BaseModel):
    status: str


class ProblemItem(BaseModel):
    field: str
    message: str


class Problem(BaseModel):
    """RFC 9457 problem details; extensions depend on ``type``."""

    model_config = ConfigDict(extra="allow")

    type: str = Field(description="https://overture.dev/problems/<slug>")
    title: str
    status: int
    detail: str
    instance: str | None = None
    field: str | None = Field(default=None, description="The one bad field, when there is one.")
    errors: list[ProblemItem] | None = None
    limit: str | None = Field(default=None, description="The setting that was exceeded.")
    limit_value: float | None = Field(default=None, description="Its value.")


def job_links(job_id: str) -> JobLinks:
    base = f"/v1/jobs/{job_id}"
    return JobLinks(
        self=base,
        events=f"{base}/events",
        video=f"{base}/video",
        thumbnails=f"{base}/thumbnails",
        sprite=f"{base}/sprite.jpg",
        vtt=f"{base}/thumbnails.vtt",
        poster=f"{base}/poster",
    )


def _time(seconds: float | None) -> datetime | None:
    return datetime.fromtimestamp(seconds, UTC) if seconds is not None else None


def eta_seconds(record: JobRecord, now: float) -> float | None:
    """Seconds until the end the running attempt's worker expects (``eta_at``: its
    :class:`service.eta.RenderClock`, from the render's own progress reports); None before
    its first report."""
    if record.status != "running" or record.eta_at is None or record.frames_done <= 0:
        return None
    return round(max(record.eta_at - now, 0.0), 3)


def signed_links(record: JobRecord, signer: LinkSigner, now: float) -> SignedLinks:
    """The job's signed links, valid for the signer's ``seconds`` from ``now`` (the same for
    a minute: kept in a small cache, as GET /v1/jobs/{id} answers them on every poll)."""
    output = record.output
    with_outputs = (
        record.status == "succeeded" and output is not None and not record.is_expired(now)
    )
    kinds: tuple[str, ...] = ("events",)
    if with_outputs and output is not None:
        kinds += ("video",)
        if output.get("poster_path"):
            kinds += ("poster",)
        if output.get("thumbnails"):
            kinds += ("thumbnails",)
        if output.get("sprite"):
            kinds += ("sprite", "vtt")
    if inputs_kept(record, now):
        kinds += ("inputs",)
    return _signed_links(signer, record.id, signer.expiry(now), kinds)


@functools.lru_cache(maxsize=4096)
def _signed_links(
    signer: LinkSigner, job_id: str, expires: int, kinds: tuple[str, ...]
) -> SignedLinks:
    return SignedLinks(**{kind: signer.link(job_id, kind, expires) for kind in kinds})


def inputs_kept(record: JobRecord, now: float) -> bool:
    """Whether the job's uploaded images are still stored: every job but a canceled one (its
    inputs are removed at once) until its retention ends."""
    return record.status != "canceled" and not record.is_expired(now)


def input_roles(record: JobRecord) -> list[tuple[str, str, str | None]]:
    """``(role, stored name, display name)`` of each input the job row names, in the order of
    the upload: ``foreground``, ``sequence-1`` .. (the later images of a sequence), then
    ``background``."""
    inputs = record.inputs
    roles: list[tuple[str, str, str | None]] = []
    if inputs.get("foreground"):
        roles.append(("foreground", inputs["foreground"], inputs.get("foreground_name")))
    names = inputs.get("sequence_names") or []
    for n, stored in enumerate(inputs.get("sequence") or (), start=1):
        roles.append((f"sequence-{n}", stored, names[n - 1] if n - 1 < len(names) else None))
    if inputs.get("background"):
        roles.append(("background", inputs["background"], inputs.get("background_name")))
    return roles


def job_inputs(record: JobRecord, now: float, signed: SignedLinks | None) -> list[JobInput]:
    """The job's inputs as the Job JSON lists them (none once they are removed)."""
    if not inputs_kept(record, now):
        return []
    template = signed.inputs if signed is not None else None
    return [
        JobInput(
            role=role,
            name=name,
            link=f"/v1/jobs/{record.id}/inputs/{role}",
            signed_link=template.replace("{role}", role) if template else None,
        )
        for role, _, name in input_roles(record)
    ]


def _stored_spec(spec: dict[str, Any]) -> JobSpec:
    """The stored spec mapping as the model, unvalidated (it was validated at submit); its
    steps as the step model, so that serialising it does not warn."""
    steps = spec.get("steps")
    if steps is not None:
        spec = {**spec, "steps": [SequenceStep.model_construct(**step) for step in steps]}
    return JobSpec.model_construct(**spec)


def job_from_record(record: JobRecord, now: float, signer: LinkSigner | None = None) -> Job:
    """The public view of a job row (``signed_links`` with a ``signer``, else null)."""
    output = None
    if record.output is not None:
        out = record.output
        output = JobOutput(
            format=out["format"],
            poster=out.get("poster", 0),
            width=out["width"],
            height=out["height"],
            frames=out["frames"],
            fps=out["fps"],
            duration=out["duration"],
            bytes=out["bytes"],
            filename=video_filename(record.id, out["format"], record.inputs.get("foreground_name")),
        )
    error = None
    if record.error is not None:
        error = JobErrorInfo(
            type=str(record.error.get("type", "error")), detail=str(record.error.get("detail", ""))
        )
    signed = signed_links(record, signer, now) if signer is not None else None
    return Job(
        id=record.id,
        status=record.status,  # type: ignore[arg-type]
        # Validated once, at submit (service.jobspec): the stored mapping is taken as it is.
        spec=_stored_spec(record.spec),
        attempts=record.attempts,
        progress=Progress(
            frames_done=record.frames_done,
            frames_total=record.frames_total,
            eta_seconds=eta_seconds(record, now),
        ),
        error=error,
        created_at=_time(record.created_at),  # type: ignore[arg-type]
        started_at=_time(record.started_at),
        finished_at=_time(record.finished_at),
        updated_at=_time(record.updated_at),  # type: ignore[arg-type]
        output=output,
        links=job_links(record.id),
        expires_at=_time(record.expires_at),
        signed_links=signed,
        foreground_name=record.inputs.get("foreground_name"),
        background_name=record.inputs.get("background_name"),
        inputs=job_inputs(record, now, signed),
    )


class CrfRange(BaseModel):
    """A codec's constant rate factor: lower is better (and larger)."""

    min: int
    max: int
    default: int


class CodecInfo(BaseModel):
    name: str = Field(description="The value of the spec's codec.")
    crf: CrfRange | None = Field(description="Its crf range; null: it takes no crf.")
    presets: list[str] = Field(description="Its speed presets (empty: it takes none).")
    default_preset: str | None


class FormatInfo(BaseModel):
    name: str = Field(description="The value of the spec's format.")
    media_type: str
    suffix: str
    alpha: bool = Field(description="Keeps transparency (background_color 'transparent').")
    max_fps: float | None = Field(description="The highest fps it plays as asked, if lower.")
    codecs: list[CodecInfo] = Field(description="What it can be written with, the default first.")


class FormatList(BaseModel):
    items: list[FormatInfo]


def format_list() -> FormatList:
    """The job formats of the engine's table (:data:`engine.media.formats.OUTPUT_FORMATS`,
    one-file formats only) with their codecs, crf ranges and presets."""
    items = []
    for name in FILE_FORMATS:
        kind = OUTPUT_FORMATS[name]
        codecs = []
        for codec_name in kind.codecs:
            codec = CODECS[codec_name]
            crf = None
            if codec.crf is not None:
                crf = CrfRange(min=codec.crf[0], max=codec.crf[1], default=codec.crf[2])
            codecs.append(
                CodecInfo(
                    name=codec.name,
                    crf=crf,
                    presets=list(codec.presets),
                    default_preset=codec.preset,
                )
            )
        items.append(
            FormatInfo(
                name=name,
                media_type=kind.media_type or "",
                suffix=kind.suffix,
                alpha=kind.alpha,
                max_fps=kind.max_fps,
                codecs=codecs,
            )
        )
    return FormatList(items=items)
