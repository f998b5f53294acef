"""The webhook deliveries of the job table: one row per event to send, one row per attempt.

A job that reaches succeeded, failed or canceled with a ``webhook_url`` gets a delivery row in
the same transaction as its status change (:mod:`service.store`), so an event is never lost
between the two. The sender (:mod:`service.webhooks`, on every worker host) claims due rows
with a lease, so two hosts never send one attempt twice at once, and a host that dies
mid-attempt leaves a row whose lease expires and which another host sends again: at least
once. Only this module and the store's final transitions speak SQL about deliveries.
"""

from __future__ import annotations

import time
import uuid
from dataclasses import dataclass
from typing import Any

import sqlalchemy as sa
from sqlalchemy.engine import Connection, Engine

metadata = sa.MetaData()

deliveries = sa.Table(
    "webhook_deliveries",
    metadata,
    sa.Column("id", sa.String(40), primary_key=True),
    sa.Column("job_id", sa.String(32), nullable=False, index=True),
    sa.Column("owner", sa.String(32), nullable=True),
    sa.Column("url", sa.Text, nullable=False),
    sa.Column("event_type", sa.String(32), nullable=False),
    sa.Column("payload", sa.Text, nullable=True),
    sa.Column("state", sa.String(16), nullable=False),
    sa.Column("attempts", sa.Integer, nullable=False, default=0),
    sa.Column("next_attempt_at", sa.Float, nullable=True),
    sa.Column("lease_expires_at", sa.Float, nullable=True),
    sa.Column("give_up_at", sa.Float, nullable=True),
    sa.Column("created_at", sa.Float, nullable=False),
    sa.Column("delivered_at", sa.Float, nullable=True),
)

attempts = sa.Table(
    "webhook_attempts",
    metadata,
    sa.Column("id", sa.Integer, primary_key=True, autoincrement=True),
    sa.Column("delivery_id", sa.String(40), nullable=False, index=True),
    sa.Column("attempted_at", sa.Float, nullable=False),
    sa.Column("status_code", sa.Integer, nullable=True),
    sa.Column("error", sa.Text, nullable=True),
    sa.Column("duration_seconds", sa.Float, nullable=False),
)

EVENT_TYPES = {"succeeded": "job.succeeded", "failed": "job.failed", "canceled": "job.canceled"}


def new_message_id() -> str:
    """A Standard Webhooks message id (the ``webhook-id`` header), unique per event."""
    return f"msg_{uuid.uuid4().hex}"


def record_event(
    conn: Connection, *, job_id: str, owner: str | None, url: str, status: str, now: float
) -> str:
    """Insert the pending delivery of a job's final ``status`` (in the caller's transaction)."""
    message_id = new_message_id()
    conn.execute(
        deliveries.insert().values(
            id=message_id,
            job_id=job_id,
            owner=owner,
            url=url,
            event_type=EVENT_TYPES[status],
            state="pending",
            attempts=0,
            next_attempt_at=now,
            created_at=now,
        )
    )
    return message_id


def delete_of_jobs(conn: Connection, job_ids: list[str]) -> None:
    """Drop the deliveries of job rows being deleted (in the caller's transaction)."""
    if not job_ids:
        return
    ids = sa.select(deliveries.c.id).where(deliveries.c.job_id.in_(job_ids))
    conn.execute(attempts.delete().where(attempts.c.delivery_id.in_(ids)))
    conn.execute(deliveries.delete().where(deliveries.c.job_id.in_(job_ids)))


@dataclass(frozen=True)
class Delivery:
    id: str
    job_id: str
    owner: str | None
    url: str
    event_type: str
    payload: str | None
    state: str
    attempts: int
    next_attempt_at: float | None
    lease_expires_at: float | None
    give_up_at: float | None
    created_at: float
    delivered_at: float | None


@dataclass(frozen=True)
class Attempt:
    delivery_id: str
    attempted_at: float
    status_code: int | None
    error: str | None
    duration_seconds: float


