"""Scaled out for real: API and worker processes on a shared PostgreSQL job table and a queue.

Every process is started as a separate host would start it (``overture api --port P``,
``overture worker --workers 1``), with the same environment and nothing else in common but
the servers and the shared files folder.
"""

from __future__ import annotations

import re
import zipfile
from concurrent.futures import ThreadPoolExecutor
from io import BytesIO
from pathlib import Path
from typing import Any

import httpx
import pytest
from alembic.script import ScriptDirectory
from PIL import Image

from service.migrate import alembic_config
from service.worker import LEARNED_COSTS

from .conftest import (
    REDIS_HOST,
    REDIS_PORT,
    SMALL_SPEC,
    Cluster,
    PgSchema,
    get_job,
    png_bytes,
    stored_outputs,
    submit,
    wait_for,
)

pytestmark = pytest.mark.scale

JOBS = 30
SUCCEEDED = re.compile(r"job ([0-9a-f]{32}) succeeded")
ATTEMPT = re.compile(r"job ([0-9a-f]{32}): attempt (\d+) by (\S+)")


def head_revision() -> str:
    head = ScriptDirectory.from_config(alembic_config()).get_current_head()
    assert head is not None
    return head


def rendered_by(cluster: Cluster) -> dict[str, list[str]]:
    """Job id -> the worker processes whose logs say they finished it (their own record)."""
    seen: dict[str, list[str]] = {}
    for proc in cluster.procs:
        if proc.args[0] == "worker":
            for job_id in SUCCEEDED.findall(proc.output()):
                seen.setdefault(job_id, []).append(proc.name)
    return seen


def zip_frames(data: bytes) -> list[tuple[int, int]]:
    """Sizes of the PNG frames in a zip output, decoded."""
    sizes = []
    with zipfile.ZipFile(BytesIO(data)) as archive:
        for name in sorted(archive.namelist()):
            with Image.open(BytesIO(archive.read(name))) as frame:
                frame.load()
                sizes.append(frame.size)
    return sizes


def test_migrations_run_once_when_processes_start_together(
    pg_schema: PgSchema, queue_name: str, make_cluster: Any
) -> None:
    """Six hosts starting at the same moment on a fresh schema (three `overture migrate`, an
    API and two workers, which migrate on start too) all come up, and the schema is at head
    with one version row (without the advisory lock they race on CREATE TABLE)."""
    cluster = make_cluster(
        OVERTURE_DATABASE_URL=pg_schema.sqlalchemy_url(),
        OVERTURE_QUEUE_URL=f"redis://{REDIS_HOST}:{REDIS_PORT}/0",
        OVERTURE_QUEUE_NAME=queue_name,
    )
    gate = cluster.gate()
    migrators = [cluster.start(f"migrate-{n}", ["migrate"], gate=gate) for n in (1, 2, 3)]
    api = cluster.api("api", wait=False, gate=gate)
    workers = [cluster.worker(f"worker-{n}", gate=gate) for n in (1, 2)]
    cluster.open_gate()
    for proc in migrators:
        assert proc.popen.wait(timeout=120) == 0, proc.output()
        assert f"job table at revision {head_revision()}" in proc.output()
    cluster.wait_ready(api, timeout=120)
    for proc in workers:
        wait_for(
            lambda p=proc: p.alive() and "consumer started" in p.output(),
            timeout=120,
            what=f"{proc.name} to consume",
        )
    with pg_schema.connect() as conn:
        versions = conn.execute("SELECT version_num FROM alembic_version").fetchall()
        columns = {
            row[0]
            for row in conn.execute(
                "SELECT column_name FROM information_schema.columns "
                "WHERE table_schema = %s AND table_name = 'jobs'",
                (pg_schema.name,),
            )
        }
    assert versions == [(head_revision(),)]
    assert {"id", "status", "attempts", "lease_owner", "lease_expires_at"} <= columns


def test_two_apis_three_workers_render_every_job_exactly_once(
    scaled_env: dict[str, str], pg_schema: PgSchema, queue_kind: str, make_cluster: Any
) -> None:
    # Leases far longer than any render here: a second attempt can only mean a bug.
    cluster = make_cluster(**scaled_env, OVERTURE_LEASE_SECONDS="30")
    every_job_rendered_exactly_once(cluster, pg_schema, queue_kind)


def test_two_apis_three_workers_sharing_only_a_bucket_render_every_job_exactly_once(
    pg_schema: PgSchema, queue_name: str, s3_env: dict[str, str], make_cluster: Any
) -> None:
    """No shared folder: each of the five processes has its own data, files and scratch
    folders; inputs and outputs live in the bucket (moto's S3 server), downloads redirect."""
    cluster = make_cluster(
        OVERTURE_DATABASE_URL=pg_schema.sqlalchemy_url(),
        OVERTURE_QUEUE_URL=f"redis://{REDIS_HOST}:{REDIS_PORT}/0",
        OVERTURE_QUEUE_NAME=queue_name,
        OVERTURE_LEASE_SECONDS="30",
        **s3_env,
    )
    assert cluster.isolated
    every_job_rendered_exactly_once(cluster, pg_schema, "redis")


