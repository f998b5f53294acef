"""The event stream's generator on a real job table: what it sends, and that it stops when
the client goes away (the request here is a stand-in for Starlette's, which only says whether
the client is still connected)."""

from __future__ import annotations

import asyncio
import json

from service.api.sse import job_events
from service.store import JobStore


class Client:
    """Answers ``is_disconnected`` as a Starlette request does, from a flag."""

    def __init__(self) -> None:
        self.gone = False
        self.asked = 0

    async def is_disconnected(self) -> bool:
        self.asked += 1
        return self.gone


def test_the_stream_stops_when_the_client_goes_away(store: JobStore) -> None:
    job, _ = store.create({"frames": 4}, {"foreground": "fg.png"}, frames_total=4, max_attempts=3)
    client = Client()

    async def follow() -> list[str]:
        sent = []
        events = job_events(client, store, job, poll_seconds=0.01, keepalive_seconds=60)
        async for chunk in events:
            sent.append(chunk)
            if chunk.startswith("event: status"):
                client.gone = True  # the browser tab closes after the first event
        return sent

    sent = asyncio.run(asyncio.wait_for(follow(), timeout=10))
    assert sent[0].startswith("retry: ")
    assert len(sent) == 2 and sent[1].startswith("event: status")
    data = json.loads(sent[1].split("data: ", 1)[1])
    assert data["status"] == "queued"  # never final: the stream ended because the client left
    assert client.asked == 1


def test_the_stream_sends_progress_then_ends_at_a_final_status(store: JobStore) -> None:
    job, _ = store.create({"frames": 4}, {"foreground": "fg.png"}, frames_total=4, max_attempts=3)
    client = Client()

    async def follow() -> list[str]:
        names = []
        events = job_events(client, store, job, poll_seconds=0.01, keepalive_seconds=60)
        async for chunk in events:
            if chunk.startswith("event: "):
                names.append(chunk.split("\n", 1)[0].removeprefix("event: "))
                if len(names) == 1:
                    store.claim(job.id, "w1", 60)
                elif len(names) == 2:
                    store.heartbeat(job.id, "w1", 60, frames_done=2, frames_total=4)
                elif len(names) == 3:
                    store.fail(job.id, "w1", {"type": "internal-error", "detail": "test"})
        return names

    names = asyncio.run(asyncio.wait_for(follow(), timeout=10))
    assert names == ["status", "status", "progress", "status"]  # queued, running, 2/4, failed
