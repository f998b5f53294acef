"""The API's documents as typed values: a job, its progress, outputs, links and errors.

Each model mirrors one schema of ``openapi/openapi.json`` (``components.schemas``), named in
:data:`SCHEMAS`; ``tests/client/test_models.py`` compares their field names and types with
the committed document, so the client cannot drift from the API without a failing test.
Every model keeps fields it does not know (``extra="allow"``): a newer service adding a field
never breaks an older client.
"""

from __future__ import annotations

from datetime import datetime
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict

JobStatus = Literal["queued", "running", "succeeded", "failed", "canceled"]
#: The statuses a job never leaves.
FINAL_STATUSES: frozenset[str] = frozenset({"succeeded", "failed", "canceled"})


class _Model(BaseModel):
    model_config = ConfigDict(extra="allow", frozen=True)


class SequenceStep(_Model):
    """One step of a sequence (image k entering over image k-1); a field left out takes the
    spec's own value."""

    axis: str | None = None
    direction: str | None = None
    edge: str | None = None
    sign: int | None = None
    frames: int | None = None
    hold: int | None = None
    easing: str | None = None


class JobSpec(_Model):
    """The overture to render, named like the command line's options; a field left out takes
    the service's default (the paper's choices). ``format`` is a plain string here, not the
    document's enum, so that a format a newer service adds needs no new client."""

    axis: str | None = None
    direction: str | None = None
    frames: int | None = None
    hold: int | None = None
    lead: int | None = None
    fps: float | None = None
    interpolation: str | None = None
    composite: str | None = None
    background_color: str | list[int] | None = None
    fit: str | None = None
    width: int | None = None
    height: int | None = None
    edge: str | None = None
    sign: int | None = None
    angles: list[float] | None = None
    easing: str | None = None
    steps: list[SequenceStep] | None = None
    format: str | None = None
    codec: str | None = None
    crf: int | None = None
    preset: str | int | None = None
    thumbnail_width: int | None = None
    webhook_url: str | None = None
    retention_seconds: int | None = None

    def to_request(self) -> dict[str, Any]:
        """The fields to send: the ones set, unknown extras included."""
        return self.model_dump(exclude_none=True)


class Progress(_Model):
    frames_done: int
    frames_total: int
    eta_seconds: float | None

    @property
    def fraction(self) -> float:
        """frames_done / frames_total, 0..1."""
        return self.frames_done / self.frames_total if self.frames_total > 0 else 0.0


class JobErrorInfo(_Model):
    """A failed job's error: ``type`` is the slug (``worker-lost``, ``invalid-image``...)."""

    type: str
    detail: str


class JobOutput(_Model):
    format: str
    #: The index of the frame the poster shows (None from a service before posters).
    poster: int | None = None
    width: int
    height: int
    frames: int
    fps: float
    duration: float
    bytes: int
    filename: str


class JobLinks(_Model):
    """Where a job's parts are (paths on the service). Links a later version of the API added
    are optional here, so that the client also reads a service from before them."""

    self: str
    events: str
    video: str
    thumbnails: str
    sprite: str
    vtt: str
    poster: str | None = None


class SignedLinks(_Model):
    """Expiring links that need no key (``...?expires=...&signature=...``); ``thumbnails`` is
    a template with ``{k}`` for the frame's index."""

    events: str
    video: str | None = None
    poster: str | None = None
    sprite: str | None = None
    vtt: str | None = None
    thumbnails: str | None = None
    inputs: str | None = None


class JobInput(_Model):
    """One uploaded image of a job while the service keeps it: ``role`` is ``foreground``,
    ``sequence-N`` (image N+1 of a sequence) or ``background``; ``link`` answers its bytes."""

    role: str
    name: str | None
    link: str
    signed_link: str | None = None


class JobInfo(_Model):
    """A job as ``GET /v1/jobs/{id}`` answers it."""

    id: str
    status: JobStatus
    spec: JobSpec
    attempts: int
    progress: Progress
    error: JobErrorInfo | None
    created_at: datetime
    started_at: datetime | None
    finished_at: datetime | None
    updated_at: datetime
    output: JobOutput | None
    links: JobLinks
    # From the accounts' version of the API on; None from a service before it.
    expires_at: datetime | None = None
    signed_links: SignedLinks | None = None
    # The uploads' file names, for display only (None when the upload had none).
    foreground_name: str | None = None
    background_name: str | None = None
    # The uploaded images while they are kept; empty from a service before them.
    inputs: list[JobInput] = []

    @property
    def is_final(self) -> bool:
        return self.status in FINAL_STATUSES


class JobList(_Model):
    items: list[JobInfo]
    next_cursor: str | None


class ThumbnailList(_Model):
    count: int
    items: list[str]


class KeyInfo(_Model):
    id: str
    name: str
    admin: bool


class Me(_Model):
    """``GET /v1/me``: whether the service asks for keys now, and the key of the request."""

    auth: Literal["on", "off"]
    key: KeyInfo | None


class WebhookAttempt(_Model):
    attempted_at: datetime
    status_code: int | None
    error: str | None
    duration_seconds: float


class WebhookDelivery(_Model):
    """One event of a job's webhook and its attempts; ``id`` is the ``webhook-id`` header."""

    id: str
    type: str
    url: str
    state: Literal["pending", "delivered", "failed"]
    attempts: list[WebhookAttempt]
    next_attempt_at: datetime | None
    created_at: datetime
    delivered_at: datetime | None


class WebhookDeliveries(_Model):
    items: list[WebhookDelivery]


class WebhookEvent(_Model):
    """A webhook delivery's body: ``type`` is ``job.succeeded``, ``job.failed`` or
    ``job.canceled`` (a string, so that a later event type needs no new client)."""

    type: str
    timestamp: datetime
    data: JobInfo


class ProblemItem(_Model):
    field: str
    message: str


class Problem(_Model):
    """RFC 9457 problem details, as every error answer of the service carries them."""

    type: str
    title: str
    status: int
    detail: str
    instance: str | None = None
    field: str | None = None
    errors: list[ProblemItem] | None = None
    limit: str | None = None
    limit_value: float | None = None

    @property
    def slug(self) -> str:
        """The last part of ``type``: ``queue-full`` for ``.../problems/queue-full``."""
        return self.type.rstrip("/").rsplit("/", 1)[-1]


#: The document's schema each model mirrors (``components.schemas`` of openapi/openapi.json).
SCHEMAS: dict[str, type[BaseModel]] = {
    "Job": JobInfo,
    "JobSpec": JobSpec,
    "SequenceStep": SequenceStep,
    "Progress": Progress,
    "JobErrorInfo": JobErrorInfo,
    "JobOutput": JobOutput,
    "JobLinks": JobLinks,
    "JobList": JobList,
    "ThumbnailList": ThumbnailList,
    "SignedLinks": SignedLinks,
    "JobInput": JobInput,
    "KeyInfo": KeyInfo,
    "Me": Me,
    "WebhookAttempt": WebhookAttempt,
    "WebhookDelivery": WebhookDelivery,
    "WebhookDeliveries": WebhookDeliveries,
    "WebhookEvent": WebhookEvent,
    "Problem": Problem,
    "ProblemItem": ProblemItem,
}
