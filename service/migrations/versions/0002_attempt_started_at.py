"""The start of a job's current attempt, for its ETA (``started_at`` stays the first's).

Revision ID: 0002
Revises: 0001
"""

import sqlalchemy as sa
from alembic import op

revision = "0002"
down_revision = "0001"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("jobs", sa.Column("attempt_started_at", sa.Float, nullable=True))


def downgrade() -> None:
    op.drop_column("jobs", "attempt_started_at")
