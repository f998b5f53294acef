"""The event stream's generator on a real job table: what it sends, and that it stops when
the client goes away (the request here is a stand-in for Starlette's, which only says whether
the client is still connected)."""

from __future__ import annotations

import asyncio
import json
from collections.abc import Callable

from service.api.sse import job_events
from service.store import JobRecord, JobStore


class Client:
    """Answers ``is_disconnected`` as a Starlette request does, from a flag."""

    def __init__(self) -> None:
        self.gone = False
        self.asked = 0

    async def is_disconnected(self) -> bool:
        self.asked += 1
        return self.gone


def stream(store: JobStore, client: Client, on_event: Callable[[int, str], None]) -> list[str]:
    """Follow a new job's stream to its end; ``on_event(n, chunk)`` after the n-th event."""
    job: JobRecord = store.create(
        {"frames": 4}, {"foreground": "fg.png"}, frames_total=4, max_attempts=3
    )[0]

    async def follow() -> list[str]:
        sent = []
        async for chunk in job_events(client, store, job, poll_seconds=0.01, keepalive_seconds=60):
            sent.append(chunk)
            if chunk.startswith("event: "):
                on_event(sum(c.startswith("event: ") for c in sent), chunk)
        return sent

    return asyncio.run(asyncio.wait_for(follow(), timeout=10))


def test_the_stream_stops_when_the_client_goes_away(store: JobStore) -> None:
    client = Client()

    def leave(n: int, chunk: str) -> None:
        client.gone = True  # the browser tab closes after the first event

    sent = stream(store, client, leave)
    assert sent[0].startswith("retry: ")
    assert len(sent) == 2 and sent[1].startswith("event: status")
    data = json.loads(sent[1].split("data: ", 1)[1])
    assert data["status"] == "queued"  # never final: the stream ended because the client left
    assert client.asked == 1


def test_the_stream_sends_progress_then_ends_at_a_final_status(store: JobStore) -> None:
    def work(n: int, chunk: str) -> None:
        job_id = json.loads(chunk.split("data: ", 1)[1])["id"]
        if n == 1:
            store.claim(job_id, "w1", 60)
        elif n == 2:
            store.heartbeat(job_id, "w1", 60, frames_done=2, frames_total=4)
        elif n == 3:
            store.fail(job_id, "w1", {"type": "internal-error", "detail": "test"})

    sent = stream(store, Client(), work)
    names = [c.split("\n", 1)[0].removeprefix("event: ") for c in sent if c.startswith("event: ")]
    assert names == ["status", "status", "progress", "status"]  # queued, running, 2/4, failed
