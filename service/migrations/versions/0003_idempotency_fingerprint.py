"""An Idempotency-Key's request fingerprint and expiry (IETF httpapi Idempotency-Key draft).

A key used again with another request is refused (422 ``idempotency-key-reused``), which needs
what the first request was; a key is forgotten after ``idempotency_key_seconds``. Keys stored
before this revision get no fingerprint (they match any request, as they did) and expire a
day after their job was created (the setting's default).

Revision ID: 0003
Revises: 0002
"""

import sqlalchemy as sa
from alembic import op

revision = "0003"
down_revision = "0002"
branch_labels = None
depends_on = None

DEFAULT_KEY_SECONDS = 24 * 3600.0


def upgrade() -> None:
    op.add_column("jobs", sa.Column("idempotency_fingerprint", sa.String(64), nullable=True))
    op.add_column("jobs", sa.Column("idempotency_expires_at", sa.Float, nullable=True))
    op.execute(
        sa.text(
            "UPDATE jobs SET idempotency_expires_at = created_at + :seconds "
            "WHERE idempotency_key IS NOT NULL"
        ).bindparams(seconds=DEFAULT_KEY_SECONDS)
    )


def downgrade() -> None:
    with op.batch_alter_table("jobs") as batch:
        batch.drop_column("idempotency_expires_at")
        batch.drop_column("idempotency_fingerprint")
