"""``overture keys``: create prints the key and its webhook secret last, once; list never
shows a key; revoke of an unknown id is a usage error; webhook-secret is stable."""

from __future__ import annotations

import pytest

from service.cli import main
from service.keys import KeyStore, key_hash
from service.store import JobStore


@pytest.fixture
def data_dir(tmp_path, monkeypatch):
    monkeypatch.setenv("OVERTURE_DATA_DIR", str(tmp_path / "data"))
    return tmp_path / "data"


def test_keys_create_list_revoke(data_dir, capsys) -> None:
    assert main(["keys", "create", "--name", "nightly", "--admin"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    key, secret = lines[-2].removeprefix("key: "), lines[-1].removeprefix("webhook-secret: ")
    assert key.startswith("ov_") and len(key) >= 3 + 43  # 32 random bytes, base64url
    assert secret.startswith("whsec_")
    store = KeyStore(JobStore.from_url(f"sqlite:///{data_dir / 'overture.db'}").engine)
    (stored,) = store.list()
    assert stored.admin and stored.name == "nightly"
    assert store.authenticate(key) == stored
    db = b"".join(p.read_bytes() for p in data_dir.glob("overture.db*"))  # with the WAL
    assert key.encode() not in db and key_hash(key).encode() in db  # only the hash is kept
    assert main(["keys", "list"]) == 0
    listed = capsys.readouterr().out
    assert stored.id in listed and key not in listed and secret not in listed
    assert main(["keys", "revoke", stored.id]) == 0
    assert store.authenticate(key) is None
    assert main(["keys", "revoke", stored.id]) == 2  # already revoked
    assert "no active key" in capsys.readouterr().err
    with pytest.raises(SystemExit) as exited:
        main(["keys", "create", "--name", "  "])
    assert exited.value.code == 2


def test_webhook_secret_is_generated_once(data_dir, capsys) -> None:
    assert main(["keys", "webhook-secret"]) == 0
    first = capsys.readouterr().out.strip()
    assert main(["keys", "webhook-secret"]) == 0
    assert capsys.readouterr().out.strip() == first and first.startswith("whsec_")
    assert (data_dir / "webhook-secret").stat().st_mode & 0o077 == 0  # the owner's only
