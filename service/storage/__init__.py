"""Where inputs and outputs are kept: one small interface (:class:`Storage`, in
:mod:`service.storage.base`) with two implementations, the local folder
(:class:`~service.storage.local.LocalStorage`) and an S3-compatible bucket
(:class:`~service.storage.s3.S3Storage`). ``Settings.storage_url`` picks one;
:func:`open_storage` builds it. The API, the worker and the sweepers go through it for every
input and output; only :mod:`service.storage.s3` imports boto3.
"""

from __future__ import annotations

from service.settings import Settings
from service.storage.base import (
    CHUNK_BYTES,
    ObjectMissing,
    Storage,
    StorageUnavailable,
    StoredObject,
)
from service.storage.local import LocalStorage

__all__ = [
    "CHUNK_BYTES",
    "LocalStorage",
    "ObjectMissing",
    "Storage",
    "StorageUnavailable",
    "StoredObject",
    "open_storage",
]


def open_storage(settings: Settings) -> Storage:
    """The storage ``settings.storage_url`` names (the local files folder by default)."""
    if settings.storage_kind == "s3":
        from service.storage.s3 import S3Storage  # boto3 loads only where it is used

        assert settings.storage_url is not None
        return S3Storage.from_url(
            settings.storage_url,
            endpoint_url=settings.s3_endpoint_url,
            public_endpoint_url=settings.s3_public_endpoint_url,
        )
    return LocalStorage(settings.files_path)
