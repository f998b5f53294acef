"""The database's rate limiter: two limiters (two API processes) on one job database never
let more than the limit through in a window, batching or not, and refuse the rest."""

from __future__ import annotations

import asyncio

import pytest

from service.ratelimit import SqlRateLimiter, batch_size
from service.store import JobStore


@pytest.mark.parametrize("limit", [7, 1000])  # one by one / batched while far from the limit
def test_two_limiters_share_one_budget(store: JobStore, limit: int) -> None:
    now = [1_000_020.0]  # 20 s into a window
    limiters = [
        SqlRateLimiter(store.engine, limit, inline=False, clock=lambda: now[0]) for _ in range(2)
    ]

    async def run() -> list[bool]:
        hits = [limiters[i % 2].hit("key:a") for i in range(limit * 2)]
        return [not state.exceeded for state in await asyncio.gather(*hits)]

    allowed = asyncio.run(run())
    assert sum(allowed) <= limit
    assert sum(allowed) >= limit - (batch_size(limit) - 1)  # a batch left in one process, at most
    assert allowed[-1] is False
    assert asyncio.run(limiters[0].hit("key:b")).exceeded is False  # another bucket
    now[0] += 60  # the next window starts afresh
    assert asyncio.run(limiters[1].hit("key:a")).exceeded is False
