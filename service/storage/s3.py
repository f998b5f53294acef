"""Objects in an S3-compatible bucket (AWS S3, MinIO, Cloudflare R2, Google Cloud Storage's
S3 API) through boto3.

Why boto3 (over obstore): it is AWS's own SDK, maintained with the service; its transfer
manager (s3transfer) uploads a file in parts read one at a time from disk (a multipart upload
above :data:`MULTIPART_BYTES`, so memory stays a few parts whatever the size) and downloads
into a temporary file renamed into place; it presigns GET and HEAD with the answer's
Content-Type and Content-Disposition; and it reads credentials the standard way
(``AWS_ACCESS_KEY_ID`` / ``AWS_SECRET_ACCESS_KEY`` / ``AWS_SESSION_TOKEN``, ``AWS_PROFILE``,
``~/.aws/credentials``, instance and pod roles) and the region (``AWS_REGION`` /
``AWS_DEFAULT_REGION``). Every call below is blocking: the API runs them in its thread pool.
"""

from __future__ import annotations

import contextlib
import urllib.parse
from collections.abc import Iterator
from pathlib import Path
from typing import TYPE_CHECKING, Any

import boto3
from boto3.s3.transfer import TransferConfig
from botocore.config import Config
from botocore.exceptions import BotoCoreError, ClientError

from service.storage.base import (
    CHUNK_BYTES,
    ObjectMissing,
    Storage,
    StorageUnavailable,
    StoredObject,
)

if TYPE_CHECKING:
    from mypy_boto3_s3 import S3Client
    from mypy_boto3_s3.type_defs import ObjectIdentifierTypeDef

# Uploads over this size go in parts of this size (S3's minimum part is 5 MiB; 10,000 parts
# of 8 MiB is 78 GiB, far over any upload or output here). s3transfer reads each part from
# the file as it sends it, at most MAX_CONCURRENCY at a time.
MULTIPART_BYTES = 8 * 1024 * 1024
MAX_CONCURRENCY = 4
# SigV4 presigned URLs live at most 7 days.
MAX_PRESIGN_SECONDS = 7 * 24 * 3600
_MISSING = {"404", "NoSuchKey", "NotFound"}


def split_s3_url(url: str) -> tuple[str, str]:
    """``s3://bucket/some/prefix`` -> ``("bucket", "some/prefix")`` (no slashes around)."""
    parts = urllib.parse.urlsplit(url)
    if parts.scheme != "s3" or not parts.netloc:
        raise ValueError(f"not an s3://bucket/prefix URL: {url!r}")
    return parts.netloc, parts.path.strip("/")


def _origin(url: str) -> str:
    parts = urllib.parse.urlsplit(url)
    return f"{parts.scheme}://{parts.netloc}"


def _missing(exc: ClientError) -> bool:
    return str(exc.response.get("Error", {}).get("Code")) in _MISSING


@contextlib.contextmanager
def _answers(key: str) -> Iterator[None]:
    """boto3's errors as the interface's: ObjectMissing for a missing key (a 404, or the
    transfer manager's ClientError for one), StorageUnavailable for the rest."""
    try:
        yield
    except ClientError as exc:
        if _missing(exc):
            raise ObjectMissing(key) from None
        raise StorageUnavailable(f"the storage refused {key!r}: {exc}") from exc
    except BotoCoreError as exc:
        raise StorageUnavailable(f"the storage cannot be reached: {exc}") from exc


