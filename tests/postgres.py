"""PostgreSQL for the tests: a private schema per test in the machine's shared test database.

A pytest plugin (``pytest_plugins`` in ``tests/conftest.py``), so that any folder's tests ask for
``pg_schema`` by name: the scaled-out tests (``tests/scale``) and the store's contract test.
Each test gets its own schema (the job table, Alembic's version table and PostgresHuey's tables
all land in it through ``search_path``), removed at the end, so runs never see each other's rows.

A server that does not answer skips these tests on a developer's machine and fails them when
the ``CI`` environment variable is set (``scripts/services.sh`` starts it before ``make test``,
so a missing one in CI is a broken set-up, not a reason to go green).
"""

from __future__ import annotations

import json
import os
import urllib.parse
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from typing import Any, NoReturn

import psycopg
import pytest

PG_HOST = "127.0.0.1"
PG_PORT = 5432
PG_DATABASE = "test"
PG_USERS = ("root", "postgres")


def unavailable(what: str, error: object) -> NoReturn:
    """Skip, or fail when CI is set: CI must never pass by skipping the scaled-out proof."""
    message = f"{what} is not reachable: {error}"
    if os.environ.get("CI"):
        pytest.fail(f"{message} (CI is set: scripts/services.sh should have started it)")
    pytest.skip(message)


@pytest.fixture(scope="session")
def pg_user() -> str:
    """The PostgreSQL role that can connect to the test database (trust auth)."""
    errors = []
    for user in PG_USERS:
        try:
            with psycopg.connect(
                host=PG_HOST, port=PG_PORT, dbname=PG_DATABASE, user=user, connect_timeout=3
            ) as conn:
                conn.execute("SELECT 1")
            return user
        except psycopg.Error as exc:
            errors.append(f"{user}: {exc}")
    unavailable(f"PostgreSQL on {PG_HOST}:{PG_PORT}/{PG_DATABASE}", "; ".join(errors))


@dataclass(frozen=True)
class PgSchema:
    """One test's private schema in the shared test database."""

    name: str
    user: str
    host: str = PG_HOST
    port: int = PG_PORT

    def libpq_url(self, *, port: int | None = None, application: str = "") -> str:
        """A libpq URL whose connections use the schema and name themselves after it (so
        the test can find and end them: ``application_name`` starts with the schema)."""
        query = urllib.parse.urlencode(
            {
                "options": f"-csearch_path={self.name}",
                "application_name": f"{self.name}{application}",
            },
            quote_via=urllib.parse.quote,
        )
        return f"postgresql://{self.user}@{self.host}:{port or self.port}/{PG_DATABASE}?{query}"

    def sqlalchemy_url(self, *, port: int | None = None, application: str = "") -> str:
        url = self.libpq_url(port=port, application=application)
        return url.replace("postgresql://", "postgresql+psycopg://", 1)

    def terminate(self, application: str = "") -> int:
        """End every server connection whose application name starts with the schema's name
        plus ``application``; returns how many were ended."""
        with psycopg.connect(self.libpq_url(application="-admin"), autocommit=True) as conn:
            rows = conn.execute(
                "SELECT pg_terminate_backend(pid) FROM pg_stat_activity "
                "WHERE application_name LIKE %s AND application_name NOT LIKE %s "
                "AND pid <> pg_backend_pid()",
                (f"{self.name}{application}%", f"{self.name}-admin%"),
            ).fetchall()
        return sum(1 for (ended,) in rows if ended)

    def connect(self) -> psycopg.Connection:
        return psycopg.connect(self.libpq_url(application="-admin"), autocommit=True)

    def jobs(self) -> list[dict[str, Any]]:
        """Every row of the job table, decoded, read directly (not through our code)."""
        with self.connect() as conn, conn.cursor(row_factory=psycopg.rows.dict_row) as cur:
            rows = cur.execute("SELECT * FROM jobs ORDER BY created_at").fetchall()
        for row in rows:
            for name in ("spec", "inputs", "output", "error"):
                if row[name] is not None:
                    row[name] = json.loads(row[name])
        return rows


@pytest.fixture
def pg_schema(pg_user: str) -> Iterator[PgSchema]:
    schema = PgSchema(name=f"overture_scale_{uuid.uuid4().hex[:12]}", user=pg_user)
    with schema.connect() as conn:
        conn.execute(f'CREATE SCHEMA "{schema.name}"')
    yield schema
    # A process that outlived its test must not hold locks that DROP SCHEMA waits for.
    schema.terminate()
    with schema.connect() as conn:
        conn.execute(f'DROP SCHEMA "{schema.name}" CASCADE')
