"""Liveness, readiness and Prometheus metrics.

``/healthz`` answers as long as the process serves requests; ``/readyz`` also reaches the
database and the queue, and finds at least ``OVERTURE_MIN_FREE_BYTES`` free on the files
folder (503 problem whose ``checks`` name what failed: ``database``, ``queue``, ``storage``),
so that a load balancer stops sending uploads to an API whose disk is full; ``/metrics`` is
the Prometheus text exposition format (version 0.0.4), written by hand: three metric
families do not need a client library.
"""

from __future__ import annotations

import logging

from fastapi import APIRouter, Response
from starlette.concurrency import run_in_threadpool

from service.api.deps import Queue, QueueDep, SettingsDep, StoreDep
from service.api.problems import PROBLEM_MEDIA_TYPE, PROBLEM_REF, problems
from service.errors import ServiceUnavailable
from service.schemas import Health
from service.settings import Settings
from service.store import JobStore
from service.submit import free_bytes

log = logging.getLogger(__name__)

router = APIRouter(tags=["health"])

PROMETHEUS_MEDIA_TYPE = "text/plain; version=0.0.4; charset=utf-8"


@router.get("/healthz", operation_id="healthz", response_model=Health, summary="Alive")
async def healthz() -> Health:
    return Health(status="ok")


@router.get(
    "/readyz",
    operation_id="readyz",
    response_model=Health,
    responses=problems(503),
    summary="Database and queue reachable, room on the files folder",
)
async def readyz(store: StoreDep, queue: QueueDep, settings: SettingsDep) -> Health:
    failed: dict[str, str] = {}
    for name, ping in (("database", store.ping), ("queue", queue.ping)):
        try:
            await run_in_threadpool(ping)
        except Exception as exc:
            log.warning("readiness: %s unreachable: %s", name, exc)
            failed[name] = type(exc).__name__
    problems_seen = [f"{name} unreachable" for name in failed]
    storage = _storage_problem(settings)
    if storage is not None:
        log.warning("readiness: %s", storage)
        failed["storage"] = storage
        problems_seen.append("storage full")
    if failed:
        raise ServiceUnavailable(f"not ready: {', '.join(problems_seen)}", checks=failed)
    return Health(status="ready")


def _storage_problem(settings: Settings) -> str | None:
    """Why the files folder cannot take new jobs, or None (a stat: cheap for a probe)."""
    try:
        free = free_bytes(settings)
    except OSError as exc:  # the folder is gone, or its network mount is
        return f"the files folder cannot be read: {exc.strerror or exc}"
    if free < settings.min_free_bytes:
        return (
            f"{free} bytes free on the files folder, under OVERTURE_MIN_FREE_BYTES "
            f"({settings.min_free_bytes})"
        )
    return None


def _collect(store: JobStore, queue: Queue) -> str:
    counts = store.count_by_status()
    render_sum, render_count = store.render_seconds_total()
    lines = [
        "# HELP overture_jobs Jobs in the job table by status.",
        "# TYPE overture_jobs gauge",
        *(f'overture_jobs{{status="{status}"}} {n}' for status, n in counts.items()),
        "# HELP overture_render_seconds Render time of succeeded jobs.",
        "# TYPE overture_render_seconds summary",
        f"overture_render_seconds_sum {render_sum!r}",
        f"overture_render_seconds_count {render_count}",
    ]
    try:
        depth = queue.depth()
    except Exception as exc:
        log.warning("metrics: queue unreachable: %s", exc)
        depth = None
    lines += [
        "# HELP overture_queue_up Whether the queue answered (1) or not (0).",
        "# TYPE overture_queue_up gauge",
        f"overture_queue_up {0 if depth is None else 1}",
    ]
    if depth is not None:
        lines += [
            "# HELP overture_queue_depth Tasks waiting in the queue.",
            "# TYPE overture_queue_depth gauge",
            f"overture_queue_depth {depth}",
        ]
    return "\n".join(lines) + "\n"


@router.get(
    "/metrics",
    operation_id="metrics",
    response_class=Response,
    responses={
        200: {
            "description": "Prometheus text exposition format 0.0.4.",
            "content": {"text/plain": {"schema": {"type": "string"}}},
        },
        403: {
            "description": "Auth is on and the key is not an admin key (forbidden); "
            "OVERTURE_METRICS_PUBLIC=true serves /metrics to anyone.",
            "content": {PROBLEM_MEDIA_TYPE: {"schema": PROBLEM_REF}},
        },
        **problems(503),
    },
    summary="Prometheus metrics",
)
async def metrics(store: StoreDep, queue: QueueDep) -> Response:
    text = await run_in_threadpool(_collect, store, queue)
    return Response(text, media_type=PROMETHEUS_MEDIA_TYPE)
