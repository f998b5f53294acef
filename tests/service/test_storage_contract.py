"""One contract for every storage: the local folder and an S3 bucket (moto's real server, a
fresh bucket per test). What the API, the worker and the sweepers rely on: an object written
whole, read back byte for byte in ranges, listed, removed by prefix; a missing key is
ObjectMissing; presigned URLs (S3) answer with the asked Content-Type and disposition."""

from __future__ import annotations

import hashlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path

import httpx
import pytest

from service.files import job_key, job_prefix
from service.storage import LocalStorage, ObjectMissing, Storage
from service.storage.s3 import MULTIPART_BYTES, S3Storage

JOB = "ab" + "0" * 30
OTHER = "ab" + "1" * 30


@pytest.fixture(params=["local", "s3"])
def storage(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Storage]:
    if request.param == "local":
        backend: Storage = LocalStorage(tmp_path / "files")
        (tmp_path / "files").mkdir()
    else:
        server = request.getfixturevalue("s3_server")
        bucket = request.getfixturevalue("s3_bucket")
        backend = S3Storage(bucket, "deploy/one", endpoint_url=server.endpoint)
    yield backend
    backend.close()


@pytest.fixture
def make_file(tmp_path: Path) -> Callable[[str, bytes], Path]:
    def make(name: str, data: bytes) -> Path:
        path = tmp_path / "scratch" / name
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_bytes(data)
        return path

    return make


def read_all(storage: Storage, key: str, start: int = 0, stop: int | None = None) -> bytes:
    return b"".join(storage.read(key, start, stop))


def test_put_then_stat_read_and_fetch_give_the_bytes_back(
    storage: Storage, make_file: Callable[[str, bytes], Path], tmp_path: Path
) -> None:
    data = os.urandom(300_000)
    source = make_file("video.mp4", data)
    key = job_key(JOB, "overture.mp4")
    storage.put_file(key, source, content_type="video/mp4", disposition="attachment")
    assert source.exists(), "without move the caller's file stays"
    info = storage.stat(key)
    assert info.size == len(data) and info.key == key
    assert info.etag.startswith('"') and info.etag.endswith('"')
    assert read_all(storage, key) == data
    assert read_all(storage, key, 1000, 1010) == data[1000:1010]
    assert read_all(storage, key, len(data) - 5) == data[-5:]
    assert read_all(storage, key, 7, 7) == b""
    copy = storage.fetch(key, tmp_path / "fetched" / "copy.mp4")
    assert copy.read_bytes() == data
    # Chunks are bounded: nothing reads a whole object at once.
    assert max(len(c) for c in storage.read(key)) <= 256 * 1024


def test_put_with_move_consumes_the_file_and_replaces_an_older_object(
    storage: Storage, make_file: Callable[[str, bytes], Path]
) -> None:
    key = job_key(JOB, "inputs/foreground.png")
    storage.put_file(key, make_file("a", b"first"), content_type="image/png", move=True)
    second = make_file("b", b"second version")
    storage.put_file(key, second, content_type="image/png", move=True)
    assert not second.exists()
    assert read_all(storage, key) == b"second version"
    assert storage.stat(key).size == len(b"second version")


def test_an_upload_over_the_multipart_size_arrives_whole(
    storage: Storage, make_file: Callable[[str, bytes], Path]
) -> None:
    data = os.urandom(MULTIPART_BYTES * 2 + 12345)
    key = job_key(JOB, "inputs/background.png")
    storage.put_file(key, make_file("big", data), content_type="image/png")
    assert storage.stat(key).size == len(data)
    digest = hashlib.sha256()
    for chunk in storage.read(key):
        digest.update(chunk)
    assert digest.hexdigest() == hashlib.sha256(data).hexdigest()


def test_missing_keys_are_object_missing(storage: Storage, tmp_path: Path) -> None:
    key = job_key(JOB, "overture.mp4")
    with pytest.raises(ObjectMissing):
        storage.stat(key)
    with pytest.raises(ObjectMissing):
        read_all(storage, key)
    with pytest.raises(ObjectMissing):
        storage.fetch(key, tmp_path / "nothing")


def test_keys_and_delete_prefix_touch_one_job_only(
    storage: Storage, make_file: Callable[[str, bytes], Path]
) -> None:
    names = ["inputs/foreground.png", "overture.gif", "thumbnails/00000.jpg", "thumbnails/x.vtt"]
    for job in (JOB, OTHER):
        for name in names:
            storage.put_file(job_key(job, name), make_file(name, b"x"), content_type="a/b")
    assert storage.keys(job_prefix(JOB)) == sorted(job_key(JOB, n) for n in names)
    assert storage.delete_prefix(job_prefix(JOB)) == len(names)
    assert storage.keys(job_prefix(JOB)) == []
    assert len(storage.keys(job_prefix(OTHER))) == len(names)
    assert storage.delete_prefix(job_prefix(JOB)) == 0
    storage.check()


def test_presigned_urls_serve_the_object_with_the_asked_headers(
    storage: Storage, make_file: Callable[[str, bytes], Path]
) -> None:
    key = job_key(JOB, "overture.webm")
    storage.put_file(key, make_file("v", b"webm bytes"), content_type="video/webm")
    disposition = 'attachment; filename="overture-x.webm"'
    url = storage.presign(key, seconds=60, content_type="video/webm", disposition=disposition)
    if isinstance(storage, LocalStorage):
        assert url is None and storage.public_origin is None
        assert storage.local_path(key) == storage.root / key
        return
    assert url is not None and storage.public_origin is not None
    assert url.startswith(storage.public_origin + "/")
    answer = httpx.get(url)
    assert answer.status_code == 200 and answer.content == b"webm bytes"
    assert answer.headers["content-type"] == "video/webm"
    assert answer.headers["content-disposition"] == disposition
    ranged = httpx.get(url, headers={"Range": "bytes=5-"})
    assert ranged.status_code == 206 and ranged.content == b"bytes"
    head = storage.presign(key, seconds=60, method="HEAD")
    assert head is not None and httpx.head(head).status_code == 200
    # A URL is for its own key: another key's is refused.
    assert httpx.get(url.replace("overture.webm", "overture.mp4")).status_code == 403


def test_keys_that_could_leave_the_folder_are_refused(tmp_path: Path) -> None:
    storage = LocalStorage(tmp_path)
    for key in ("../x", "/etc/passwd", "a/../../b", "", "a\\b"):
        with pytest.raises(ValueError):
            storage.stat(key)


def test_storage_url_names_the_folder_or_the_bucket(tmp_path: Path) -> None:
    from pydantic import ValidationError

    from service.settings import Settings
    from service.storage import open_storage

    folder = Settings(data_dir=tmp_path, storage_url=f"file://{tmp_path}/elsewhere")
    assert folder.storage_kind == "file" and folder.files_path == tmp_path / "elsewhere"
    local = open_storage(folder)
    assert isinstance(local, LocalStorage) and local.root == tmp_path / "elsewhere"
    assert Settings(data_dir=tmp_path).files_path == tmp_path / "files"  # unset: as before
    bucket = Settings(data_dir=tmp_path, storage_url="s3://media/overture/prod/")
    remote = open_storage(bucket)
    assert isinstance(remote, S3Storage)
    assert (remote.bucket, remote.prefix) == ("media", "overture/prod")
    assert remote.object_key(job_key(JOB, "overture.mp4")).startswith("overture/prod/ab/")
    for wrong in ("http://example.com/x", "s3:///no-bucket", "file://", "media/prefix"):
        with pytest.raises(ValidationError):
            Settings(data_dir=tmp_path, storage_url=wrong)
