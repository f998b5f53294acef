"""The storage interface: where a job's inputs and outputs are kept, by key.

A key is a relative, ``/``-separated name (``ab/abcd.../overture.mp4``, see
:func:`service.files.job_key`); each implementation maps it to its own place (a file under
the files folder, an object under the bucket's prefix). Every method is documented here once;
``tests/service/test_storage_contract.py`` runs one contract against each implementation.

Guarantees every implementation keeps:

- :meth:`Storage.put_file` makes an object appear whole or not at all: a reader never sees
  part of one (a rename into place; S3's PUT and CompleteMultipartUpload are atomic);
- nothing reads a whole object into memory: files are copied, uploaded and served in
  chunks;
- a missing key is :class:`ObjectMissing`, whatever the backend's own error; a storage that
  cannot be reached is :class:`StorageUnavailable`.
"""

from __future__ import annotations

import abc
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

# What a chunk of a streamed object holds: big enough to keep per-chunk costs small, small
# enough that many downloads at once stay a few MiB.
CHUNK_BYTES = 256 * 1024


class ObjectMissing(KeyError):
    """No object under this key."""

    def __init__(self, key: str) -> None:
        super().__init__(key)
        self.key = key

    def __str__(self) -> str:
        return f"no stored object {self.key!r}"


class StorageUnavailable(Exception):
    """The storage did not answer, or refused the service (its endpoint down, credentials
    wrong, the bucket gone): the request or the job may succeed later (503)."""


@dataclass(frozen=True)
class StoredObject:
    """What :meth:`Storage.stat` tells of an object: its size, a strong ETag (quoted, as in
    HTTP), when it was written (Unix seconds) and its Content-Type (None if unknown)."""

    key: str
    size: int
    etag: str
    modified: float
    content_type: str | None = None


class Storage(abc.ABC):
    """Inputs and outputs by key: the local folder (:class:`LocalStorage`) or objects in an
    S3-compatible bucket (:class:`S3Storage`)."""

    #: True when the objects are not local files (a worker copies inputs to scratch first).
    remote: bool = False

    @abc.abstractmethod
    def put_file(
        self,
        key: str,
        path: Path,
        *,
        content_type: str,
        disposition: str | None = None,
        move: bool = False,
    ) -> None:
        """Store the local file ``path`` under ``key`` (replacing what was there), with its
        ``Content-Type`` and ``Content-Disposition`` where the backend keeps them. It appears
        whole once this returns. ``move``: the caller is done with ``path`` (a local folder
        renames it instead of copying; it may be gone afterwards)."""

    @abc.abstractmethod
    def fetch(self, key: str, destination: Path) -> Path:
        """A local file holding the object: ``destination`` written in chunks, or the local
        folder's own file (no copy; do not modify it). :class:`ObjectMissing` if absent."""

    @abc.abstractmethod
    def stat(self, key: str) -> StoredObject:
        """Size, ETag and time of the object; :class:`ObjectMissing` if absent."""

    @abc.abstractmethod
    def read(self, key: str, start: int = 0, stop: int | None = None) -> Iterator[bytes]:
        """The bytes ``start``..``stop`` (exclusive; None: to the end) in chunks of at most
        :data:`CHUNK_BYTES`. :class:`ObjectMissing` (on the first ``next``) if absent."""

    @abc.abstractmethod
    def keys(self, prefix: str) -> list[str]:
        """Every key that starts with ``prefix``, sorted."""

    @abc.abstractmethod
    def delete_prefix(self, prefix: str) -> int:
        """Remove every object whose key starts with ``prefix`` (a job's folder: the prefix
        ends in ``/``); returns how many. Removing nothing is not an error."""

    @abc.abstractmethod
    def check(self) -> None:
        """Raise if the storage cannot be reached right now (a readiness probe: cheap)."""

    def local_path(self, key: str) -> Path | None:
        """The object's own file when it is one (the local folder), else None."""
        return None

    def presign(
        self,
        key: str,
        *,
        seconds: float,
        method: str = "GET",
        content_type: str | None = None,
        disposition: str | None = None,
    ) -> str | None:
        """A URL that lets anyone ``method`` (GET or HEAD) the object for ``seconds``, the
        answer carrying ``content_type`` / ``disposition``; None where the backend has no
        such URLs (the local folder: the API serves the file)."""
        return None

    @property
    def public_origin(self) -> str | None:
        """The origin (``scheme://host[:port]``) of :meth:`presign`'s URLs, for the page's
        Content-Security-Policy; None without presigned URLs."""
        return None

    def close(self) -> None:  # noqa: B027 - most backends hold nothing to close
        """Release connections (the process is done with the storage)."""