class DeliveryStore:
    """Reads and writes of the two delivery tables."""

    def __init__(self, engine: Engine, *, clock: Any = time.time) -> None:
        self.engine = engine
        self._clock = clock

    def claim_due(self, owner: str, lease_seconds: float, limit: int) -> list[Delivery]:
        """Up to ``limit`` pending deliveries due now, each leased to this sender (a
        conditional UPDATE per row: a row another sender leased first is skipped)."""
        now = self._clock()
        due = sa.and_(
            deliveries.c.state == "pending",
            deliveries.c.next_attempt_at <= now,
            sa.or_(deliveries.c.lease_expires_at.is_(None), deliveries.c.lease_expires_at < now),
        )
        claimed: list[Delivery] = []
        with self.engine.begin() as conn:
            ids = (
                conn.execute(
                    sa.select(deliveries.c.id)
                    .where(due)
                    .order_by(deliveries.c.next_attempt_at)
                    .limit(limit)
                )
                .scalars()
                .all()
            )
            for delivery_id in ids:
                result = conn.execute(
                    deliveries.update()
                    .where(deliveries.c.id == delivery_id, due)
                    .values(lease_expires_at=now + lease_seconds)
                )
                if result.rowcount == 1:
                    row = conn.execute(
                        sa.select(deliveries).where(deliveries.c.id == delivery_id)
                    ).one()
                    claimed.append(Delivery(**row._mapping))
        del owner  # the lease is anonymous: a row is anybody's once it expires
        return claimed

    def set_payload(self, delivery_id: str, payload: str) -> None:
        """The body every attempt of this delivery sends (written once, before the first)."""
        with self.engine.begin() as conn:
            conn.execute(
                deliveries.update()
                .where(deliveries.c.id == delivery_id, deliveries.c.payload.is_(None))
                .values(payload=payload)
            )

    def record_attempt(
        self,
        delivery: Delivery,
        *,
        status_code: int | None,
        error: str | None,
        duration: float,
        next_attempt_at: float | None,
    ) -> None:
        """Write one attempt; the delivery becomes delivered (a 2xx), pending again at
        ``next_attempt_at``, or failed (``next_attempt_at`` None: out of time)."""
        now = self._clock()
        ok = status_code is not None and 200 <= status_code < 300
        if ok:
            values: dict[str, Any] = {"state": "delivered", "delivered_at": now}
        elif next_attempt_at is None:
            values = {"state": "failed"}
        else:
            values = {"state": "pending", "next_attempt_at": next_attempt_at}
        with self.engine.begin() as conn:
            conn.execute(
                attempts.insert().values(
                    delivery_id=delivery.id,
                    attempted_at=now,
                    status_code=status_code,
                    error=error,
                    duration_seconds=duration,
                )
            )
            conn.execute(
                deliveries.update()
                .where(deliveries.c.id == delivery.id)
                .values(attempts=deliveries.c.attempts + 1, lease_expires_at=None, **values)
            )

    def of_job(self, job_id: str) -> list[tuple[Delivery, list[Attempt]]]:
        """A job's deliveries (oldest first) with their attempts (oldest first)."""
        with self.engine.connect() as conn:
            rows = conn.execute(
                sa.select(deliveries)
                .where(deliveries.c.job_id == job_id)
                .order_by(deliveries.c.created_at)
            ).all()
            found = []
            for row in rows:
                tries = conn.execute(
                    sa.select(attempts)
                    .where(attempts.c.delivery_id == row.id)
                    .order_by(attempts.c.attempted_at, attempts.c.id)
                ).all()
                found.append(
                    (
                        Delivery(**row._mapping),
                        [
                            Attempt(**{k: v for k, v in t._mapping.items() if k != "id"})
                            for t in tries
                        ],
                    )
                )
        return found

    def redeliver(self, job_id: str, max_age_seconds: float) -> list[str]:
        """Every delivery of the job pending again now, with the same message id and body
        (a receiver deduplicates on ``webhook-id``), retried for ``max_age_seconds`` more."""
        now = self._clock()
        with self.engine.begin() as conn:
            ids = (
                conn.execute(sa.select(deliveries.c.id).where(deliveries.c.job_id == job_id))
                .scalars()
                .all()
            )
            if ids:
                conn.execute(
                    deliveries.update()
                    .where(deliveries.c.job_id == job_id)
                    .values(
                        state="pending",
                        next_attempt_at=now,
                        lease_expires_at=None,
                        give_up_at=now + max_age_seconds,
                    )
                )
        return list(ids)
