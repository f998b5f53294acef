"""Who am I (``GET /v1/me``), and a job's webhook deliveries: their attempts, a redelivery.

The browser page asks ``/v1/me`` first: with auth on and no key it is 401, and the page asks
its user for a key.
"""

from __future__ import annotations

from datetime import UTC, datetime
from typing import Literal

from fastapi import APIRouter, FastAPI
from pydantic import BaseModel, Field
from starlette.concurrency import run_in_threadpool

from service.api.deps import DeliveriesDep, JobDep, PrincipalDep, SettingsDep
from service.api.problems import problems
from service.deliveries import Attempt, Delivery
from service.errors import JobNotDone, NoWebhook
from service.schemas import Job

router = APIRouter(tags=["account"])


class KeyInfo(BaseModel):
    id: str
    name: str
    admin: bool


class Me(BaseModel):
    auth: Literal["on", "off"] = Field(description="Whether requests need an API key now.")
    key: KeyInfo | None = Field(description="The key of this request; null with auth off.")


@router.get(
    "/v1/me",
    operation_id="get_me",
    response_model=Me,
    responses=problems(503),
    summary="Whether auth is on, and which API key this request carries",
)
async def me(principal: PrincipalDep) -> Me:
    key = principal.key
    return Me(
        auth="on" if principal.auth else "off",
        key=KeyInfo(id=key.id, name=key.name, admin=key.admin) if key is not None else None,
    )


class WebhookEvent(BaseModel):
    """The body of a webhook delivery (Standard Webhooks 1.0)."""

    type: Literal["job.succeeded", "job.failed", "job.canceled"]
    timestamp: datetime = Field(description="When the job reached the status.")
    data: Job = Field(description="The job, as GET /v1/jobs/{job_id} answers it.")


def add_webhooks(app: FastAPI) -> None:
    """The ``webhooks`` section of the OpenAPI document (3.1): what a receiver gets."""

    headers = (
        ("webhook-id", "msg_...: the same on every attempt of one event; deduplicate on it."),
        ("webhook-timestamp", "Unix seconds of this attempt; refuse one far from your clock."),
        (
            "webhook-signature",
            "v1,<base64 HMAC-SHA256 of '{webhook-id}.{webhook-timestamp}.{body}'> under the "
            "API key's whsec_ secret (base64 after the prefix); with auth off, the service's "
            "(overture keys webhook-secret).",
        ),
    )
    extra = {
        "parameters": [
            {
                "name": name,
                "in": "header",
                "required": True,
                "schema": {"type": "string"},
                "description": text,
            }
            for name, text in headers
        ]
    }
    for event in ("job.succeeded", "job.failed", "job.canceled"):

        async def receive(body: WebhookEvent) -> None:  # pragma: no cover (documentation)
            """Sent to the spec's webhook_url; answer 2xx within 10 s, else it is retried."""

        app.webhooks.add_api_route(
            event,
            receive,
            methods=["POST"],
            operation_id=f"webhook_{event.replace('.', '_')}",
            summary=f"{event}: the job reached {event.split('.')[1]}",
            openapi_extra=extra,
        )


class WebhookAttempt(BaseModel):
    attempted_at: datetime
    status_code: int | None = Field(description="The receiver's status; null: no answer.")
    error: str | None = Field(description="Why it failed: a status, a timeout, a refusal.")
    duration_seconds: float


class WebhookDelivery(BaseModel):
    id: str = Field(description="The webhook-id header: the same for every attempt.")
    type: str = Field(description="job.succeeded, job.failed or job.canceled.")
    url: str
    state: Literal["pending", "delivered", "failed"]
    attempts: list[WebhookAttempt]
    next_attempt_at: datetime | None = Field(description="While pending: the next try.")
    created_at: datetime
    delivered_at: datetime | None


class WebhookDeliveries(BaseModel):
    items: list[WebhookDelivery]


def _time(seconds: float | None) -> datetime | None:
    return datetime.fromtimestamp(seconds, UTC) if seconds is not None else None


def _delivery(delivery: Delivery, attempts: list[Attempt]) -> WebhookDelivery:
    return WebhookDelivery(
        id=delivery.id,
        type=delivery.event_type,
        url=delivery.url,
        state=delivery.state,  # type: ignore[arg-type]
        attempts=[
            WebhookAttempt(
                attempted_at=_time(a.attempted_at),  # type: ignore[arg-type]
                status_code=a.status_code,
                error=a.error,
                duration_seconds=round(a.duration_seconds, 4),
            )
            for a in attempts
        ],
        next_attempt_at=_time(delivery.next_attempt_at) if delivery.state == "pending" else None,
        created_at=_time(delivery.created_at),  # type: ignore[arg-type]
        delivered_at=_time(delivery.delivered_at),
    )


@router.get(
    "/v1/jobs/{job_id}/webhooks",
    operation_id="list_webhook_deliveries",
    response_model=WebhookDeliveries,
    responses=problems(404, 503),
    summary="The job's webhook deliveries and each attempt (time, status code, error)",
)
async def list_deliveries(job: JobDep, deliveries: DeliveriesDep) -> WebhookDeliveries:
    found = await run_in_threadpool(deliveries.of_job, job.id)
    return WebhookDeliveries(items=[_delivery(d, a) for d, a in found])


@router.post(
    "/v1/jobs/{job_id}/webhooks/redeliver",
    operation_id="redeliver_webhooks",
    status_code=202,
    response_model=WebhookDeliveries,
    responses={
        202: {"description": "Pending again: sent at once, same webhook-id and body."},
        **problems(404, 409, 503),
    },
    summary="Send the job's webhook again",
)
async def redeliver(
    job: JobDep, deliveries: DeliveriesDep, settings: SettingsDep
) -> WebhookDeliveries:
    if not job.webhook_url:
        raise NoWebhook(f"job {job.id} has no webhook_url to send to")
    ids = await run_in_threadpool(deliveries.redeliver, job.id, settings.webhook_max_age_seconds)
    if not ids:
        raise JobNotDone(
            f"job {job.id} is {job.status}; its webhook is sent once it has finished",
            job_status=job.status,
        )
    found = await run_in_threadpool(deliveries.of_job, job.id)
    return WebhookDeliveries(items=[_delivery(d, a) for d, a in found])
