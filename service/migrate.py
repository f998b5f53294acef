"""Schema migrations (Alembic), safe when several processes start together.

On PostgreSQL the upgrade runs under a transaction-level advisory lock, so the first process
migrates and the others wait, then find nothing to do. The embedded default (SQLite) has one
host, where ``overture serve`` migrates before it starts anything else.
"""

from __future__ import annotations

from pathlib import Path

import sqlalchemy as sa
from alembic import command
from alembic.config import Config
from sqlalchemy.engine import Engine

MIGRATIONS = Path(__file__).with_name("migrations")
# An arbitrary constant shared by every Overture process: "ovrt" in ASCII.
ADVISORY_LOCK_KEY = 0x6F767274


def alembic_config() -> Config:
    config = Config()
    config.set_main_option("script_location", str(MIGRATIONS))
    return config


def upgrade(engine: Engine, revision: str = "head") -> None:
    """Bring the job table's schema to ``revision``."""
    config = alembic_config()
    with engine.begin() as conn:
        if conn.dialect.name == "postgresql":
            conn.execute(sa.text("SELECT pg_advisory_xact_lock(:key)"), {"key": ADVISORY_LOCK_KEY})
        config.attributes["connection"] = conn
        command.upgrade(config, revision)


def current_revision(engine: Engine) -> str | None:
    from alembic.runtime.migration import MigrationContext

    with engine.connect() as conn:
        return MigrationContext.configure(conn).get_current_revision()
