"""The asyncio client against the real service: 50 submits at once, each followed on its
own event stream to the end, and the rest of its calls."""

from __future__ import annotations

import asyncio
from pathlib import Path
from typing import Any

import pytest

from overture_client import AsyncClient, NotFoundError

pytestmark = pytest.mark.e2e
CONCURRENT = 50


def test_fifty_concurrent_submits_each_make_one_job_and_all_finish(
    service: Any, png: Any, tmp_path: Path
) -> None:
    images = [png(16, 12, seed) for seed in range(CONCURRENT)]
    spec = {"frames": 2, "hold": 0, "format": "gif", "thumbnail_width": 16}

    async def run() -> tuple[list[Any], list[Any]]:
        async with AsyncClient(service.url) as client:
            jobs = await asyncio.gather(*(client.submit(image, spec=spec) for image in images))
            finished = await asyncio.gather(*(job.wait(timeout=120) for job in jobs))
            listed = [job async for job in client.list(limit=CONCURRENT, page_size=7)]
            return finished, listed

    finished, listed = asyncio.run(run())
    ids = [job.id for job in finished]
    assert len(set(ids)) == CONCURRENT
    assert all(job.status == "succeeded" for job in finished)
    # The newest fifty are these fifty (in some order: they were submitted at once).
    assert {job.id for job in listed} == set(ids)


def test_every_call_of_the_async_client(service: Any, png: Any, tmp_path: Path) -> None:
    async def run() -> None:
        progress: list[str] = []

        async def on_progress(job: Any) -> None:
            progress.append(job.status)

        async with AsyncClient(service.url) as client:
            job = await client.submit([png(48, 32, 60)], spec={"frames": 4, "format": "mp4"})
            assert (await job.wait(timeout=60, on_progress=on_progress)).status == "succeeded"
            assert progress[-1] == "succeeded"
            written = await job.download(tmp_path / "a.mp4")
            assert job.output is not None and written.stat().st_size == job.output.bytes
            thumbnails = await job.thumbnails()
            assert len(thumbnails) == job.output.frames
            assert (await job.sprite())[:3] == b"\xff\xd8\xff"
            assert (await job.vtt()).startswith("WEBVTT")
            assert (await client.get(job.id)).status == "succeeded"

            running = await client.submit(png(160, 120, 61), spec={"frames": 1500, "hold": 0})
            assert (await client.cancel(running.id)).status == "canceled"
            await client.delete(running.id)
            await job.delete()
            for gone in (running.id, job.id):
                with pytest.raises(NotFoundError):
                    await client.get(gone)

    asyncio.run(run())
