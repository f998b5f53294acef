"""The application factory: ``create_app(settings)`` -> FastAPI.

Nothing is built at import time. ``create_app`` wires the routers and the one error handler;
the job store and the queue are opened in the lifespan, the storage (which connects only
when used) with the app, (so generating the OpenAPI document
touches no database) and closed at shutdown. With the embedded SQLite default, the lifespan
also brings the job table's schema to head, which is a no-op once it is there.

``overture api`` runs ``uvicorn --factory service.api.app:create_app``.
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from contextlib import asynccontextmanager

from fastapi import FastAPI
from sqlalchemy.exc import OperationalError
from starlette.concurrency import run_in_threadpool

from service.api import account, formats, health, inputs, jobs, outputs, web
from service.api.auth import Authentication, AuthState
from service.api.guards import RequestGuards
from service.api.openapi import api_routes, build_openapi
from service.api.problems import install_error_handler
from service.api.uploads import remove_stale_uploads
from service.deliveries import DeliveryStore
from service.keys import KeyStore
from service.links import make_link_signer
from service.migrate import upgrade
from service.queue import JobQueue
from service.ratelimit import make_rate_limiter
from service.settings import Settings, get_settings
from service.storage import open_storage
from service.store import JobStore

DESCRIPTION = """Skew-transition ("overture") videos from still images, after Nuruzzaman,
*Digitally Animated Overture using Skewing in Two Dimensions*. Submit a job with
`POST /v1/jobs`, follow it with `GET /v1/jobs/{id}` or its Server-Sent Events, then fetch the
video, its thumbnails, sprite sheet and WebVTT track. Every error is
`application/problem+json` with a stable `type`."""


# The version of the HTTP contract (the /v1 of the paths), not of the package: the committed
# OpenAPI document must not change with how, or whether, the package was installed.
API_VERSION = "1.0.0"


def open_backends(settings: Settings) -> tuple[JobStore, JobQueue]:
    """The job store (migrated, for the embedded SQLite default) and the queue."""
    settings.ensure_dirs()
    store = JobStore.from_url(settings.resolved_database_url)
    if store.embedded:
        try:
            upgrade(store.engine)
        except OperationalError:
            # Another process created the table at the same moment ("already exists", or a
            # busy snapshot); the second run finds the schema at head and does nothing.
            upgrade(store.engine)
    removed = remove_stale_uploads(settings.scratch_path)
    if removed:
        logging.getLogger(__name__).info("removed %d stale upload copies from scratch", removed)
    return store, JobQueue(settings)


def open_accounts(app: FastAPI, settings: Settings, store: JobStore) -> None:
    """The key table, the link signer, the rate limiter and the webhook deliveries, on
    ``app.state`` for the middleware (:mod:`service.api.auth`) and the routes."""
    keys = KeyStore(store.engine)
    app.state.keys = keys
    app.state.auth = AuthState(settings, keys, inline=store.reads_inline)
    app.state.signer = make_link_signer(settings, keys)
    app.state.limiter = make_rate_limiter(settings, store.engine)
    app.state.deliveries = DeliveryStore(store.engine)


# GET routes whose answer is a document (JSON or text): each answers HEAD too, with the GET's
# status and headers and no body (RFC 9110 9.3.2). The files answer HEAD in outputs.py; the
# event stream does not (its answer never ends for a running job).
HEAD_OPERATIONS = frozenset(
    {
        "list_jobs",
        "get_job",
        "list_formats",
        "list_thumbnails",
        "get_thumbnails_vtt",
        "healthz",
        "readyz",
        "metrics",
        "get_me",
        "list_webhook_deliveries",
    }
)


def add_head_routes(app: FastAPI) -> None:
    """A HEAD route beside each GET of :data:`HEAD_OPERATIONS` (FastAPI adds none by itself;
    the OpenAPI document lists them, see :mod:`service.api.openapi`)."""
    for route in api_routes(app):
        if route.operation_id not in HEAD_OPERATIONS:
            continue
        app.add_api_route(
            route.path,
            route.endpoint,
            methods=["HEAD"],
            include_in_schema=False,
            response_class=route.response_class,
            status_code=route.status_code,
        )


def create_app(settings: Settings | None = None) -> FastAPI:
    """The Overture API for ``settings`` (read from the environment when None)."""
    settings = settings if settings is not None else get_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store, queue = await run_in_threadpool(open_backends, settings)
        app.state.store, app.state.queue = store, queue
        await run_in_threadpool(open_accounts, app, settings, store)
        try:
            yield
        finally:
            queue.close()
            store.close()
            storage.close()

    app = FastAPI(
        title="Overture",
        version=API_VERSION,
        description=DESCRIPTION,
        lifespan=lifespan,
        # FastAPI's /docs and /redoc pages load their scripts from a CDN; the schema itself is
        # served at /openapi.json and committed as openapi/openapi.json.
        docs_url=None,
        redoc_url=None,
    )
    # Built here, not in the lifespan: it opens no connection until used, and the page's
    # Content-Security-Policy names its origin.
    storage = open_storage(settings)
    app.state.settings = settings
    app.state.storage = storage
    install_error_handler(app)
    app.include_router(jobs.router)
    app.include_router(outputs.router)
    app.include_router(inputs.router)
    app.include_router(formats.router)
    app.include_router(account.router)
    account.add_webhooks(app)
    app.include_router(health.router)
    app.include_router(web.router)
    add_head_routes(app)
    app.openapi = lambda: build_openapi(app)  # type: ignore[method-assign]
    # The guards (Host, Origin, nosniff, Cache-Control) wrap the whole stack, outside even
    # Starlette's ServerErrorMiddleware, so that a 500 gets their headers too; add_middleware
    # would put them inside it.
    build_stack = app.build_middleware_stack
    # Authentication (keys, signed links, the rate) inside them: a refused Host never costs
    # a key lookup.
    app.build_middleware_stack = lambda: RequestGuards(  # type: ignore[method-assign]
        Authentication(build_stack(), settings), settings
    )
    return app
