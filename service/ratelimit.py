"""The request rate of each API key (or client address), shared by every API process.

A fixed window of 60 s per bucket (``key:<id>`` or ``addr:<ip>``), counted where every API
process sees the same number, never in one process's memory:

- :class:`RedisRateLimiter` when the queue is Redis: the ``limits`` library's fixed window on
  its Redis storage (an atomic INCR with its expiry);
- :class:`SqlRateLimiter` otherwise: an atomic upsert of the job database's ``rate_limits``
  row, which returns the new count (SQLite and PostgreSQL both have ``ON CONFLICT ... DO
  UPDATE ... RETURNING``), taking a few requests at a time while the limit is far.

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
    "INSERT INTO rate_limits (bucket, window_start, count) VALUES (:bucket, :window, :amount) "
    "ON CONFLICT (bucket) DO UPDATE SET "
    "count = CASE WHEN rate_limits.window_start = excluded.window_start "
    "THEN rate_limits.count + excluded.count ELSE excluded.count END, "
    "window_start = excluded.window_start "
    "RETURNING count"
)


# A process takes up to ``batch_size(limit)`` requests of a bucket's budget from the database
# at once while more than four batches are left, and one at a time after that: one write
# (a commit, ~1-2 ms on SQLite) then serves a batch of requests.
MAX_BATCH = 50


def batch_size(limit: int) -> int:
    """2 % of the limit, 1..:data:`MAX_BATCH` (so at most 2 % of a budget can sit unused in
    one process while another is refused)."""
    return max(1, min(MAX_BATCH, limit // 50))


@dataclass
class _Lease:
    """What this process holds of a bucket's window: requests taken and not yet used, and
    the window's count in the database when it last looked (all processes')."""

    window: float
    allowance: int = 0
    counted: int = 0
    exceeded: bool = False


class SqlRateLimiter:
    """Counters in the job database: one atomic upsert takes a process's next requests of a
    bucket's window (:func:`batch_size` at once while far from the limit, then one by one), so
    that the limit is never passed by all processes together while most requests cost no
    write. Within a window the count only grows, so once it is over the limit the rest of
    the window is refused without asking again. The price: a process may hold up to a
    batch less one of unused requests that another process then cannot have, until the
    window ends (never more than the limit is let through)."""

    def __init__(
        self, engine: Engine, limit: int, *, inline: bool, clock: Callable[[], float] = time.time
    ) -> None:
        self.engine = engine
        self.limit = limit
        self.inline = inline
        self._clock = clock
        self._leases: dict[str, _Lease] = {}

    def take(self, bucket: str, window: float, amount: int) -> int:
        """Add ``amount`` to the bucket's count of ``window`` in the database; the new count."""
        params = {"bucket": bucket, "window": window, "amount": amount}
        with self.engine.begin() as conn:
            return int(conn.execute(_UPSERT, params).scalar_one())

    async def hit(self, bucket: str) -> RateState:
        now = self._clock()
        window = math.floor(now / WINDOW_SECONDS) * WINDOW_SECONDS
        reset = max(1, math.ceil(window + WINDOW_SECONDS - now))
        lease = self._leases.get(bucket)
        if lease is None or lease.window != window:
            if len(self._leases) > 100_000:  # many addresses: forget the old windows
                self._leases = {k: v for k, v in self._leases.items() if v.window == window}
            lease = self._leases[bucket] = _Lease(window)
        if not lease.exceeded and lease.allowance <= 0:
            batch = batch_size(self.limit)
            amount = batch if self.limit - lease.counted > 4 * batch else 1
            if self.inline:
                count = self.take(bucket, window, amount)
            else:
                count = await anyio.to_thread.run_sync(self.take, bucket, window, amount)
            lease.counted = max(lease.counted, count)
            granted = max(0, min(amount, self.limit - (count - amount)))
            lease.allowance += granted
            if granted == 0:
                lease.exceeded = True
        if lease.allowance <= 0:
            return RateState(self.limit, 0, reset, exceeded=True)
        lease.allowance -= 1
        used = min(self.limit, lease.counted - lease.allowance)
        return RateState(self.limit, max(self.limit - used, 0), reset, exceeded=False)


def purge_counters(engine: Engine, older_than: float) -> int:
    """Delete the counters of windows that started before ``older_than`` (the sweeper's;
    a client that stopped calling leaves its last row behind). Returns how many."""
    with engine.begin() as conn:
        result = conn.execute(
            sa.text("DELETE FROM rate_limits WHERE window_start < :before"),
            {"before": older_than},
        )
    return int(result.rowcount or 0)


class RedisRateLimiter:
    """Counters in Redis, through ``limits`` (its fixed window; keys prefixed by the queue's
    name, so that services sharing a Redis do not share counters)."""

    def __init__(self, url: str, limit: int, prefix: str) -> None:
        from limits import RateLimitItemPerMinute
        from limits.storage import RedisStorage
        from limits.strategies import FixedWindowRateLimiter

        self.limit = limit
        self.item = RateLimitItemPerMinute(limit, namespace=f"{prefix}-rate")
        # limits spells a Redis socket redis+unix://, huey unix://.
        if url.startswith("unix://"):
            url = "redis+" + url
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
    # Never inline, even on SQLite: unlike a read, the upsert may wait for another
    # process's write lock (a worker's heartbeat), which must not stall the event loop.
    # (The upsert runs once every BATCH requests of a client, so the thread costs little.)
    return SqlRateLimiter(engine, settings.rate_limit_per_minute, inline=False)
