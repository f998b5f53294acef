"""The local folder (the embedded default, and a folder every host mounts): a key is a file
under the files folder, so the layout is the one :class:`service.files.JobFiles` names."""

from __future__ import annotations

import contextlib
import errno
import hashlib
import os
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path, PurePosixPath

from service.storage.base import CHUNK_BYTES, ObjectMissing, Storage, StoredObject


def check_key(key: str) -> str:
    """``key`` if it is a relative name without ``..`` or empty parts, else ValueError (a key
    never comes from a client, but a bad one must not reach outside the folder)."""
    parts = PurePosixPath(key).parts
    if not key or key.startswith("/") or any(p in ("..", ".") for p in parts) or "\\" in key:
        raise ValueError(f"not a storage key: {key!r}")
    return key


class LocalStorage(Storage):
    """Files under ``root``; :meth:`put_file` writes a temporary file beside the target and
    renames it into place, so that a reader sees the old file or the new one, whole."""

    remote = False

    def __init__(self, root: Path) -> None:
        self.root = root

    def path(self, key: str) -> Path:
        return self.root / check_key(key)

    def put_file(
        self,
        key: str,
        path: Path,
        *,
        content_type: str,
        disposition: str | None = None,
        move: bool = False,
    ) -> None:
        target = self.path(key)
        target.parent.mkdir(parents=True, exist_ok=True)
        if move:
            try:
                os.replace(path, target)
                return
            except OSError as exc:
                if exc.errno != errno.EXDEV:  # another file system: copy instead
                    raise
        handle, temporary = tempfile.mkstemp(prefix=".put-", dir=target.parent)
        try:
            with open(path, "rb") as source, os.fdopen(handle, "wb") as out:
                shutil.copyfileobj(source, out, CHUNK_BYTES)
            os.replace(temporary, target)
        except BaseException:
            with contextlib.suppress(OSError):
                os.unlink(temporary)
            raise
        if move:
            path.unlink(missing_ok=True)

    def fetch(self, key: str, destination: Path) -> Path:
        path = self.path(key)
        if not path.is_file():
            raise ObjectMissing(key)
        return path

    def stat(self, key: str) -> StoredObject:
        try:
            stat = self.path(key).stat()
        except FileNotFoundError:
            raise ObjectMissing(key) from None
        # Starlette's FileResponse ETag, so that both ways of serving a file agree.
        digest = hashlib.md5(f"{stat.st_mtime}-{stat.st_size}".encode(), usedforsecurity=False)
        return StoredObject(key, stat.st_size, f'"{digest.hexdigest()}"', stat.st_mtime)

    def read(self, key: str, start: int = 0, stop: int | None = None) -> Iterator[bytes]:
        try:
            handle = self.path(key).open("rb")
        except FileNotFoundError:
            raise ObjectMissing(key) from None
        with handle:
            handle.seek(start)
            left = None if stop is None else max(0, stop - start)
            while left is None or left > 0:
                chunk = handle.read(CHUNK_BYTES if left is None else min(CHUNK_BYTES, left))
                if not chunk:
                    return
                if left is not None:
                    left -= len(chunk)
                yield chunk

    def keys(self, prefix: str) -> list[str]:
        found = []
        base = self.root / prefix.rsplit("/", 1)[0] if "/" in prefix else self.root
        if not base.is_dir():
            return []
        for path in base.rglob("*"):
            if path.is_file() and not path.name.startswith(".put-"):
                key = path.relative_to(self.root).as_posix()
                if key.startswith(prefix):
                    found.append(key)
        return sorted(found)

    def delete_prefix(self, prefix: str) -> int:
        keys = self.keys(prefix)
        if prefix.endswith("/"):
            # A job's folder: its attempts' scratch space and empty folders go too.
            shutil.rmtree(self.root / check_key(prefix.rstrip("/")), ignore_errors=True)
        else:
            for key in keys:
                self.path(key).unlink(missing_ok=True)
        return len(keys)

    def check(self) -> None:
        if not self.root.is_dir():
            raise FileNotFoundError(f"the files folder {self.root} is missing")

    def local_path(self, key: str) -> Path | None:
        return self.path(key)