class S3Storage(Storage):
    """Objects under ``prefix`` in ``bucket``. ``endpoint_url``: the S3 API the service talks
    to (None: AWS); ``public_endpoint_url``: the one presigned URLs name, for clients that
    reach the storage by another name (compose's ``minio:9000`` is ``localhost:9000``
    outside); default ``endpoint_url``."""

    remote = True

    def __init__(
        self,
        bucket: str,
        prefix: str = "",
        *,
        endpoint_url: str | None = None,
        public_endpoint_url: str | None = None,
    ) -> None:
        self.bucket = bucket
        self.prefix = prefix.strip("/")
        self.endpoint_url = endpoint_url
        self.public_endpoint_url = public_endpoint_url or endpoint_url
        self._public_origin: str | None = None
        session = boto3.session.Session()
        # Path-style addressing for an endpoint of our own (MinIO and moto have no DNS per
        # bucket); AWS picks virtual-hosted style itself.
        config = Config(
            signature_version="s3v4",
            s3={"addressing_style": "path" if endpoint_url else "auto"},
            retries={"max_attempts": 4, "mode": "standard"},
            max_pool_connections=32,
            connect_timeout=5,
            read_timeout=30,
        )
        self.client: S3Client = session.client("s3", endpoint_url=endpoint_url, config=config)
        self._signer: S3Client = (
            session.client("s3", endpoint_url=self.public_endpoint_url, config=config)
            if self.public_endpoint_url != endpoint_url
            else self.client
        )
        self.transfer = TransferConfig(
            multipart_threshold=MULTIPART_BYTES,
            multipart_chunksize=MULTIPART_BYTES,
            max_concurrency=MAX_CONCURRENCY,
            io_chunksize=CHUNK_BYTES,
        )

    @classmethod
    def from_url(
        cls, url: str, *, endpoint_url: str | None = None, public_endpoint_url: str | None = None
    ) -> S3Storage:
        bucket, prefix = split_s3_url(url)
        return cls(
            bucket, prefix, endpoint_url=endpoint_url, public_endpoint_url=public_endpoint_url
        )

    def object_key(self, key: str) -> str:
        return f"{self.prefix}/{key}" if self.prefix else key

    def put_file(
        self,
        key: str,
        path: Path,
        *,
        content_type: str,
        disposition: str | None = None,
        move: bool = False,
    ) -> None:
        extra: dict[str, Any] = {"ContentType": content_type}
        if disposition:
            extra["ContentDisposition"] = disposition
        with _answers(key):
            self.client.upload_file(
                str(path), self.bucket, self.object_key(key), ExtraArgs=extra, Config=self.transfer
            )
        if move:
            path.unlink(missing_ok=True)

    def fetch(self, key: str, destination: Path) -> Path:
        destination.parent.mkdir(parents=True, exist_ok=True)
        with _answers(key):
            self.client.download_file(
                self.bucket, self.object_key(key), str(destination), Config=self.transfer
            )
        return destination

    def stat(self, key: str) -> StoredObject:
        with _answers(key):
            head = self.client.head_object(Bucket=self.bucket, Key=self.object_key(key))
        return StoredObject(
            key,
            int(head["ContentLength"]),
            head["ETag"],
            head["LastModified"].timestamp(),
            head.get("ContentType"),
        )

    def read(self, key: str, start: int = 0, stop: int | None = None) -> Iterator[bytes]:
        if stop is not None and stop <= start:
            return
        params: dict[str, Any] = {"Bucket": self.bucket, "Key": self.object_key(key)}
        if start or stop is not None:
            params["Range"] = f"bytes={start}-{'' if stop is None else stop - 1}"
        with _answers(key):
            body = self.client.get_object(**params)["Body"]
            try:
                yield from body.iter_chunks(CHUNK_BYTES)
            finally:
                body.close()

    def keys(self, prefix: str) -> list[str]:
        strip = len(self.object_key(""))
        found: list[str] = []
        with _answers(prefix):
            pages = self.client.get_paginator("list_objects_v2").paginate(
                Bucket=self.bucket, Prefix=self.object_key(prefix)
            )
            for page in pages:
                found.extend(item["Key"][strip:] for item in page.get("Contents", []))
        return sorted(found)

    def delete_prefix(self, prefix: str) -> int:
        keys = self.keys(prefix)
        for first in range(0, len(keys), 1000):  # DeleteObjects takes 1000 keys a call
            batch: list[ObjectIdentifierTypeDef] = [
                {"Key": self.object_key(k)} for k in keys[first : first + 1000]
            ]
            with _answers(prefix):
                self.client.delete_objects(
                    Bucket=self.bucket, Delete={"Objects": batch, "Quiet": True}
                )
        return len(keys)

    def check(self) -> None:
        with _answers(self.bucket):
            self.client.head_bucket(Bucket=self.bucket)

    def presign(
        self,
        key: str,
        *,
        seconds: float,
        method: str = "GET",
        content_type: str | None = None,
        disposition: str | None = None,
    ) -> str:
        params: dict[str, Any] = {"Bucket": self.bucket, "Key": self.object_key(key)}
        if content_type:
            params["ResponseContentType"] = content_type
        if disposition:
            params["ResponseContentDisposition"] = disposition
        operation = "head_object" if method == "HEAD" else "get_object"
        return self._signer.generate_presigned_url(
            operation,
            Params=params,
            ExpiresIn=max(1, min(MAX_PRESIGN_SECONDS, int(seconds))),
            HttpMethod=method,
        )

    @property
    def public_origin(self) -> str:
        if self._public_origin is None:
            # AWS: the host boto3 signs for (virtual-hosted style, the bucket's region).
            url = self.public_endpoint_url or self.presign("origin-probe", seconds=60)
            self._public_origin = _origin(url)
        return self._public_origin

    def close(self) -> None:
        self.client.close()
        if self._signer is not self.client:
            self._signer.close()
