"""The webhook sender of a worker host: Standard Webhooks 1.0 deliveries, at least once.

Every ``overture worker`` runs one :class:`WebhookSender` beside huey's consumer: a thread
that every :data:`POLL_SECONDS` claims the due rows of ``webhook_deliveries``
(:meth:`service.deliveries.DeliveryStore.claim_due`, a lease of :data:`LEASE_SECONDS`) and
hands them to a few sending threads. An attempt

- builds the body once (``{"type", "timestamp", "data": <the job's JSON>}``, kept in the row
  so that every attempt sends the same bytes under the same ``webhook-id``),
- checks the URL again (:mod:`service.ssrf`: DNS may have changed since the submit; refused
  now means failed for good),
- signs ``"{id}.{timestamp}.{body}"`` with HMAC-SHA256 under the key's ``whsec_`` secret (the
  service's, ``OVERTURE_WEBHOOK_SECRET``, for a job made with auth off): ``webhook-signature:
  v1,<base64>``,
- POSTs with a 10 s timeout and no redirects followed (a 3xx is a failure: following it
  could reach an address the guard refused),
- records the attempt: a 2xx delivers; anything else is retried after
  ``webhook_retry_seconds * 2**(n-1)`` with +-20 % jitter, until ``webhook_max_age_seconds``
  after the event (or after a redelivery), then the delivery is failed.

A host that dies mid-attempt leaves a leased row: its lease expires and any sender sends it
again (same id: receivers deduplicate on ``webhook-id``). Rows are in the job database, so
pending deliveries survive restarts of every process.

Why threads here, where the sweeper refuses them (:mod:`service.sweeper`): the consumer
forks its workers from its main thread, and a fork while another thread is inside SQLite can
leave the child waiting forever on one of SQLite's mutexes. Every database call of the sender
therefore runs under :data:`_ForkGuard.lock`, which ``os.register_at_fork`` takes before any
fork of the process: a fork never happens while a sender thread is in the database.
"""

from __future__ import annotations

import base64
import hashlib
import hmac
import json
import logging
import os
import queue
import random
import threading
import time
from collections.abc import Callable
from datetime import UTC, datetime
from typing import Any

import httpx

from service.deliveries import Delivery, DeliveryStore
from service.keys import SECRET_PREFIX, KeyStore, service_webhook_secret
from service.links import make_link_signer
from service.schemas import job_from_record
from service.settings import Settings
from service.ssrf import UnsafeUrl, check_url
from service.store import JobStore

logger = logging.getLogger("overture.webhooks")

POLL_SECONDS = 0.1  # one indexed read of the due deliveries: cheap, and the latency
TIMEOUT_SECONDS = 10.0
LEASE_SECONDS = 60.0
SENDERS = 4
JITTER = 0.2
USER_AGENT = "Overture-Webhooks/1.0"


class _ForkGuard:
    """The lock every database call of a sender holds, taken by ``fork`` (see the module)."""

    lock = threading.Lock()
    installed = False

    @classmethod
    def install(cls) -> None:
        if cls.installed:
            return
        cls.installed = True
        os.register_at_fork(
            before=lambda: cls.lock.acquire(),
            after_in_parent=lambda: cls.lock.release(),
            after_in_child=cls._renew,
        )

    @classmethod
    def _renew(cls) -> None:
        cls.lock = threading.Lock()


def sign(secret: str, message_id: str, timestamp: int, body: bytes) -> str:
    """The ``webhook-signature`` value: ``v1,`` + base64 HMAC-SHA256 of ``id.timestamp.body``
    under the secret's bytes (the base64 after ``whsec_``)."""
    key = base64.b64decode(secret.removeprefix(SECRET_PREFIX))
    signed = f"{message_id}.{timestamp}.".encode() + body
    digest = hmac.new(key, signed, hashlib.sha256).digest()
    return "v1," + base64.b64encode(digest).decode()


def retry_delay(
    settings: Settings, attempts: int, rng: Callable[[], float] = random.random
) -> float:
    """Seconds before the next try after ``attempts`` failed ones: doubling from
    ``webhook_retry_seconds``, +-20 % jitter so that many receivers' retries spread out."""
    base = settings.webhook_retry_seconds * 2 ** max(attempts - 1, 0)
    return base * (1 + JITTER * (2 * rng() - 1))


