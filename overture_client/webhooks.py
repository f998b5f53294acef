"""Verifying the service's webhook deliveries, as Standard Webhooks 1.0 signs them.

A delivery carries ``webhook-id``, ``webhook-timestamp`` (Unix seconds) and
``webhook-signature`` (space-separated ``v1,<base64>`` entries, several while a secret is
being rotated); each signature is ``base64(HMAC-SHA256(key, f"{id}.{timestamp}.{body}"))``
with ``key`` the base64 after ``whsec_`` of the secret. The body must be the bytes exactly as
received (a re-serialised JSON would not verify).
"""

from __future__ import annotations

import base64
import binascii
import hashlib
import hmac
import json
import time
from collections.abc import Mapping
from typing import Any

from overture_client.errors import WebhookVerificationError
from overture_client.models import WebhookEvent

SECRET_PREFIX = "whsec_"
#: How far a delivery's timestamp may be from now, either way (a replay guard).
TOLERANCE_SECONDS = 5 * 60


def webhook_key(secret: str | bytes) -> bytes:
    """The HMAC key of a ``whsec_<base64>`` secret (the prefix is optional; raw bytes are
    taken as the key itself)."""
    if isinstance(secret, bytes):
        key = secret
    else:
        text = secret.removeprefix(SECRET_PREFIX)
        try:
            key = base64.b64decode(text + "=" * (-len(text) % 4), validate=True)
        except (binascii.Error, ValueError):
            raise ValueError("a webhook secret is whsec_ followed by base64") from None
    if not key:
        raise ValueError("the webhook secret is empty")
    return key


def sign_webhook(msg_id: str, timestamp: int, body: bytes, secret: str | bytes) -> str:
    """The ``v1,<base64>`` signature of a delivery (what the service sends)."""
    content = f"{msg_id}.{timestamp}.".encode() + body
    digest = hmac.new(webhook_key(secret), content, hashlib.sha256).digest()
    return "v1," + base64.b64encode(digest).decode()


def verify_webhook(
    body: bytes | str,
    headers: Mapping[str, str],
    secret: str | bytes,
    *,
    tolerance: float = TOLERANCE_SECONDS,
    now: float | None = None,
) -> Any:
    """Check a delivery's signature and timestamp; return its parsed JSON body.

    ``headers`` may be any mapping (names compared case-insensitively). Raises
    :class:`WebhookVerificationError` when a header is missing, the timestamp is more than
    ``tolerance`` seconds from ``now`` (default: the clock), or no ``v1`` signature matches;
    signatures are compared in constant time.
    """
    raw = body.encode() if isinstance(body, str) else bytes(body)
    lowered = {name.lower(): value for name, value in headers.items()}
    msg_id = lowered.get("webhook-id")
    stamp = lowered.get("webhook-timestamp")
    signatures = lowered.get("webhook-signature")
    if not (msg_id and stamp and signatures):
        raise WebhookVerificationError(
            "missing webhook-id, webhook-timestamp or webhook-signature header"
        )
    try:
        timestamp = int(stamp)
    except ValueError:
        raise WebhookVerificationError(f"webhook-timestamp {stamp!r} is not Unix seconds") from None
    current = time.time() if now is None else now
    if abs(current - timestamp) > tolerance:
        raise WebhookVerificationError(
            f"webhook-timestamp {timestamp} is more than {tolerance:g} s from now"
        )
    expected = sign_webhook(msg_id, timestamp, raw, secret).encode()
    matched = False
    for entry in signatures.split():
        # Every entry is compared (no early exit), so the time taken says nothing of which.
        matched |= hmac.compare_digest(entry.encode(), expected)
    if not matched:
        raise WebhookVerificationError("no webhook-signature matches the secret")
    try:
        return json.loads(raw)
    except ValueError:
        raise WebhookVerificationError("the verified body is not JSON") from None


def verify_webhook_event(
    body: bytes | str,
    headers: Mapping[str, str],
    secret: str | bytes,
    *,
    tolerance: float = TOLERANCE_SECONDS,
    now: float | None = None,
) -> WebhookEvent:
    """:func:`verify_webhook`, the body read as the service's :class:`WebhookEvent` (its
    ``data`` the job, as ``GET /v1/jobs/{id}`` answers it)."""
    return WebhookEvent.model_validate(
        verify_webhook(body, headers, secret, tolerance=tolerance, now=now)
    )
