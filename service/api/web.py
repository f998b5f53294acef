"""The browser front end: ``GET /`` and the static files under ``/static/``.

The page is plain HTML, CSS and JavaScript modules from ``service/static/`` with no build step
and nothing fetched from another host, so it works on a machine with no internet. Everything is
served by routes of :data:`router` (no ``Mount``), so ``app.include_router(web.router)`` is all
an application needs. The routes stay out of the OpenAPI schema: they are not part of the API.
"""

from __future__ import annotations

import functools
from pathlib import Path

from fastapi import APIRouter, HTTPException, Request
from fastapi.responses import FileResponse, Response

from service.api.http_headers import not_modified

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"

# Set here rather than guessed from the system's mime.types, which differs between machines and
# may not know .js as JavaScript (a module script with another type is refused by the browser).
_MEDIA_TYPES = {
    ".html": "text/html; charset=utf-8",
    ".css": "text/css; charset=utf-8",
    ".js": "text/javascript; charset=utf-8",
    ".svg": "image/svg+xml",
    ".png": "image/png",
    ".ico": "image/x-icon",
}


def content_security_policy(storage_origin: str | None = None) -> str:
    """The page's CSP: it may talk to its own origin only (blob: is for the previews of the
    chosen files), and to ``storage_origin`` when the outputs are redirected there (presigned
    URLs of a bucket: the video, thumbnails and sprite it shows, the WebVTT it fetches)."""
    extra = f" {storage_origin}" if storage_origin else ""
    return (
        f"default-src 'self'; img-src 'self' blob: data:{extra}; media-src 'self' blob:{extra}; "
        f"style-src 'self'; script-src 'self'; connect-src 'self'{extra}; object-src 'none'; "
        "base-uri 'none'; form-action 'self'; frame-ancestors 'none'"
    )


def _storage_origin(request: Request) -> str | None:
    """The origin of the storage's presigned URLs, when the downloads redirect there."""
    settings = request.app.state.settings
    storage = getattr(request.app.state, "storage", None)
    if storage is None or settings.s3_proxy:
        return None
    origin: str | None = storage.public_origin
    return origin


router = APIRouter(include_in_schema=False)


def _static_response(request: Request, path: Path) -> Response:
    # no-cache still lets the browser reuse a file, after an ETag check, so a new release of the
    # page is never mixed with cached modules of the old one.
    stat = path.stat()
    response = FileResponse(
        path,
        media_type=_MEDIA_TYPES.get(path.suffix, "application/octet-stream"),
        headers={"Cache-Control": "no-cache", "X-Content-Type-Options": "nosniff"},
        stat_result=stat,
    )
    return not_modified(request, response, stat.st_mtime) or response


@router.api_route("/", methods=["GET", "HEAD"])
def index(request: Request) -> Response:
    """The single page of the front end."""
    response = _static_response(request, STATIC_DIR / "index.html")
    response.headers["Content-Security-Policy"] = content_security_policy(_storage_origin(request))
    return response


@functools.cache
def static_files() -> dict[str, Path]:
    """Every file of the front end by its path under ``/static/`` (read once per process).

    A request is looked up in this table, so a client's path never reaches the file system:
    ``..``, NUL bytes, encoded slashes and over-long names are simply not in it (404)."""
    return {
        path.relative_to(STATIC_DIR).as_posix(): path
        for path in sorted(STATIC_DIR.rglob("*"))
        if path.is_file() and not path.name.startswith(".")
    }


@router.api_route("/static/{path:path}", methods=["GET", "HEAD"])
def static_file(request: Request, path: str) -> Response:
    """A file of the front end; 404 for anything outside ``service/static/``."""
    candidate = static_files().get(path)
    # Starlette's route pattern ends in "$", which also matches before a final newline: the
    # path parameter of "/static/app.js\n" is "app.js". Only the exact path names the file.
    if candidate is None or request.scope["path"] != f"/static/{path}":
        # The application's one error handler turns this into problem+json; !r keeps control
        # characters of the path out of the answer's text.
        raise HTTPException(status_code=404, detail=f"no static file {path[:200]!r}")
    return _static_response(request, candidate)