class WebhookSender:
    """Sends due deliveries from a thread, :data:`SENDERS` at a time (see the module)."""

    def __init__(
        self,
        settings: Settings,
        *,
        store: JobStore | None = None,
        poll_seconds: float = POLL_SECONDS,
        senders: int = SENDERS,
    ) -> None:
        self.settings = settings
        self.store = store or JobStore.from_url(settings.resolved_database_url)
        self.deliveries = DeliveryStore(self.store.engine)
        self.keys = KeyStore(self.store.engine)
        self.poll_seconds = poll_seconds
        self.senders = senders
        self._stop = threading.Event()
        self._busy = threading.Semaphore(senders)
        self._work: queue.SimpleQueue[Delivery] = queue.SimpleQueue()
        self._thread: threading.Thread | None = None
        self._signer: Any = None

    def start(self) -> None:
        _ForkGuard.install()
        # Daemon threads (not a ThreadPoolExecutor, whose threads the interpreter joins at
        # exit): an attempt in flight never holds up the shutdown bound.
        for index in range(self.senders):
            threading.Thread(
                target=self._send_loop, name=f"overture-webhook-{index}", daemon=True
            ).start()
        self._thread = threading.Thread(target=self._run, name="overture-webhooks", daemon=True)
        self._thread.start()

    def stop(self) -> None:
        """Stop claiming; attempts in flight are abandoned to their lease (sent again)."""
        self._stop.set()

    def _send_loop(self) -> None:
        while True:
            self._deliver_released(self._work.get())

    def _run(self) -> None:
        while not self._stop.is_set():
            try:
                claimed = self.claim()
            except Exception:
                logger.warning("webhook deliveries could not be read", exc_info=True)
                claimed = 0
            if not claimed:
                self._stop.wait(self.poll_seconds)

    def claim(self) -> int:
        """Claim as many due deliveries as there are free senders; how many."""
        free = 0
        while self._busy.acquire(blocking=False):
            free += 1
        if free == 0:
            self._stop.wait(self.poll_seconds)
            return 0
        try:
            with _ForkGuard.lock:
                due = self.deliveries.claim_due("", LEASE_SECONDS, free)
        except BaseException:
            for _ in range(free):
                self._busy.release()
            raise
        for _ in range(free - len(due)):
            self._busy.release()
        for delivery in due:
            self._work.put(delivery)
        return len(due)

    def _deliver_released(self, delivery: Delivery) -> None:
        try:
            self.deliver(delivery)
        except Exception:
            logger.exception("webhook delivery %s failed unexpectedly", delivery.id)
        finally:
            self._busy.release()

    # -- one attempt ------------------------------------------------------------------------

    def _body(self, delivery: Delivery) -> bytes | None:
        if delivery.payload is not None:
            return delivery.payload.encode()
        with _ForkGuard.lock:
            record = self.store.get(delivery.job_id)
            if record is None:
                return None
            if self._signer is None:
                self._signer = make_link_signer(self.settings, self.keys)
            now = time.time()
            job = json.loads(job_from_record(record, now, self._signer).model_dump_json())
            event_time = record.finished_at or now
            payload = json.dumps(
                {
                    "type": delivery.event_type,
                    "timestamp": datetime.fromtimestamp(event_time, UTC).isoformat(),
                    "data": job,
                },
                separators=(",", ":"),
            )
            self.deliveries.set_payload(delivery.id, payload)
            # Another sender may have written it first (an expired lease): send that one.
            stored = next(
                (d for d, _ in self.deliveries.of_job(delivery.job_id) if d.id == delivery.id),
                None,
            )
        text = stored.payload if stored is not None and stored.payload else payload
        return text.encode()

    def _secret(self, delivery: Delivery) -> str:
        if delivery.owner is None:
            return service_webhook_secret(self.settings)
        with _ForkGuard.lock:
            key = self.keys.get(delivery.owner)
        return key.webhook_secret if key is not None else service_webhook_secret(self.settings)

    def deliver(self, delivery: Delivery) -> int | None:
        """One attempt; returns the receiver's status code (None: no answer)."""
        started = time.monotonic()
        status: int | None = None
        error: str | None = None
        final = False
        try:
            body = self._body(delivery)
            if body is None:
                error, final = "the job was deleted", True
            else:
                check_url(delivery.url, allow_private=self.settings.webhook_allow_private)
                status = self._post(delivery, body)
                if not 200 <= status < 300:
                    error = f"the receiver answered {status}"
        except UnsafeUrl as exc:
            error, final = f"refused: {exc.reason}", True
        except httpx.TimeoutException:
            error = f"no answer within {TIMEOUT_SECONDS:g} s"
        except httpx.HTTPError as exc:
            error = f"could not connect: {type(exc).__name__}"
        duration = time.monotonic() - started
        ok = status is not None and 200 <= status < 300
        next_attempt: float | None = None
        if not ok and not final:
            give_up = delivery.give_up_at or (
                delivery.created_at + self.settings.webhook_max_age_seconds
            )
            candidate = time.time() + retry_delay(self.settings, delivery.attempts + 1)
            next_attempt = candidate if candidate <= give_up else None
        with _ForkGuard.lock:
            self.deliveries.record_attempt(
                delivery,
                status_code=status,
                error=error,
                duration=duration,
                next_attempt_at=next_attempt,
            )
        if ok:
            logger.info("webhook %s of job %s delivered", delivery.id, delivery.job_id)
        else:
            logger.info(
                "webhook %s of job %s: %s (%s)",
                delivery.id,
                delivery.job_id,
                error,
                "retrying" if next_attempt is not None else "giving up",
            )
        return status

    def _post(self, delivery: Delivery, body: bytes) -> int:
        timestamp = int(time.time())
        headers = {
            "content-type": "application/json",
            "user-agent": USER_AGENT,
            "webhook-id": delivery.id,
            "webhook-timestamp": str(timestamp),
            "webhook-signature": sign(self._secret(delivery), delivery.id, timestamp, body),
        }
        response = httpx.post(
            delivery.url,
            content=body,
            headers=headers,
            timeout=TIMEOUT_SECONDS,
            follow_redirects=False,
        )
        return response.status_code

    def close(self) -> None:
        self.stop()
        self.store.close()
