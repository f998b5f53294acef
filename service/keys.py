"""API keys and the service's generated secrets, in the job database.

A key is ``ov_`` and 32 random bytes (``secrets.token_urlsafe``); only its sha256 is stored,
so a copy of the database opens nothing. The key's random part is as strong as a 256-bit
key, so a slow password hash would add nothing but latency: a lookup is one indexed read of
the hash, and the hash found is compared again with :func:`hmac.compare_digest`. Each key
also has a Standard Webhooks signing secret (``whsec_`` and base64 of 32 random bytes), shown
once with the key; it is kept as it is, since the worker hosts sign with it.

The service's own secrets (the HMAC key of signed links) are generated once into
``service_secrets`` by whichever process needs them first; every process then reads the same.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import os
import secrets
import time
import uuid
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Engine

KEY_PREFIX = "ov_"
SECRET_PREFIX = "whsec_"
KEY_BYTES = 32

metadata = sa.MetaData()

api_keys = sa.Table(
    "api_keys",
    metadata,
    sa.Column("id", sa.String(32), primary_key=True),
    sa.Column("name", sa.String(200), nullable=False),
    sa.Column("admin", sa.Boolean, nullable=False, default=False),
    sa.Column("key_hash", sa.String(64), nullable=False, unique=True),
    sa.Column("webhook_secret", sa.String(200), nullable=False),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("last_used_at", sa.Float, nullable=True),
    sa.Column("revoked_at", sa.Float, nullable=True),
)

service_secrets = sa.Table(
    "service_secrets",
    metadata,
    sa.Column("name", sa.String(64), primary_key=True),
    sa.Column("value", sa.String(200), nullable=False),
    sa.Column("created_at", sa.Float, nullable=False),
)


def key_hash(key: str) -> str:
    """The stored form of a key: sha256 hex of its text."""
    return hashlib.sha256(key.encode("utf-8")).hexdigest()


def new_webhook_secret() -> str:
    """A Standard Webhooks secret: ``whsec_`` + base64 of 32 random bytes."""
    return SECRET_PREFIX + base64.b64encode(secrets.token_bytes(KEY_BYTES)).decode()


@dataclass(frozen=True)
class ApiKey:
    """A key as stored (never the key itself)."""

    id: str
    name: str
    admin: bool
    webhook_secret: str
    created_at: float
    last_used_at: float | None
    revoked_at: float | None

    @property
    def active(self) -> bool:
        return self.revoked_at is None


@dataclass(frozen=True)
class NewKey:
    """What ``create`` hands back once: the stored key, the key and its webhook secret."""

    record: ApiKey
    key: str


def _key(row: Any) -> ApiKey:
    data = dict(row._mapping)
    data.pop("key_hash", None)
    data["admin"] = bool(data["admin"])
    return ApiKey(**data)


class KeyStore:
    """Reads and writes of ``api_keys`` and ``service_secrets``."""

    def __init__(self, engine: Engine, *, clock: Any = time.time) -> None:
        self.engine = engine
        self._clock = clock

    def create(self, name: str, *, admin: bool = False) -> NewKey:
        key = KEY_PREFIX + secrets.token_urlsafe(KEY_BYTES)
        row = {
            "id": uuid.uuid4().hex[:16],
            "name": name,
            "admin": admin,
            "key_hash": key_hash(key),
            "webhook_secret": new_webhook_secret(),
            "created_at": self._clock(),
        }
        with self.engine.begin() as conn:
            conn.execute(api_keys.insert().values(**row))
            stored = conn.execute(sa.select(api_keys).where(api_keys.c.id == row["id"])).one()
        return NewKey(record=_key(stored), key=key)

    def list(self) -> list[ApiKey]:
        with self.engine.connect() as conn:
            rows = conn.execute(sa.select(api_keys).order_by(api_keys.c.created_at)).all()
        return [_key(r) for r in rows]

    def get(self, key_id: str) -> ApiKey | None:
        with self.engine.connect() as conn:
            row = conn.execute(sa.select(api_keys).where(api_keys.c.id == key_id)).first()
        return _key(row) if row is not None else None

    def revoke(self, key_id: str) -> bool:
        """Revoke an active key; False when there is none of that id (or it is revoked)."""
        with self.engine.begin() as conn:
            result = conn.execute(
                api_keys.update()
                .where(api_keys.c.id == key_id, api_keys.c.revoked_at.is_(None))
                .values(revoked_at=self._clock())
            )
        return result.rowcount == 1

    def authenticate(self, key: str) -> ApiKey | None:
        """The active key whose hash this is, or None (unknown or revoked)."""
        digest = key_hash(key)
        with self.engine.connect() as conn:
            row = conn.execute(sa.select(api_keys).where(api_keys.c.key_hash == digest)).first()
        if row is None or not hmac.compare_digest(row.key_hash, digest):
            return None
        found = _key(row)
        return found if found.active else None

    def touch(self, key_id: str) -> None:
        """Record a use (callers do this at most once a minute per key)."""
        with self.engine.begin() as conn:
            conn.execute(
                api_keys.update().where(api_keys.c.id == key_id).values(last_used_at=self._clock())
            )

    def any_key(self) -> bool:
        """Whether any key was ever created (a revoked one too: once keys exist, auto stays
        on, so that revoking the last key does not open the service)."""
        with self.engine.connect() as conn:
            return conn.execute(sa.select(api_keys.c.id).limit(1)).first() is not None

    def secret(self, name: str) -> str:
        """The service secret ``name``: generated by the first process that asks, then read
        by every other (an insert that loses the race reads the winner's)."""
        query = sa.select(service_secrets.c.value).where(service_secrets.c.name == name)
        with self.engine.connect() as conn:
            value = conn.execute(query).scalar()
        if value is not None:
            return str(value)
        candidate = secrets.token_urlsafe(KEY_BYTES)
        try:
            with self.engine.begin() as conn:
                conn.execute(
                    service_secrets.insert().values(
                        name=name, value=candidate, created_at=self._clock()
                    )
                )
        except sa.exc.IntegrityError:
            pass
        with self.engine.connect() as conn:
            return str(conn.execute(query).scalar_one())


WEBHOOK_SECRET_FILE = "webhook-secret"


def service_webhook_secret(settings: Any) -> str:
    """The secret that signs webhooks of jobs without an owner (auth off):
    ``OVERTURE_WEBHOOK_SECRET``, else ``<data_dir>/webhook-secret``, generated (mode 0600) by
    the first process that needs it."""
    if settings.webhook_secret:
        return str(settings.webhook_secret)
    path = Path(settings.data_dir) / WEBHOOK_SECRET_FILE
    try:
        return path.read_text().strip()
    except FileNotFoundError:
        pass
    path.parent.mkdir(parents=True, exist_ok=True)
    candidate = new_webhook_secret()
    try:
        # O_EXCL: of two processes generating at once, one writes and both read its secret.
        fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
    except FileExistsError:
        return path.read_text().strip()
    with os.fdopen(fd, "w") as handle:
        handle.write(candidate + "\n")
    return candidate
