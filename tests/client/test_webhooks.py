"""verify_webhook against the reference implementation of Standard Webhooks (the
``standardwebhooks`` package): what it signs verifies, what is tampered with, stale or signed
with another secret does not, and what the client signs the reference verifies."""

from __future__ import annotations

import base64
import json
import time
from datetime import UTC, datetime

import pytest
from standardwebhooks import Webhook

from overture_client import WebhookVerificationError, sign_webhook, verify_webhook

SECRET = "whsec_" + base64.b64encode(b"a secret of 24 bytes....").decode()
OTHER = "whsec_" + base64.b64encode(b"another secret, 24 bytes").decode()
BODY = json.dumps({"type": "job.succeeded", "timestamp": "2026-12-16T08:00:00Z",
                   "data": {"id": "ab" * 16, "status": "succeeded"}}).encode()  # fmt: skip


def delivery(secret: str = SECRET, body: bytes = BODY, at: float | None = None) -> dict[str, str]:
    """The headers the reference signer puts on a delivery."""
    stamp = datetime.fromtimestamp(time.time() if at is None else at, UTC)
    signature = Webhook(secret).sign("msg_2b1Fz", stamp, body.decode())
    return {
        "webhook-id": "msg_2b1Fz",
        "webhook-timestamp": str(int(stamp.timestamp())),
        "webhook-signature": signature,
    }


def test_a_delivery_signed_by_the_reference_verifies_and_its_body_is_returned() -> None:
    assert verify_webhook(BODY, delivery(), SECRET)["type"] == "job.succeeded"
    # Header names in any case, as frameworks hand them over; the body as str too.
    headers = {k.title(): v for k, v in delivery().items()}
    assert verify_webhook(BODY.decode(), headers, SECRET)["data"]["status"] == "succeeded"


def test_a_tampered_body_another_secret_or_a_forged_signature_is_refused() -> None:
    headers = delivery()
    with pytest.raises(WebhookVerificationError, match="no webhook-signature matches"):
        verify_webhook(BODY.replace(b"succeeded", b"failed"), headers, SECRET)
    with pytest.raises(WebhookVerificationError, match="no webhook-signature matches"):
        verify_webhook(BODY, headers, OTHER)
    forged = {**headers, "webhook-signature": "v1," + base64.b64encode(b"x" * 32).decode()}
    with pytest.raises(WebhookVerificationError):
        verify_webhook(BODY, forged, SECRET)
    # The id and the timestamp are signed too.
    with pytest.raises(WebhookVerificationError):
        verify_webhook(BODY, {**headers, "webhook-id": "msg_other"}, SECRET)


def test_the_timestamp_must_be_within_five_minutes_either_way() -> None:
    now = time.time()
    assert verify_webhook(BODY, delivery(at=now - 290), SECRET, now=now)
    with pytest.raises(WebhookVerificationError, match="from now"):
        verify_webhook(BODY, delivery(at=now - 310), SECRET, now=now)
    with pytest.raises(WebhookVerificationError, match="from now"):
        verify_webhook(BODY, delivery(at=now + 310), SECRET, now=now)


def test_one_valid_signature_among_several_verifies_as_during_a_rotation() -> None:
    headers = delivery()
    old = delivery(OTHER)["webhook-signature"]
    rotated = {**headers, "webhook-signature": f"{old} {headers['webhook-signature']}"}
    assert verify_webhook(BODY, rotated, SECRET)
    assert verify_webhook(BODY, rotated, OTHER)


def test_missing_headers_and_a_bad_secret_are_clear_errors() -> None:
    headers = delivery()
    for name in headers:
        partial = {k: v for k, v in headers.items() if k != name}
        with pytest.raises(WebhookVerificationError, match="missing"):
            verify_webhook(BODY, partial, SECRET)
    with pytest.raises(WebhookVerificationError, match="Unix seconds"):
        verify_webhook(BODY, {**headers, "webhook-timestamp": "yesterday"}, SECRET)
    with pytest.raises(ValueError, match="base64"):
        verify_webhook(BODY, headers, "whsec_not*base64")


def test_what_the_client_signs_the_reference_verifies() -> None:
    stamp = int(time.time())
    signature = sign_webhook("msg_1", stamp, BODY, SECRET)
    headers = {
        "webhook-id": "msg_1",
        "webhook-timestamp": str(stamp),
        "webhook-signature": signature,
    }
    assert Webhook(SECRET).verify(BODY, headers)["type"] == "job.succeeded"
