"""When the running attempt is expected to finish, as its worker estimates it (the ETA).

Revision ID: 0005
Revises: 0004
"""

import sqlalchemy as sa
from alembic import op

revision = "0005"
down_revision = "0004"
branch_labels = None
depends_on = None


def upgrade() -> None:
    op.add_column("jobs", sa.Column("eta_at", sa.Float, nullable=True))


def downgrade() -> None:
    op.drop_column("jobs", "eta_at")
