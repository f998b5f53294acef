"""Webhooks (Standard Webhooks 1.0) from the real service: a receiver on loopback that
answers 500 twice then 200 gets three deliveries, each signed as the ``standardwebhooks``
package (an independent implementation) verifies, under one webhook-id; a pending delivery is
delivered after the whole service restarts; URLs on private addresses are refused at submit
and again at delivery; a redirect is not followed."""

from __future__ import annotations

import json
import subprocess
import time

import pytest
from api_helpers import assert_problem, image_bytes, submit
from service_process import OVERTURE, REPO, wait_for
from standardwebhooks.webhooks import Webhook
from webhook_receiver import webhook_receiver

from service.keys import KeyStore
from service.settings import Settings
from service.store import JobStore
from service.webhooks import WebhookSender

SMALL = {"frames": 3, "hold": 1, "fps": 12, "format": "gif", "thumbnail_width": 16}
WEBHOOK_ENV = {"OVERTURE_WEBHOOK_ALLOW_PRIVATE": "true", "OVERTURE_WEBHOOK_RETRY_SECONDS": "0.2"}


def service_secret(service) -> str:
    """``overture keys webhook-secret`` on the service's data folder."""
    result = subprocess.run(
        [*OVERTURE, "keys", "webhook-secret"],
        env=service.env,
        cwd=REPO,
        capture_output=True,
        timeout=60,
        check=True,
    )
    return result.stdout.decode().strip()


def verify(secret: str, receipt) -> dict:
    """The payload, after the independent verifier accepted the signature."""
    return Webhook(secret).verify(receipt.body, receipt.headers)


def test_three_deliveries_after_two_500s_each_signed_under_one_id(start_service) -> None:
    with webhook_receiver(500, 500, 200) as receiver:
        service = start_service(**WEBHOOK_ENV)
        secret = service_secret(service)
        job = service.submit(image_bytes(24, 16), {**SMALL, "webhook_url": receiver.url})
        assert job["spec"]["webhook_url"] == receiver.url
        receipts = wait_for(
            lambda: len(got := receiver.got()) >= 3 and got, timeout=60, what="3 deliveries"
        )
        assert [r.status for r in receipts] == [500, 500, 200]
        assert len({r.headers["webhook-id"] for r in receipts}) == 1
        assert receipts[0].headers["webhook-id"].startswith("msg_")
        payloads = [verify(secret, r) for r in receipts]
        assert all(p == payloads[0] for p in payloads)  # the same body every time
        event = payloads[0]
        assert event["type"] == "job.succeeded"
        assert event["data"]["id"] == job["id"] and event["data"]["status"] == "succeeded"
        assert event["data"]["output"]["format"] == "gif"
        assert event["data"]["signed_links"]["video"].startswith(f"/v1/jobs/{job['id']}/video?")
        # A tampered body is refused by the verifier: the signature covers it.
        with pytest.raises(Exception, match="(?i)signature"):
            Webhook(secret).verify(receipts[2].body.replace(b"gif", b"mp4"), receipts[2].headers)
        # The delivery is recorded once the receiver's 200 is read, a moment after it is sent.
        listed = wait_for(
            lambda: (
                (items := service.client.get(f"/v1/jobs/{job['id']}/webhooks").json()["items"])
                and items[0]["state"] == "delivered"
                and items
            ),
            timeout=10,
            what="the delivery recorded as delivered",
        )
        assert len(listed) == 1
        assert listed[0]["id"] == receipts[0].headers["webhook-id"]
        assert [a["status_code"] for a in listed[0]["attempts"]] == [500, 500, 200]
        assert listed[0]["attempts"][0]["error"] == "the receiver answered 500"
        redelivered = service.client.post(f"/v1/jobs/{job['id']}/webhooks/redeliver")
        assert redelivered.status_code == 202
        fourth = wait_for(lambda: len(got := receiver.got()) >= 4 and got[3], timeout=30)
        assert fourth.headers["webhook-id"] == receipts[0].headers["webhook-id"]
        assert verify(secret, fourth) == event


