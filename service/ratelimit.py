"""The request rate of each API key (or client address), shared by every API process.

A fixed window of 60 s per bucket (``key:<id>`` or ``addr:<ip>``), counted where every API
process sees the same number, never in one process's memory:

- :class:`RedisRateLimiter` when the queue is Redis: the ``limits`` library's fixed window on
  its Redis storage (an atomic INCR with its expiry);
- :class:`SqlRateLimiter` otherwise: one atomic upsert of the job database's ``rate_limits``
  row, which returns the new count (SQLite and PostgreSQL both have ``ON CONFLICT ... DO
  UPDATE ... RETURNING``).

A fixed window lets a client spend its limit at the end of one minute and again at the start
of the next (the price of one counter per client, as GitHub's and Shopify's limits have).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

import anyio.to_thread
import sqlalchemy as sa
from sqlalchemy.engine import Engine

from service.settings import Settings

WINDOW_SECONDS = 60


@dataclass(frozen=True)
class RateState:
    """One request counted: the limit, what is left in the window, seconds until it resets."""

    limit: int
    remaining: int
    reset: int
    exceeded: bool
    window: int = WINDOW_SECONDS


class RateLimiter(Protocol):
    async def hit(self, bucket: str) -> RateState: ...


def _state(limit: int, count: int, reset: float) -> RateState:
    return RateState(
        limit=limit,
        remaining=max(limit - count, 0),
        reset=max(1, math.ceil(reset)),
        exceeded=count > limit,
    )


_UPSERT = sa.text(
    "INSERT INTO rate_limits (bucket, window_start, count) VALUES (:bucket, :window, 1) "
    "ON CONFLICT (bucket) DO UPDATE SET "
    "count = CASE WHEN rate_limits.window_start = excluded.window_start "
    "THEN rate_limits.count + 1 ELSE 1 END, "
    "window_start = excluded.window_start "
    "RETURNING count"
)


class SqlRateLimiter:
    """Counters in the job database (one upsert per request)."""

    def __init__(
        self, engine: Engine, limit: int, *, inline: bool, clock: Callable[[], float] = time.time
    ) -> None:
        self.engine = engine
        self.limit = limit
        self.inline = inline
        self._clock = clock

    def hit_now(self, bucket: str) -> RateState:
        now = self._clock()
        window = math.floor(now / WINDOW_SECONDS) * WINDOW_SECONDS
        with self.engine.begin() as conn:
            count = int(conn.execute(_UPSERT, {"bucket": bucket, "window": window}).scalar_one())
        return _state(self.limit, count, window + WINDOW_SECONDS - now)

    async def hit(self, bucket: str) -> RateState:
        if self.inline:
            return self.hit_now(bucket)
        return await anyio.to_thread.run_sync(self.hit_now, bucket)

    def purge(self, older_than: float) -> None:
        with self.engine.begin() as conn:
            conn.execute(
                sa.text("DELETE FROM rate_limits WHERE window_start < :before"),
                {"before": older_than},
            )


class RedisRateLimiter:
    """Counters in Redis, through ``limits`` (its fixed window; keys prefixed by the queue's
    name, so that services sharing a Redis do not share counters)."""

    def __init__(self, url: str, limit: int, prefix: str) -> None:
        from limits import RateLimitItemPerMinute
        from limits.storage import RedisStorage
        from limits.strategies import FixedWindowRateLimiter

        self.limit = limit
        self.item = RateLimitItemPerMinute(limit, namespace=f"{prefix}-rate")
        self.limiter = FixedWindowRateLimiter(RedisStorage(url))

    def hit_now(self, bucket: str) -> RateState:
        allowed = self.limiter.hit(self.item, bucket)
        reset_at, remaining = self.limiter.get_window_stats(self.item, bucket)
        state = _state(self.limit, self.limit - remaining, reset_at - time.time())
        return RateState(state.limit, state.remaining, state.reset, exceeded=not allowed)

    async def hit(self, bucket: str) -> RateState:
        return await anyio.to_thread.run_sync(self.hit_now, bucket)


def make_rate_limiter(settings: Settings, engine: Engine) -> Any:
    """Redis when the queue is Redis, else the job database."""
    queue_url = settings.resolved_queue_url
    if queue_url.startswith(("redis://", "rediss://", "unix://")):
        return RedisRateLimiter(queue_url, settings.rate_limit_per_minute, settings.queue_name)
    return SqlRateLimiter(
        engine, settings.rate_limit_per_minute, inline=engine.dialect.name == "sqlite"
    )
