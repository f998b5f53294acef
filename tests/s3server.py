"""A real S3 API server for the tests: moto's server mode in a process of its own, on a free
loopback port, started once per test session; each test gets a fresh bucket.

Loaded as a pytest plugin (``pytest_plugins`` in tests/conftest.py), so every folder has
the fixtures by name:

``s3_server``
    The :class:`S3Server` (``.endpoint``, ``.env``: the variables a process needs to reach
    it, ``.client()``: a boto3 client on it). A server that does not start is an error, never
    a skip: moto is a test dependency, so a missing one is a broken set-up.
``s3_bucket``
    A new, empty bucket's name (removed with its objects at teardown).
``s3_env``
    ``OVERTURE_*`` and ``AWS_*`` variables of a deployment on that bucket:
    ``OVERTURE_STORAGE_URL=s3://<bucket>/jobs`` and the endpoint.
"""

from __future__ import annotations

import contextlib
import subprocess
import sys
import uuid
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
from waiting import free_port, wait_for

# moto accepts any credentials; these keep boto3 away from the machine's own.
AWS_ENV = {
    "AWS_ACCESS_KEY_ID": "overture-test",
    "AWS_SECRET_ACCESS_KEY": "overture-test-secret",
    "AWS_DEFAULT_REGION": "us-east-1",
    "AWS_EC2_METADATA_DISABLED": "true",
}
AWS_NAMES = (
    *AWS_ENV,
    "AWS_SESSION_TOKEN",
    "AWS_PROFILE",
    "AWS_REGION",
    "AWS_CONFIG_FILE",
    "AWS_SHARED_CREDENTIALS_FILE",
)


@dataclass
class S3Server:
    endpoint: str
    popen: subprocess.Popen[bytes]
    log: Path

    @property
    def env(self) -> dict[str, str]:
        return {**AWS_ENV, "OVERTURE_S3_ENDPOINT_URL": self.endpoint}

    def client(self) -> Any:
        import boto3

        return boto3.client(
            "s3",
            endpoint_url=self.endpoint,
            aws_access_key_id=AWS_ENV["AWS_ACCESS_KEY_ID"],
            aws_secret_access_key=AWS_ENV["AWS_SECRET_ACCESS_KEY"],
            region_name=AWS_ENV["AWS_DEFAULT_REGION"],
        )


def start_s3_server(log: Path) -> S3Server:
    """``python -m moto.server`` on a free loopback port, answering (polled, no sleep)."""
    import httpx

    port = free_port()
    handle = log.open("ab")
    popen = subprocess.Popen(
        [sys.executable, "-m", "moto.server", "--host", "127.0.0.1", "--port", str(port)],
        stdin=subprocess.DEVNULL,
        stdout=handle,
        stderr=subprocess.STDOUT,
        start_new_session=True,
    )
    handle.close()
    server = S3Server(f"http://127.0.0.1:{port}", popen, log)

    def answering() -> bool:
        if popen.poll() is not None:
            raise AssertionError(f"moto's server exited:\n{log.read_text(errors='replace')}")
        return httpx.get(f"{server.endpoint}/moto-api/", timeout=2).status_code < 500

    try:
        wait_for(
            answering,
            timeout=60,
            interval=0.1,
            what="moto's S3 server to answer",
            retry_on=(httpx.HTTPError,),
        )
    except BaseException:
        stop_s3_server(server)
        raise
    return server


def stop_s3_server(server: S3Server) -> None:
    if server.popen.poll() is None:
        server.popen.terminate()
        try:
            server.popen.wait(timeout=10)
        except subprocess.TimeoutExpired:
            server.popen.kill()
            server.popen.wait(timeout=10)


@pytest.fixture(scope="session")
def s3_server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[S3Server]:
    server = start_s3_server(tmp_path_factory.mktemp("moto") / "moto.log")
    yield server
    stop_s3_server(server)


@pytest.fixture
def s3_bucket(s3_server: S3Server, monkeypatch: pytest.MonkeyPatch) -> Iterator[str]:
    """A fresh bucket; this process's boto3 sees moto's credentials while the test runs."""
    for name in AWS_NAMES:
        monkeypatch.delenv(name, raising=False)
    for name, value in AWS_ENV.items():
        monkeypatch.setenv(name, value)
    name = f"overture-{uuid.uuid4().hex[:16]}"
    client = s3_server.client()
    client.create_bucket(Bucket=name)
    # The page fetches the WebVTT through a redirect: a cross-origin read that needs CORS
    # (what MinIO allows by default and AWS needs configured, see README).
    client.put_bucket_cors(
        Bucket=name,
        CORSConfiguration={
            "CORSRules": [{"AllowedMethods": ["GET", "HEAD"], "AllowedOrigins": ["*"]}]
        },
    )
    yield name
    with contextlib.suppress(Exception):
        for page in client.get_paginator("list_objects_v2").paginate(Bucket=name):
            keys = [{"Key": item["Key"]} for item in page.get("Contents", [])]
            if keys:
                client.delete_objects(Bucket=name, Delete={"Objects": keys})
        client.delete_bucket(Bucket=name)
    client.close()


@pytest.fixture
def s3_env(s3_server: S3Server, s3_bucket: str) -> dict[str, str]:
    return {**s3_server.env, "OVERTURE_STORAGE_URL": f"s3://{s3_bucket}/jobs"}


def without_aws(env: dict[str, str]) -> dict[str, str]:
    """``env`` without the machine's AWS variables (a process started for a test)."""
    return {k: v for k, v in env.items() if k not in AWS_NAMES}
