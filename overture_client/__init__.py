"""A typed Python client of the Overture service, for pipelines.

::

    from overture_client import Client

    with Client("http://127.0.0.1:8000", api_key=None) as overture:
        job = overture.submit("sunrise.png", spec={"frames": 7, "hold": 3, "format": "mp4"})
        job.wait(on_progress=lambda j: print(j.progress.frames_done, j.progress.eta_seconds))
        job.download("movie1.mp4")

:class:`AsyncClient` is the same with ``await``. It needs only httpx and pydantic (Pillow
only to pass ``PIL.Image`` images), and imports nothing of the service.
"""

from overture_client._http import RetryPolicy
from overture_client.async_client import AsyncClient, AsyncJob
from overture_client.client import Client, Job
from overture_client.errors import (
    ApiError,
    AuthenticationError,
    BadRequestError,
    ConflictError,
    ConnectionFailed,
    DownloadFailed,
    ForbiddenError,
    GoneError,
    JobCanceled,
    JobError,
    JobFailed,
    NotFoundError,
    OvertureError,
    RateLimitedError,
    UnavailableError,
    ValidationError,
    WaitTimeout,
    WebhookVerificationError,
)
from overture_client.models import (
    JobErrorInfo,
    JobInfo,
    JobLinks,
    JobOutput,
    JobSpec,
    Me,
    Problem,
    Progress,
    SignedLinks,
    WebhookDelivery,
    WebhookEvent,
)
from overture_client.webhooks import sign_webhook, verify_webhook, verify_webhook_event

__all__ = [
    "ApiError",
    "AsyncClient",
    "AsyncJob",
    "AuthenticationError",
    "BadRequestError",
    "Client",
    "ConflictError",
    "ConnectionFailed",
    "DownloadFailed",
    "ForbiddenError",
    "GoneError",
    "Job",
    "JobCanceled",
    "JobError",
    "JobErrorInfo",
    "JobFailed",
    "JobInfo",
    "JobLinks",
    "JobOutput",
    "JobSpec",
    "Me",
    "NotFoundError",
    "OvertureError",
    "Problem",
    "Progress",
    "RateLimitedError",
    "RetryPolicy",
    "SignedLinks",
    "UnavailableError",
    "ValidationError",
    "WaitTimeout",
    "WebhookDelivery",
    "WebhookEvent",
    "WebhookVerificationError",
    "sign_webhook",
    "verify_webhook",
    "verify_webhook_event",
]
