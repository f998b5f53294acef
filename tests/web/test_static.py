"""The front end's files as the application serves them (no browser needed)."""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from fastapi.testclient import TestClient

from service.api.app import create_app
from service.api.web import STATIC_DIR
from service.settings import Settings


@pytest.fixture(scope="module")
def client(tmp_path_factory: pytest.TempPathFactory) -> Iterator[TestClient]:
    data_dir = tmp_path_factory.mktemp("data")
    # A loopback Host: the app answers only for the loopback names by default.
    with TestClient(
        create_app(Settings(data_dir=data_dir)), base_url="http://127.0.0.1:8000"
    ) as test_client:
        yield test_client


def test_index_is_the_page_with_a_same_origin_policy(client):
    answer = client.get("/")
    assert answer.status_code == 200
    assert answer.headers["content-type"] == "text/html; charset=utf-8"
    assert '<script type="module" src="/static/app.js">' in answer.text
    policy = answer.headers["content-security-policy"]
    assert "default-src 'self'" in policy and "script-src 'self'" in policy
    assert client.head("/").status_code == 200


@pytest.mark.parametrize(
    ("name", "media_type"),
    [
        ("app.js", "text/javascript; charset=utf-8"),
        ("app.css", "text/css; charset=utf-8"),
        ("favicon.svg", "image/svg+xml"),
    ],
)
def test_static_files_have_their_media_type_and_an_etag(client, name, media_type):
    answer = client.get(f"/static/{name}")
    assert answer.status_code == 200
    assert answer.headers["content-type"] == media_type
    assert answer.content == (STATIC_DIR / name).read_bytes()
    again = client.get(f"/static/{name}", headers={"If-None-Match": answer.headers["etag"]})
    assert again.status_code == 304


@pytest.mark.parametrize("path", ["nope.js", "../api/web.py", "..%2Fapi%2Fweb.py", ""])
def test_anything_else_under_static_is_a_problem_404(client, path):
    answer = client.get(f"/static/{path}")
    assert answer.status_code == 404
    assert answer.headers["content-type"].startswith("application/problem+json")


def test_the_page_stays_out_of_the_api_schema(client):
    paths = client.get("/openapi.json").json()["paths"]
    assert "/" not in paths and not any(p.startswith("/static") for p in paths)


def test_every_module_import_and_asset_exists_and_nothing_comes_from_another_host():
    files = sorted(p for p in STATIC_DIR.iterdir() if p.suffix in {".html", ".css", ".js"})
    assert {p.name for p in files} >= {"index.html", "app.css", "app.js", "preview.js", "api.js"}
    for path in files:
        text = path.read_text()
        # Any absolute URL with a host (http:, https:, protocol-relative) would need a network.
        assert not re.search(r"""(?:https?:)?//[\w.-]+\.[a-z]{2,}/""", text), path.name
        for target in re.findall(r"""from\s+'\./([\w.-]+)'""", text):
            assert (STATIC_DIR / target).is_file(), f"{path.name} imports {target}"
        for target in re.findall(r"""(?:src|href)="/static/([\w./-]+)\"""", text):
            assert (STATIC_DIR / target).is_file(), f"{path.name} refers to {target}"
