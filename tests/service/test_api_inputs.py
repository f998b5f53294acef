"""Hostile input never reaches a 500 (issue 9, points 3 and 7): JSON that Python's decoder takes
but JSON cannot hold (NaN, Infinity, 1e400, lone surrogates), deep nesting, and paths with NUL
bytes, trailing newlines or lax integers each answer a 4xx problem+json, and store nothing."""

from __future__ import annotations

import pytest
from api_helpers import (
    assert_problem,
    image_bytes,
    run_worker,
    submit,
)


def assert_nothing_stored(client) -> None:
    assert client.get("/v1/jobs").json()["items"] == []


# -- point 3: the spec field -----------------------------------------------------------------


@pytest.mark.parametrize(
    ("text", "field"),
    [
        ('{"fps": NaN}', "fps"),
        ('{"fps": Infinity}', "fps"),
        ('{"fps": -Infinity}', "fps"),
        ('{"fps": 1e400}', "fps"),
        ('{"frames": -1e400}', "frames"),
        ('{"angles": [90, NaN, 0]}', "angles"),
        ('{"background_color": [1e999, 0, 0]}', "background_color"),
        ('{"background_color": "\\ud800"}', "background_color"),
        ('{"background_color": "red\\udfff"}', "background_color"),
        ('{"\\ud800": 1}', "spec"),
        ("NaN", "spec"),
        ('"\\ud800"', "spec"),
    ],
)
def test_non_finite_numbers_and_lone_surrogates_are_422_naming_the_field(
    client, text: str, field: str
) -> None:
    body = assert_problem(submit(client, text), 422, "validation-error")
    assert body["field"] == field
    assert body["errors"] == [{"field": field, "message": body["detail"]}]
    assert_nothing_stored(client)


@pytest.mark.parametrize("depth", [9, 100, 2_000, 10_000])
@pytest.mark.parametrize("kind", ["arrays", "objects", "in-a-field"])
def test_deeply_nested_spec_is_422(client, depth: int, kind: str) -> None:
    text = {
        "arrays": "[" * depth + "]" * depth,
        "objects": '{"a":' * depth + "1" + "}" * depth,
        "in-a-field": '{"angles": ' + "[" * depth + "]" * depth + "}",
    }[kind]
    body = assert_problem(submit(client, text), 422, "validation-error")
    assert body["field"] == "spec"
    assert "nested" in body["detail"]


def test_brackets_inside_strings_do_not_count_as_nesting(client) -> None:
    # A colour name full of brackets is a bad colour (422 for its field), not "too deep".
    body = assert_problem(
        submit(client, '{"background_color": "' + "[{" * 500 + '\\""}'), 422, "validation-error"
    )
    assert body["field"] == "background_color"


def test_a_spec_within_the_nesting_limit_is_accepted(client) -> None:
    assert submit(client, '{"angles": [90, 45, 0], "background_color": [1, 2, 3]}').status_code == (
        202
    )


# -- point 7: paths --------------------------------------------------------------------------


@pytest.mark.parametrize(
    "path",
    [
        "/static/app.js%00",
        "/static/%00",
        "/static/app.js%00.png",
        "/static/%2e%2e/settings.py",
        "/static/..%2f..%2fsettings.py",
        "/static/app.js%0A",
        "/static/" + "a" * 5000,
        "/static/%ff%fe",
        "/static/",
    ],
)
def test_bad_static_paths_are_404_problems(client, path: str) -> None:
    assert_problem(client.get(path), 404, "not-found")


def test_static_files_are_still_served(client) -> None:
    assert client.get("/static/app.js").status_code == 200
    assert client.head("/static/app.css").status_code == 200


@pytest.mark.parametrize("suffix", ["%0A", "%0D%0A", "%00", "%20", "%09"])
def test_job_id_with_a_trailing_newline_or_control_character_is_404(client, suffix: str) -> None:
    job_id = submit(client).json()["id"]
    assert client.get(f"/v1/jobs/{job_id}").status_code == 200
    for path in ("", "/events", "/video", "/thumbnails", "/thumbnails/0", "/sprite.jpg"):
        body = assert_problem(client.get(f"/v1/jobs/{job_id}{suffix}{path}"), 404, "not-found")
        # A control character is refused by the guards before any route; a space by the id.
        assert "control character" in body["detail"] or "32 hexadecimal" in body["detail"]
    assert_problem(client.delete(f"/v1/jobs/{job_id}{suffix}"), 404, "not-found")
    assert client.get(f"/v1/jobs/{job_id}").json()["status"] == "queued"


def test_job_files_refuse_an_id_with_a_trailing_newline(tmp_path) -> None:
    from service.files import JobFiles

    with pytest.raises(ValueError):
        JobFiles(tmp_path, "0" * 32 + "\n")