def every_job_rendered_exactly_once(cluster: Cluster, pg_schema: PgSchema, queue_kind: str) -> None:
    """30 jobs through two APIs and three workers: each rendered once, by one worker, served
    by both APIs alike."""
    cluster.migrate()
    apis = [cluster.api(f"api-{n}", wait=False, migrate=False) for n in (1, 2)]
    for n in (1, 2, 3):
        cluster.worker(f"worker-{n}", workers=1, migrate=False)
    for api in apis:
        cluster.wait_ready(api)

    spec = {**SMALL_SPEC, "format": "zip"}
    images = [png_bytes(48 + 2 * (i % 4), 32, seed=i) for i in range(JOBS)]

    def post(index: int) -> dict[str, Any]:
        return submit(apis[index % 2].url, image=images[index], spec=spec)

    # Submitted concurrently through both APIs, as many clients would.
    with ThreadPoolExecutor(max_workers=6) as pool:
        submitted = list(pool.map(post, range(JOBS)))
    ids = [job["id"] for job in submitted]
    assert len(set(ids)) == JOBS

    def all_final() -> bool:
        rows = pg_schema.jobs()
        return len(rows) == JOBS and all(r["status"] in ("succeeded", "failed") for r in rows)

    wait_for(all_final, timeout=150, interval=0.5, what=f"{JOBS} jobs to finish")

    rows = {row["id"]: row for row in pg_schema.jobs()}
    assert {r["status"] for r in rows.values()} == {"succeeded"}, [
        (r["id"], r["error"]) for r in rows.values() if r["status"] != "succeeded"
    ]
    assert all(r["attempts"] == 1 for r in rows.values()), {
        r["id"]: r["attempts"] for r in rows.values()
    }

    # Exactly once: one attempt logged for each job, by one worker, which finished it. (A
    # worker logs "succeeded" just after the row says so: wait for the last lines.)
    wait_for(lambda: set(ids) <= set(rendered_by(cluster)), timeout=30, what="the workers' logs")
    attempts: dict[str, list[str]] = {}
    for proc in cluster.procs:
        for job_id, number, _owner in ATTEMPT.findall(proc.output()):
            attempts.setdefault(job_id, []).append(f"{proc.name}#{number}")
    assert all(len(attempts.get(job_id, [])) == 1 for job_id in ids), attempts
    by = rendered_by(cluster)
    assert all(len(by.get(job_id, [])) == 1 for job_id in ids), by
    workers_used = {names[0] for names in by.values()}
    assert len(workers_used) >= 2, f"every job went to {workers_used}"

    # Both APIs tell the same story about every job, whichever took the upload.
    for index, job_id in enumerate(ids):
        seen = [get_job(api.url, job_id) for api in apis]
        assert seen[0] == seen[1]
        assert seen[0]["status"] == "succeeded" and seen[0]["attempts"] == 1
        # The output is served by the API that did not accept the upload: shared files, or
        # (a bucket) a redirect to it.
        other = apis[(index + 1) % 2]
        video = httpx.get(f"{other.url}/v1/jobs/{job_id}/video", timeout=30, follow_redirects=True)
        assert video.status_code == 200
        if cluster.isolated:
            assert video.history and video.history[0].status_code == 307
        sizes = zip_frames(video.content)
        assert len(sizes) == seen[0]["output"]["frames"] == 5
        width = 48 + 2 * (index % 4)
        assert set(sizes) == {(width, 32)}
    listings = [
        httpx.get(f"{api.url}/v1/jobs", params={"status": "succeeded", "limit": 100}).json()
        for api in apis
    ]
    assert [j["id"] for j in listings[0]["items"]] == [j["id"] for j in listings[1]["items"]]
    assert set(j["id"] for j in listings[0]["items"]) == set(ids)

    if queue_kind == "postgres":
        # PostgresHuey's tables live in this run's schema (dropped with it), not in public.
        with pg_schema.connect() as conn:
            tables = conn.execute(
                "SELECT table_name FROM information_schema.tables WHERE table_schema = %s",
                (pg_schema.name,),
            ).fetchall()
        assert ("huey_task",) in tables, tables

    # One output per job in the shared folder or the bucket, and no attempt's scratch space
    # left behind (nor, with a bucket, any file of a job in a host's own folders: a worker's
    # host keeps only the costs its renders measured, for the next ETA).
    assert len(stored_outputs(cluster)) == JOBS
    files = Path(cluster.env["OVERTURE_FILES_DIR"])
    if cluster.isolated:
        assert not files.exists(), "no shared folder"
        kept = [
            p
            for p in cluster.host_files()
            if {"scratch", "files"} & set(p.parts) and p.name != LEARNED_COSTS
        ]
        assert kept == [], kept
    else:
        assert not list(files.glob("*/*/work"))
