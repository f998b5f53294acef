"""Signed download links: a path that works without an Authorization header until it expires.

``?expires=<unix seconds>&signature=<base64url HMAC-SHA256>`` over ``job id``, the link's
``scope`` (``events``, ``video``, ``poster``, ``sprite``, ``vtt``, ``thumbnails``: a
thumbnails link is a template whose ``{k}`` any index may fill; ``inputs``: the uploaded
images, a template whose ``{role}`` any input's role may fill) and ``expires``, keyed by
the service's secret (``OVERTURE_URL_SIGNING_SECRET``, else generated once into the job
database, so that every API process checks what any other signed). A check compares with
:func:`hmac.compare_digest`.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import math
import re
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from service.keys import KeyStore
    from service.settings import Settings

# The name of the links' HMAC key in the job database's service_secrets.
LINK_SECRET_NAME = "url-signing"

# The paths a link may open, by scope (the job id first).
_SCOPED_PATH = re.compile(
    r"/v1/jobs/(?P<job>[0-9a-f]{32})/"
    r"(?P<what>events|video|poster|sprite\.jpg|thumbnails\.vtt|thumbnails/[^/]+|inputs/[^/]+)"
)
_SCOPES = {
    "events": "events",
    "video": "video",
    "poster": "poster",
    "sprite.jpg": "sprite",
    "thumbnails.vtt": "vtt",
}
LINK_SUFFIXES = {
    "events": "events",
    "video": "video",
    "poster": "poster",
    "sprite": "sprite.jpg",
    "vtt": "thumbnails.vtt",
    "thumbnails": "thumbnails/{k}",
    "inputs": "inputs/{role}",
}


def scope_of(path: str) -> tuple[str, str] | None:
    """``(job id, scope)`` of a path a signed link may open, else None."""
    match = _SCOPED_PATH.fullmatch(path)
    if match is None:
        return None
    what = match["what"]
    if what.startswith("inputs/"):
        return match["job"], "inputs"
    return match["job"], _SCOPES.get(what, "thumbnails")


@dataclass(frozen=True)
class LinkSigner:
    """Signs and checks links with one secret."""

    secret: bytes
    seconds: float

    def signature(self, job_id: str, scope: str, expires: int) -> str:
        message = f"{job_id}:{scope}:{expires}".encode()
        digest = hmac.new(self.secret, message, hashlib.sha256).digest()
        return base64.urlsafe_b64encode(digest).decode().rstrip("=")

    def expiry(self, now: float) -> int:
        """``now + seconds``, rounded up to a whole minute when the links last ten minutes or
        more: a job's links then stay the same for a minute (two reads of a job agree, and
        a browser's cache keeps a thumbnail), valid for at most a minute longer."""
        step = 60 if self.seconds >= 600 else 1
        return math.ceil((now + self.seconds) / step) * step

    def link(self, job_id: str, scope: str, expires: int) -> str:
        path = f"/v1/jobs/{job_id}/{LINK_SUFFIXES[scope]}"
        return f"{path}?expires={expires}&signature={self.signature(job_id, scope, expires)}"

    def check(
        self, job_id: str, scope: str, expires: str, signature: str, now: float
    ) -> str | None:
        """None when the link is good, else why not (``tampered`` or ``expired``)."""
        if not (expires.isascii() and expires.isdigit()) or len(expires) > 12:
            return "tampered"
        wanted = self.signature(job_id, scope, int(expires))
        if not hmac.compare_digest(wanted.encode(), signature.encode("utf-8", "replace")):
            return "tampered"
        if int(expires) <= now:
            return "expired"
        return None


def make_link_signer(settings: Settings, keys: KeyStore) -> LinkSigner:
    """The signer of download links: the configured secret, else the database's (the same
    for every API process and worker host)."""
    secret = settings.url_signing_secret or keys.secret(LINK_SECRET_NAME)
    return LinkSigner(secret.encode(), settings.signed_url_seconds)