@pytest.fixture
def succeeded_job(client) -> str:
    job_id = submit(client, {"frames": 2, "hold": 0, "format": "gif"}).json()["id"]
    assert run_worker(client, job_id) == "succeeded"
    return job_id


def test_thumbnail_index_must_be_plain_digits(client, succeeded_job: str) -> None:
    base = f"/v1/jobs/{succeeded_job}/thumbnails"
    assert client.get(f"{base}/1").status_code == 200
    # pydantic's lax int would take each of these as 1 (or 0): one file under many URLs.
    for k in ("%201", "1%20", "+1", "1_0", "1.0", "01", "-0", "0x1", "%EF%BC%91"):
        body = assert_problem(client.get(f"{base}/{k}"), 422, "validation-error")
        assert body["field"] == "k"
    for k in ("1%0A", "1%00", "2", "-1", "999999999"):
        assert_problem(client.get(f"{base}/{k}"), 404, "not-found")
    assert_problem(client.get(f"{base}/" + "9" * 40), 422, "validation-error")


def test_a_cursor_outside_base64url_is_422(client) -> None:
    for _ in range(3):
        submit(client)
    page = client.get("/v1/jobs?limit=1").json()
    cursor = page["next_cursor"]
    assert client.get(f"/v1/jobs?limit=1&cursor={cursor}").status_code == 200
    # base64 decoding skips stray characters: these decoded to the same position before.
    for bad in (f"{cursor}!", f"!{cursor}", f"{cursor}%0A", f"{cursor}="):
        body = assert_problem(client.get(f"/v1/jobs?cursor={bad}"), 422, "validation-error")
        assert body["field"] == "cursor"


@pytest.mark.parametrize("header", ["bytes=0-1,junk", "bytes=0-1;x", "items=0-1", "bytes=", "0-1"])
def test_a_malformed_range_is_400(client, succeeded_job: str, header: str) -> None:
    response = client.get(f"/v1/jobs/{succeeded_job}/video", headers={"Range": header})
    assert_problem(response, 400, "bad-request")


def test_well_formed_ranges_are_served(client, succeeded_job: str) -> None:
    for header in ("bytes=0-9", "BYTES=0-0", "bytes=-5", "bytes=0-1, 4-5"):
        response = client.get(f"/v1/jobs/{succeeded_job}/video", headers={"Range": header})
        assert response.status_code == 206, (header, response.text)


# -- the other inputs: part names, file names, boundaries, queries, headers ---------------------


def _one_part(disposition: bytes) -> bytes:
    return (
        b"--bnd\r\nContent-Disposition: form-data; "
        + disposition
        + b"\r\nContent-Type: image/png\r\n\r\n"
        + image_bytes()
        + b"\r\n--bnd--\r\n"
    )


@pytest.mark.parametrize(
    ("disposition", "status"),
    [
        (b'name="foreground"; filename="\xff\xfe.png"', 202),  # not UTF-8: the name is unused
        (b'name="foreground"; filename="\xed\xa0\x80.png"', 202),  # an encoded surrogate
        (b'name="foreground"; filename="a\x00.png"', 202),
        (b'name="\xff"; filename="a.png"', 422),
        (b'name="fore\xed\xa0\x80"; filename="a.png"', 422),
        (b'filename="a.png"', 400),
    ],
)
def test_odd_part_and_file_names_are_never_a_500(client, disposition: bytes, status: int) -> None:
    response = client.post(
        "/v1/jobs",
        content=_one_part(disposition),
        headers={"Content-Type": "multipart/form-data; boundary=bnd"},
    )
    assert response.status_code == status, response.text
    if status != 202:
        assert response.headers["content-type"].startswith("application/problem+json")
    else:  # the stored input is named by the decoded format, never by the client
        job = client.get(response.headers["location"]).json()
        assert job["status"] == "queued"


@pytest.mark.parametrize(
    "content_type",
    [
        "multipart/form-data; boundary=\xff",
        'multipart/form-data; boundary=""',
        "multipart/form-data; boundary=" + "a" * 5000,
    ],
)
def test_odd_boundaries_are_400(client, content_type: str) -> None:
    response = client.post(
        "/v1/jobs",
        content=_one_part(b'name="foreground"; filename="a.png"'),
        headers={"Content-Type": content_type.encode("latin-1")},
    )
    assert_problem(response, 400, "bad-request")


@pytest.mark.parametrize(
    "query",
    ["limit=1e400", "limit=" + "9" * 5000, "status=%ed%a0%80", "cursor=%ed%a0%80", "limit=%00"],
)
def test_odd_queries_are_422(client, query: str) -> None:
    assert_problem(client.get(f"/v1/jobs?{query}"), 422, "validation-error")
