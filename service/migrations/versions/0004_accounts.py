"""Accounts (issue 11): API keys, each job's owner, webhook deliveries and their attempts,
rate-limit counters, the service's generated secrets, and retention.

Jobs stored before this revision have no owner (only an admin key sees them once auth is
on), no webhook and the default retention, counted from this migration for finished jobs.

Revision ID: 0004
Revises: 0003
"""

import time

import sqlalchemy as sa
from alembic import op

revision = "0004"
down_revision = "0003"
branch_labels = None
depends_on = None

DEFAULT_RETENTION_SECONDS = 7 * 86400.0


def upgrade() -> None:
    op.create_table(
        "api_keys",
        sa.Column("id", sa.String(32), primary_key=True),
        sa.Column("name", sa.String(200), nullable=False),
        sa.Column("admin", sa.Boolean, nullable=False, default=False),
        # sha256 hex of the whole key: keys are 32 random bytes, so a fast hash is enough
        # (no dictionary to attack), and the lookup is one indexed read.
        sa.Column("key_hash", sa.String(64), nullable=False, unique=True),
        sa.Column("webhook_secret", sa.String(200), nullable=False),
        sa.Column("created_at", sa.Float, nullable=False),
        sa.Column("last_used_at", sa.Float, nullable=True),
        sa.Column("revoked_at", sa.Float, nullable=True),
    )
    op.add_column("jobs", sa.Column("owner", sa.String(32), nullable=True))
    op.create_index("ix_jobs_owner_created", "jobs", ["owner", "created_at"])
    op.add_column("jobs", sa.Column("webhook_url", sa.Text, nullable=True))
    op.add_column("jobs", sa.Column("retention_seconds", sa.Float, nullable=True))
    op.add_column("jobs", sa.Column("expires_at", sa.Float, nullable=True))
    op.add_column("jobs", sa.Column("expired_at", sa.Float, nullable=True))
    op.create_index("ix_jobs_expires_at", "jobs", ["expires_at"])
    op.execute(
        sa.text(
            "UPDATE jobs SET expires_at = :now + :seconds WHERE status IN "
            "('succeeded', 'failed', 'canceled')"
        ).bindparams(now=time.time(), seconds=DEFAULT_RETENTION_SECONDS)
    )
    op.create_table(
        "webhook_deliveries",
        sa.Column("id", sa.String(40), primary_key=True),  # the webhook-id header: msg_...
        sa.Column("job_id", sa.String(32), nullable=False, index=True),
        sa.Column("owner", sa.String(32), nullable=True),
        sa.Column("url", sa.Text, nullable=False),
        sa.Column("event_type", sa.String(32), nullable=False),
        sa.Column("payload", sa.Text, nullable=True),  # written at the first attempt
        sa.Column("state", sa.String(16), nullable=False),  # pending / delivered / failed
        sa.Column("attempts", sa.Integer, nullable=False, default=0),
        sa.Column("next_attempt_at", sa.Float, nullable=True),
        sa.Column("lease_expires_at", sa.Float, nullable=True),
        sa.Column("give_up_at", sa.Float, nullable=True),  # null: created_at + the setting
        sa.Column("created_at", sa.Float, nullable=False),
        sa.Column("delivered_at", sa.Float, nullable=True),
    )
    op.create_index("ix_webhook_deliveries_due", "webhook_deliveries", ["state", "next_attempt_at"])
    op.create_table(
        "webhook_attempts",
        sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
        sa.Column("delivery_id", sa.String(40), nullable=False, index=True),
        sa.Column("attempted_at", sa.Float, nullable=False),
        sa.Column("status_code", sa.Integer, nullable=True),
        sa.Column("error", sa.Text, nullable=True),
        sa.Column("duration_seconds", sa.Float, nullable=False),
    )
    op.create_table(
        "rate_limits",
        sa.Column("bucket", sa.String(200), primary_key=True),
        sa.Column("window_start", sa.Float, nullable=False),
        sa.Column("count", sa.Integer, nullable=False),
    )
    op.create_table(
        "service_secrets",
        sa.Column("name", sa.String(64), primary_key=True),
        sa.Column("value", sa.String(200), nullable=False),
        sa.Column("created_at", sa.Float, nullable=False),
    )


def downgrade() -> None:
    op.drop_table("service_secrets")
    op.drop_table("rate_limits")
    op.drop_table("webhook_attempts")
    op.drop_index("ix_webhook_deliveries_due", "webhook_deliveries")
    op.drop_table("webhook_deliveries")
    op.drop_index("ix_jobs_expires_at", "jobs")
    op.drop_index("ix_jobs_owner_created", "jobs")
    with op.batch_alter_table("jobs") as batch:
        for name in ("expired_at", "expires_at", "retention_seconds", "webhook_url", "owner"):
            batch.drop_column(name)
    op.drop_table("api_keys")
