"""verify_webhook against real deliveries: the service's worker POSTs each job's event to a
receiver in the test, signed with the key's webhook secret; the client verifies it, refuses
it with another secret or a changed byte, and lists the deliveries and a redelivery."""

from __future__ import annotations

import http.server
import threading
from collections.abc import Iterator
from typing import Any

import pytest
from service_process import wait_for

from overture_client import (
    Client,
    WebhookVerificationError,
    verify_webhook,
    verify_webhook_event,
)

pytestmark = pytest.mark.e2e


class Receiver(http.server.ThreadingHTTPServer):
    def __init__(self) -> None:
        self.received: list[tuple[dict[str, str], bytes]] = []
        super().__init__(("127.0.0.1", 0), _Handler)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server_address[1]}/hooks/overture"


class _Handler(http.server.BaseHTTPRequestHandler):
    server: Receiver

    def do_POST(self) -> None:
        body = self.rfile.read(int(self.headers.get("content-length", "0")))
        self.server.received.append(({k: v for k, v in self.headers.items()}, body))
        self.send_response(204)
        self.end_headers()

    def log_message(self, *args: Any) -> None:
        pass


@pytest.fixture
def receiver() -> Iterator[Receiver]:
    server = Receiver()
    thread = threading.Thread(target=server.serve_forever, daemon=True)
    thread.start()
    yield server
    server.shutdown()
    server.server_close()


def test_deliveries_from_the_service_verify_with_the_keys_secret(
    auth_service: Any, new_key: Any, png: Any, receiver: Receiver
) -> None:
    key, secret = new_key("webhooks")
    _, other_secret = new_key("someone-else")
    with Client(auth_service.url, api_key=key) as client:
        spec = {"frames": 2, "hold": 0, "format": "gif", "webhook_url": receiver.url}
        job = client.submit(png(16, 16, 90), spec=spec).wait(timeout=60)
        wait_for(lambda: receiver.received, timeout=60, what="the webhook delivery")
        headers, body = receiver.received[0]

        event = verify_webhook_event(body, headers, secret)
        assert (event.type, event.data.id, event.data.status) == (
            "job.succeeded",
            job.id,
            "succeeded",
        )
        assert verify_webhook(body, headers, secret)["data"]["output"]["frames"] == 2
        with pytest.raises(WebhookVerificationError):
            verify_webhook(body, headers, other_secret)
        with pytest.raises(WebhookVerificationError):
            verify_webhook(body.replace(b"succeeded", b"failed", 1), headers, secret)

        def delivered() -> Any:
            found = job.webhooks()
            return found if found and found[0].state == "delivered" else None

        [delivery] = wait_for(delivered, timeout=30, what="the delivery to be recorded")
        assert delivery.id == headers["webhook-id"] and delivery.url == receiver.url
        assert [a.status_code for a in delivery.attempts] == [204]

        # A redelivery: the same webhook-id (receivers deduplicate on it), signed again.
        job.redeliver()
        wait_for(lambda: len(receiver.received) == 2, timeout=60, what="the redelivery")
        again_headers, again_body = receiver.received[1]
        assert again_headers["webhook-id"] == headers["webhook-id"]
        assert verify_webhook_event(again_body, again_headers, secret).data.id == job.id


def test_a_canceled_jobs_delivery_says_job_canceled(
    auth_service: Any, new_key: Any, png: Any, receiver: Receiver
) -> None:
    key, secret = new_key("webhooks-canceled")
    with Client(auth_service.url, api_key=key) as client:
        spec = {"frames": 1500, "hold": 0, "webhook_url": receiver.url}
        job = client.submit(png(160, 120, 91), spec=spec)
        client.cancel(job.id)
        wait_for(lambda: receiver.received, timeout=60, what="the webhook delivery")
    event = verify_webhook_event(receiver.received[0][1], receiver.received[0][0], secret)
    assert (event.type, event.data.status) == ("job.canceled", "canceled")
