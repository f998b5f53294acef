"""Alembic environment: runs on the connection that service.migrate hands over."""

from __future__ import annotations

from alembic import context

from service.store import metadata

connection = context.config.attributes.get("connection")
if connection is None:
    raise RuntimeError("run migrations through `overture migrate` (service.migrate.upgrade)")

context.configure(connection=connection, target_metadata=metadata)
with context.begin_transaction():
    context.run_migrations()
