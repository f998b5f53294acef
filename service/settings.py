"""One settings object decides where data, the database, the queue and the files live.

Every field is read from an environment variable with the ``OVERTURE_`` prefix
(``OVERTURE_DATA_DIR``, ``OVERTURE_DATABASE_URL``, ...). With none set, everything lives under
``./data``: a SQLite job table, a SqliteHuey queue and the files, so nothing needs installing.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import Field, field_validator
from pydantic_settings import BaseSettings, NoDecode, SettingsConfigDict


class Settings(BaseSettings):
    """Where things live and the limits the service enforces."""

    model_config = SettingsConfigDict(env_prefix="OVERTURE_", extra="ignore")

    data_dir: Path = Field(default=Path("data"), description="Root of everything kept locally.")
    database_url: str | None = Field(
        default=None,
        description="SQLAlchemy URL of the job table; default sqlite:///<data_dir>/overture.db. "
        "PostgreSQL: postgresql+psycopg://user@host/db.",
    )
    queue_url: str | None = Field(
        default=None,
        description="Queue: sqlite:///<path> (SqliteHuey, the default under data_dir), "
        "redis://host:port/db (RedisHuey) or postgresql://... (PostgresHuey).",
    )
    files_dir: Path | None = Field(
        default=None, description="Inputs, videos and thumbnails; default <data_dir>/files."
    )
    queue_name: str = Field(default="overture", description="huey's name: prefixes its keys.")
    host: str = "127.0.0.1"
    port: int = 8000
    workers: int | None = Field(
        default=None, ge=1, description="Worker processes; default the number of cores."
    )

    # Limits: each exceeded one answers 413 / 422 / 429 with its name and value.
    max_upload_bytes: int = Field(default=50 * 1024 * 1024, ge=1)
    max_image_pixels: int = Field(default=40_000_000, ge=1)
    max_frames: int = Field(default=2_000, ge=2)
    max_sequence_images: int = Field(
        default=20,
        ge=1,
        description="Foreground images of one job (a sequence of overtures, each entering over "
        "the one before).",
    )
    max_output_pixels: int = Field(default=3840 * 2160, ge=1)
    # A thumbnail fits in a box width x 4 width: at most 4 x 1024**2 pixels each.
    min_thumbnail_width: int = Field(default=16, ge=1, description="Narrowest thumbnails.")
    max_thumbnail_width: int = Field(default=1024, ge=1, description="Widest thumbnails.")
    max_queued_jobs: int = Field(default=200, ge=1)
    idempotency_key_seconds: float = Field(
        default=24 * 3600.0,
        gt=0,
        description="How long an Idempotency-Key is remembered (IETF httpapi draft).",
    )

    # Resources: a worker, the disk, a shutdown.
    worker_memory_bytes: int | None = Field(
        default=None,
        ge=64 * 1024 * 1024,
        description="Address-space limit (RLIMIT_AS) each worker process applies to itself; "
        "unset: no limit beyond the documented bound of an accepted job.",
    )
    min_free_bytes: int = Field(
        default=256 * 1024 * 1024,
        ge=0,
        description="Under this much free space on the files folder, /readyz answers 503 and "
        "uploads 507 storage-full.",
    )
    shutdown_seconds: float = Field(
        default=30.0,
        gt=0,
        description="SIGTERM to serve / api / worker: graceful this long, then renders are "
        "killed and their jobs released.",
    )

    # Who may talk to the service from a browser, and under which Host names.
    allowed_origins: Annotated[list[str] | None, NoDecode] = Field(
        default=None,
        description="Origins allowed to send unsafe (POST, DELETE) cross-origin requests; "
        "default the service's own origin. JSON list or comma-separated.",
    )
    allowed_hosts: Annotated[list[str] | None, NoDecode] = Field(
        default=None,
        description="Host header values accepted (DNS-rebinding guard); default the loopback "
        "names when bound to loopback, any host otherwise. '*' accepts any.",
    )

    # The job table's delivery guarantee.
    lease_seconds: float = Field(default=20.0, gt=0)
    heartbeat_seconds: float = Field(default=2.0, gt=0)
    max_attempts: int = Field(default=3, ge=1)
    sweep_seconds: float = Field(default=5.0, gt=0)
    requeue_after_seconds: float = Field(
        default=30.0, gt=0, description="Re-enqueue a job queued but not picked up this long."
    )

    # Accounts (issue 11): API keys, quotas and rate limits, webhooks, links, retention.
    auth: Literal["auto", "required", "off"] = Field(
        default="auto",
        description="auto: off only while the API is bound to a loopback address and no key "
        "exists, required otherwise; required; off.",
    )
    metrics_public: bool = Field(
        default=False, description="Serve /metrics without an admin key when auth is on."
    )
    max_active_jobs_per_key: int = Field(
        default=20, ge=1, description="Queued plus running jobs one API key may have."
    )
    rate_limit_per_minute: int = Field(
        default=1200,
        ge=1,
        description="Requests per minute per API key (per client address with auth off).",
    )
    webhook_secret: str | None = Field(
        default=None,
        description="whsec_... signing webhooks with auth off; default generated into "
        "<data_dir>/webhook-secret.",
    )
    webhook_retry_seconds: float = Field(
        default=5.0, gt=0, description="First retry delay of a webhook delivery (doubling)."
    )
    webhook_max_age_seconds: float = Field(
        default=86400.0, gt=0, description="How long a webhook delivery is retried."
    )
    webhook_allow_private: bool = Field(
        default=False,
        description="Allow webhook URLs on loopback, private, link-local or reserved addresses.",
    )
    signed_url_seconds: float = Field(
        default=3600.0, gt=0, description="How long a signed download link stays valid."
    )
    url_signing_secret: str | None = Field(
        default=None,
        description="HMAC key of signed links; default generated once into the job database.",
    )
    retention_seconds: float = Field(
        default=7 * 86400.0,
        gt=0,
        description="How long a finished job's files are kept (a job may ask for less).",
    )
    expired_row_seconds: float = Field(
        default=30 * 86400.0,
        gt=0,
        description="How long the row of an expired job is kept (answering 410) before it goes.",
    )

    @field_validator("allowed_origins", "allowed_hosts", mode="before")
    @classmethod
    def _names(cls, value: Any) -> Any:
        """A JSON list, or names separated by commas (``a.example,b.example``)."""
        if isinstance(value, str):
            text = value.strip()
            if text.startswith("["):
                return json.loads(text)
            return [name.strip() for name in text.split(",") if name.strip()]
        return value

    @property
    def files_path(self) -> Path:
        return self.files_dir if self.files_dir is not None else self.data_dir / "files"

    @property
    def resolved_database_url(self) -> str:
        if self.database_url:
            return self.database_url
        return f"sqlite:///{(self.data_dir / 'overture.db').resolve()}"

    @property
    def resolved_queue_url(self) -> str:
        if self.queue_url:
            return self.queue_url
        return f"sqlite:///{(self.data_dir / 'queue.db').resolve()}"

    @property
    def worker_count(self) -> int:
        return self.workers or max(1, os.cpu_count() or 1)

    def ensure_dirs(self) -> None:
        """Create the data and files folders (the embedded default's only set-up)."""
        self.data_dir.mkdir(parents=True, exist_ok=True)
        self.files_path.mkdir(parents=True, exist_ok=True)


def get_settings(**overrides: object) -> Settings:
    """Read the settings from the environment now (never at import time)."""
    return Settings(**overrides)  # type: ignore[arg-type]