def test_a_pending_delivery_is_sent_after_the_whole_service_restarts(start_service) -> None:
    with webhook_receiver(503) as receiver:
        # Retries far apart: the delivery is surely pending while the service is down.
        service = start_service(
            OVERTURE_WEBHOOK_ALLOW_PRIVATE="true", OVERTURE_WEBHOOK_RETRY_SECONDS="3"
        )
        job = service.submit(image_bytes(24, 16), {**SMALL, "webhook_url": receiver.url})
        wait_for(lambda: receiver.got(), timeout=60, what="the first delivery")
        assert service.stop() == 0
        receiver.statuses[:] = [200]
        service.start()
        receipts = wait_for(
            lambda: [r for r in receiver.got() if r.status == 200], timeout=60, what="a 200"
        )
        first = receiver.got()[0]
        assert receipts[0].headers["webhook-id"] == first.headers["webhook-id"]
        event = verify(service_secret(service), receipts[0])
        assert event["data"]["id"] == job["id"]
        listed = service.client.get(f"/v1/jobs/{job['id']}/webhooks").json()["items"]
        assert listed[0]["state"] == "delivered"
        assert [a["status_code"] for a in listed[0]["attempts"]][-1] == 200


REFUSED_URLS = (
    "http://127.0.0.1:9/hook",
    "http://localhost/hook",
    "http://10.1.2.3/hook",
    "http://192.168.0.10/hook",
    "http://169.254.169.254/latest/meta-data",
    "http://[::1]/hook",
    "http://[::ffff:127.0.0.1]/hook",
    "http://224.0.0.1/hook",
    "http://0.0.0.0/hook",
    "http://100.64.0.1/hook",
    "ftp://example.com/hook",
    "file:///etc/passwd",
    "http://user:pw@example.com/hook",
)


def test_a_private_or_odd_webhook_url_is_refused_at_submit(client) -> None:
    for url in REFUSED_URLS:
        body = assert_problem(submit(client, {"webhook_url": url}), 422, "validation-error")
        assert body["field"] == "webhook_url", url
    assert client.get("/v1/jobs").json()["items"] == []  # nothing was stored


def _delivery_of(settings: Settings, url: str, store: JobStore):
    """A failed job with ``url`` as its webhook, as the worker leaves it (no API)."""
    job, _ = store.create({}, {}, frames_total=1, max_attempts=1, webhook_url=url)
    worker = "w"
    assert store.claim(job.id, worker, 30)
    assert store.fail(job.id, worker, {"type": "render-failed", "detail": "a test"})
    sender = WebhookSender(settings, store=store)
    (delivery,) = sender.deliveries.claim_due("", 30, 10)
    return sender, job, delivery


def test_delivery_checks_the_address_again(settings: Settings, store: JobStore) -> None:
    # Submitted when it resolved elsewhere (or before the guard): refused when it is sent.
    with webhook_receiver(200) as receiver:
        sender, job, delivery = _delivery_of(settings, receiver.url, store)
        assert sender.deliver(delivery) is None
        assert receiver.got() == []
    ((stored, attempts),) = sender.deliveries.of_job(job.id)
    assert stored.state == "failed"  # refused for good: DNS said private
    assert attempts[0].error.startswith("refused: ")


def test_a_redirect_is_not_followed(settings: Settings, store: JobStore) -> None:
    allowed = settings.model_copy(update={"webhook_allow_private": True})
    with webhook_receiver(302) as receiver:
        sender, job, delivery = _delivery_of(allowed, receiver.url, store)
        assert sender.deliver(delivery) == 302
        assert len(receiver.got()) == 1  # not the /moved it pointed to
    ((stored, attempts),) = sender.deliveries.of_job(job.id)
    assert stored.state == "pending" and stored.next_attempt_at > time.time()
    assert attempts[0].status_code == 302


def test_a_keys_job_is_signed_with_that_keys_secret(settings: Settings, store: JobStore) -> None:
    allowed = settings.model_copy(update={"webhook_allow_private": True})
    made = KeyStore(store.engine).create("pipeline")
    with webhook_receiver(200) as receiver:
        job, _ = store.create(
            {}, {}, frames_total=1, max_attempts=1, webhook_url=receiver.url, owner=made.record.id
        )
        assert store.cancel(job.id)
        sender = WebhookSender(allowed, store=store)
        (delivery,) = sender.deliveries.claim_due("", 30, 10)
        assert sender.deliver(delivery) == 200
        (receipt,) = receiver.got()
    event = Webhook(made.record.webhook_secret).verify(receipt.body, receipt.headers)
    assert event["type"] == "job.canceled" and event["data"]["id"] == job.id
    assert json.loads(receipt.body)["data"]["status"] == "canceled"
