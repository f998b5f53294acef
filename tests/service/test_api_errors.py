"""Bad input never gets a 500: every limit, every kind of bad image, bad specs, unknown ids
and routes each answer their problem+json, and nothing is stored or queued for them."""

from __future__ import annotations

import json
import socket
from collections.abc import Iterator
from pathlib import Path

import pytest
from api_helpers import (
    PROBLEM,
    api_client,
    assert_problem,
    image_bytes,
    make_settings,
    served_in_thread,
    submit,
)
from hypothesis import given, settings
from hypothesis import strategies as st

from service.errors import ServiceError
from service.schemas import JobSpec
from service.store import JobStore
from service.submit import parse_spec


def assert_nothing_stored(client) -> None:
    assert client.get("/v1/jobs").json()["items"] == []
    files = client.settings.files_path
    assert not files.exists() or not any(files.iterdir())


# -- limits ---------------------------------------------------------------------------------


def test_body_over_upload_limit_is_413_with_the_limit(client_with) -> None:
    c = client_with(max_upload_bytes=2_000)
    body = assert_problem(submit(c, foreground=image_bytes(64, 64)), 413, "payload-too-large")
    assert body["limit"] == "max_upload_bytes" and body["limit_value"] == 2_000
    assert_nothing_stored(c)


def test_chunked_body_over_upload_limit_is_cut_off_while_streaming(client_with) -> None:
    c = client_with(max_upload_bytes=50_000)
    boundary = "xyz"
    head = (
        f'--{boundary}\r\nContent-Disposition: form-data; name="foreground"; '
        'filename="a.png"\r\nContent-Type: image/png\r\n\r\n'
    ).encode()
    sent = []

    def body() -> Iterator[bytes]:
        yield head
        for _ in range(100):  # 6.4 MB with no Content-Length: only counting can stop it
            sent.append(1)
            yield b"\0" * 65_536

    response = c.post(
        "/v1/jobs",
        content=body(),
        headers={"Content-Type": f"multipart/form-data; boundary={boundary}"},
    )
    problem = assert_problem(response, 413, "payload-too-large")
    assert problem["limit_value"] == 50_000
    assert_nothing_stored(c)


@pytest.fixture
def live_server(tmp_path: Path) -> Iterator[tuple[str, int]]:
    """The app under a real uvicorn on a loopback port, in a thread."""
    with served_in_thread(make_settings(tmp_path, max_upload_bytes=1_000_000)) as port:
        yield "127.0.0.1", port


def test_declared_length_over_limit_is_refused_before_the_body_is_sent(live_server) -> None:
    host, port = live_server
    with socket.create_connection((host, port), timeout=10) as sock:
        sock.sendall(
            b"POST /v1/jobs HTTP/1.1\r\nHost: 127.0.0.1\r\n"
            b"Content-Type: multipart/form-data; boundary=xyz\r\n"
            b"Content-Length: 10000000000\r\n\r\n"
        )
        answer = b""
        while b"\r\n\r\n" not in answer or not answer.rstrip().endswith(b"}"):
            chunk = sock.recv(65_536)
            if not chunk:
                break
            answer += chunk
    head, _, body = answer.partition(b"\r\n\r\n")
    assert head.startswith(b"HTTP/1.1 413"), head
    assert PROBLEM.encode() in head
    problem = json.loads(body)
    assert problem["limit"] == "max_upload_bytes" and problem["limit_value"] == 1_000_000


@pytest.mark.parametrize("role", ["foreground", "background"])
def test_image_over_pixel_limit_is_refused(client_with, role: str) -> None:
    c = client_with(max_image_pixels=1_000)
    small, big = image_bytes(30, 30), image_bytes(40, 30)  # 900 and 1200 pixels
    parts = {"foreground": big, "background": small}
    if role == "background":
        parts = {"foreground": small, "background": big}
    body = assert_problem(submit(c, **parts), 422, "limit-exceeded")
    assert body["limit"] == "max_image_pixels" and body["limit_value"] == 1_000
    assert body["field"] == role
    assert_nothing_stored(c)


def test_total_frames_over_limit(client_with) -> None:
    c = client_with(max_frames=10)
    assert submit(c, {"lead": 1, "frames": 6, "hold": 3}).status_code == 202  # 10 frames
    body = assert_problem(submit(c, {"lead": 2, "frames": 6, "hold": 3}), 422, "limit-exceeded")
    assert body["limit"] == "max_frames" and body["limit_value"] == 10
    assert "11" in body["detail"]


def test_angles_count_as_skew_frames_for_the_frame_limit(client_with) -> None:
    c = client_with(max_frames=5)
    body = assert_problem(submit(c, {"angles": [90, 60, 30, 0], "hold": 2}), 422, "limit-exceeded")
    assert body["limit"] == "max_frames"


@pytest.mark.parametrize(
    ("spec", "background"),
    [({}, None), ({"width": 40, "height": 40}, None), ({}, (40, 40))],
    ids=["foreground-size", "explicit-size", "background-size"],
)
def test_output_pixels_over_limit(client_with, spec, background) -> None:
    c = client_with(max_output_pixels=1_500)
    bg = image_bytes(*background) if background else None
    body = assert_problem(
        submit(c, spec, foreground=image_bytes(50, 40), background=bg), 422, "limit-exceeded"
    )
    assert body["limit"] == "max_output_pixels" and body["limit_value"] == 1_500


def test_output_pixels_under_limit_with_explicit_size_is_accepted(client_with) -> None:
    c = client_with(max_output_pixels=1_500)
    response = submit(c, {"width": 30, "height": 30}, foreground=image_bytes(50, 40))
    assert response.status_code == 202


def test_queue_limit_is_429_with_retry_after(client_with) -> None:
    c = client_with(max_queued_jobs=2)
    assert [submit(c).status_code for _ in range(2)] == [202, 202]
    response = submit(c)
    body = assert_problem(response, 429, "queue-full")
    assert body["limit"] == "max_queued_jobs" and body["limit_value"] == 2
    assert int(response.headers["retry-after"]) > 0
    assert len(c.get("/v1/jobs").json()["items"]) == 2


# -- bad images -----------------------------------------------------------------------------


def _bad_images() -> dict[str, bytes]:
    png = image_bytes(32, 24)
    return {
        "empty": b"",
        "html-named-png": b"<!doctype html><html><body>not an image</body></html>",
        "truncated": png[: len(png) // 2],
        "corrupt": png[:40] + bytes(range(256)) * 4 + png[-20:],
        "random": bytes((i * 37) % 256 for i in range(3000)),
    }


@pytest.mark.parametrize("kind", list(_bad_images()))
@pytest.mark.parametrize("role", ["foreground", "background"])
def test_bad_image_is_invalid_image_for_its_field(client, kind: str, role: str) -> None:
    bad = _bad_images()[kind]
    parts = {"foreground": bad} if role == "foreground" else {"background": bad}
    body = assert_problem(submit(client, **parts), 422, "invalid-image")
    assert body["field"] == role
    assert body["errors"][0]["field"] == role
    assert_nothing_stored(client)


def test_missing_foreground(client) -> None:
    response = client.post("/v1/jobs", files={"background": ("b.png", image_bytes(), "image/png")})
    body = assert_problem(response, 422, "validation-error")
    assert body["field"] == "foreground"


def test_not_multipart_is_415(client) -> None:
    response = client.post("/v1/jobs", json={"axis": "vertical"})
    assert_problem(response, 415, "unsupported-media-type")


def test_malformed_multipart_is_400(client) -> None:
    response = client.post(
        "/v1/jobs", content=b"garbage", headers={"Content-Type": "multipart/form-data"}
    )
    assert_problem(response, 400, "bad-request")


def test_unknown_form_field_is_refused(client) -> None:
    response = client.post(
        "/v1/jobs",
        files={"foreground": ("a.png", image_bytes(), "image/png")},
        data={"spec": "{}", "colour": "red"},
    )
    body = assert_problem(response, 422, "validation-error")
    assert body["field"] == "colour"


def test_repeated_form_field_is_refused(client) -> None:
    # foreground may repeat (a sequence); background may not
    files = [
        ("foreground", ("a.png", image_bytes(), "image/png")),
        ("background", ("b.png", image_bytes(seed=1), "image/png")),
        ("background", ("c.png", image_bytes(seed=2), "image/png")),
    ]
    body = assert_problem(client.post("/v1/jobs", files=files), 422, "validation-error")
    assert body["field"] == "background"
    assert_nothing_stored(client)


def test_a_sequence_over_the_image_limit_is_refused_naming_it(client) -> None:
    count = client.settings.max_sequence_images + 1
    files = [("foreground", (f"{k}.png", image_bytes(seed=k), "image/png")) for k in range(count)]
    body = assert_problem(client.post("/v1/jobs", files=files), 422, "limit-exceeded")
    assert (body["field"], body["limit"]) == ("foreground", "max_sequence_images")
    assert body["limit_value"] == count - 1
    assert_nothing_stored(client)


@pytest.mark.parametrize(
    ("spec", "slug", "field", "words"),
    [
        ({"steps": [{}, {}, {}]}, "validation-error", "steps", "3 entries but the sequence has 2"),
        ({"steps": [{"lead": 2}]}, "validation-error", "steps", "unknown spec field(s): lead"),
        ({"steps": [{}, {"frames": 1}]}, "validation-error", "steps", "steps[1]: frames must"),
        ({"frames": 1000, "hold": 1000}, "limit-exceeded", "frames", "2 images = 4000 frames"),
        ({"background_color": "transparent"}, "validation-error", "background_color", "mov, "),
        ({"codec": "av1", "crf": 70}, "validation-error", "crf", "0..63"),
        ({"format": "gif", "preset": "fast"}, "validation-error", "preset", "takes none"),
    ],
)
def test_a_bad_sequence_or_encoding_is_422_naming_the_field(
    client, spec, slug, field, words
) -> None:
    files = [
        ("foreground", ("a.png", image_bytes(), "image/png")),
        ("foreground", ("b.png", image_bytes(seed=1), "image/png")),
    ]
    response = client.post("/v1/jobs", files=files, data={"spec": json.dumps(spec)})
    body = assert_problem(response, 422, slug)
    assert body["field"] == field and words in body["detail"], body
    assert_nothing_stored(client)


def test_parts_of_the_wrong_kind_are_refused(client) -> None:
    # No file name: a text field in the multipart body.
    as_text = client.post("/v1/jobs", files={"foreground": (None, b"a.png")})
    assert assert_problem(as_text, 422, "validation-error")["field"] == "foreground"
    spec_file = client.post(
        "/v1/jobs",
        files={
            "foreground": ("a.png", image_bytes(), "image/png"),
            "spec": ("spec.json", b"{}", "application/json"),
        },
    )
    assert assert_problem(spec_file, 422, "validation-error")["field"] == "spec"


# -- bad specs ------------------------------------------------------------------------------


@pytest.mark.parametrize("text", ["{", "not json", '{"frames": }', "[1, 2]", '"text"', "3"])
def test_spec_that_is_not_a_json_object(client, text: str) -> None:
    body = assert_problem(submit(client, text), 422, "validation-error")
    assert body["field"] == "spec"


def test_unknown_spec_fields_are_all_named(client) -> None:
    body = assert_problem(
        submit(client, {"frames": 5, "colour": "red", "speed": 2}), 422, "unknown-spec-field"
    )
    assert sorted(e["field"] for e in body["errors"]) == ["colour", "speed"]
    assert_nothing_stored(client)


@pytest.mark.parametrize(
    ("spec", "field"),
    [
        ({"frames": 1}, "frames"),
        ({"frames": "24"}, "frames"),
        ({"frames": 2.5}, "frames"),
        ({"hold": -1}, "hold"),
        ({"lead": True}, "lead"),
        ({"fps": 0}, "fps"),
        ({"fps": 1000}, "fps"),
        ({"fps": "fast"}, "fps"),
        ({"axis": "diagonal"}, "axis"),
        ({"direction": "up"}, "direction"),
        ({"interpolation": "lanczos"}, "interpolation"),
        ({"composite": "add"}, "composite"),
        ({"fit": "fill"}, "fit"),
        ({"easing": "bounce"}, "easing"),
        ({"sign": 2}, "sign"),
        ({"axis": "vertical", "edge": "top"}, "edge"),
        ({"angles": [90, 120]}, "angles"),
        ({"angles": []}, "angles"),
        ({"angles": ["a"]}, "angles"),
        ({"background_color": "not-a-colour"}, "background_color"),
        ({"background_color": [1, 2]}, "background_color"),
        ({"width": 100}, "width"),
        ({"width": 0, "height": 10}, "width"),
        ({"format": "mkv"}, "format"),
        ({"thumbnail_width": 0}, "thumbnail_width"),
        ({"thumbnail_width": "big"}, "thumbnail_width"),
    ],
)
def test_bad_spec_value_names_its_field(client, spec: dict, field: str) -> None:
    body = assert_problem(submit(client, spec), 422, "validation-error")
    assert body["field"] == field
    assert body["errors"] == [{"field": field, "message": body["detail"]}]
    assert_nothing_stored(client)


@pytest.mark.parametrize("spec", [{"angles": 5}, {"angles": {"a": 1}}, {"edge": []}])
def test_spec_value_of_a_strange_kind_is_422_not_500(client, spec: dict) -> None:
    assert_problem(submit(client, spec), 422, "validation-error")


def test_idempotency_key_too_long(client) -> None:
    body = assert_problem(
        submit(client, headers={"Idempotency-Key": "k" * 257}), 422, "validation-error"
    )
    assert body["field"] == "Idempotency-Key"


# -- unknown ids, routes, queries -----------------------------------------------------------

JOB_PATHS = [
    "/v1/jobs/{id}",
    "/v1/jobs/{id}/events",
    "/v1/jobs/{id}/video",
    "/v1/jobs/{id}/thumbnails",
    "/v1/jobs/{id}/thumbnails/0",
    "/v1/jobs/{id}/sprite.jpg",
    "/v1/jobs/{id}/thumbnails.vtt",
]


BAD_IDS = ["0" * 32, "not-a-job", "A" * 32, "..%2F..%2Fetc", "0" * 31, "x" * 300]


@pytest.mark.parametrize("path", JOB_PATHS)
def test_unknown_or_malformed_job_id_is_404(client, path: str) -> None:
    for job_id in BAD_IDS:
        assert_problem(client.get(path.format(id=job_id)), 404, "not-found")


@pytest.mark.parametrize("job_id", ["0" * 32, "nope"])
def test_delete_unknown_job_is_404(client, job_id: str) -> None:
    assert_problem(client.delete(f"/v1/jobs/{job_id}"), 404, "not-found")


def test_unknown_route_is_404_problem(client) -> None:
    assert_problem(client.get("/v2/jobs"), 404, "not-found")
    assert_problem(client.get("/v1/nothing/here"), 404, "not-found")


@pytest.mark.parametrize(
    ("method", "path", "allow"),
    [
        ("PUT", "/v1/jobs", "GET, HEAD, POST"),
        ("PATCH", "/v1/jobs/" + "0" * 32, "DELETE, GET, HEAD"),
    ],
)
def test_wrong_method_is_405_problem(client, method: str, path: str, allow: str) -> None:
    response = client.request(method, path)
    assert_problem(response, 405, "method-not-allowed")
    assert sorted(response.headers["allow"].replace(" ", "").split(",")) == allow.replace(
        " ", ""
    ).split(",")


@pytest.mark.parametrize(
    ("query", "field"),
    [
        ("cursor=garbage", "cursor"),
        ("cursor=%00%01", "cursor"),
        ("limit=0", "limit"),
        ("limit=101", "limit"),
        ("limit=ten", "limit"),
        ("status=done", "status"),
    ],
)
def test_bad_list_query_is_422(client, query: str, field: str) -> None:
    body = assert_problem(client.get(f"/v1/jobs?{query}"), 422, "validation-error")
    assert body["field"] == field


def test_bad_thumbnail_index_is_not_a_500(client) -> None:
    job_id = submit(client).json()["id"]
    assert_problem(client.get(f"/v1/jobs/{job_id}/thumbnails/x"), 422, "validation-error")


# -- outages --------------------------------------------------------------------------------


def test_database_unreachable_is_503_with_retry_after(tmp_path: Path) -> None:
    with api_client(make_settings(tmp_path)) as c:
        # A real store on a database that cannot be opened (its folder does not exist).
        c.app.state.store = JobStore.from_url(f"sqlite:///{tmp_path}/missing/dir/jobs.db")
        response = c.get("/v1/jobs/" + "0" * 32)
        body = assert_problem(response, 503, "service-unavailable")
        assert int(response.headers["retry-after"]) > 0
        assert "database" in body["detail"]
        ready = assert_problem(c.get("/readyz"), 503, "service-unavailable")
        assert "database" in ready["checks"]
        assert c.get("/healthz").status_code == 200


def test_unexpected_error_is_a_500_problem_that_hides_the_internals(client) -> None:
    # A worker that recorded an output without its fields: the API cannot describe the job.
    job_id = submit(client).json()["id"]
    store = JobStore.from_url(client.settings.resolved_database_url)
    store.claim(job_id, "w1", 60)
    assert store.succeed(job_id, "w1", {"broken": True}, render_seconds=1.0)
    store.close()
    body = assert_problem(client.get(f"/v1/jobs/{job_id}"), 500, "internal-error")
    assert "KeyError" not in body["detail"] and "format" not in body["detail"]


def test_queue_unreachable_fails_readiness_but_jobs_are_still_accepted(client_with) -> None:
    # Nothing listens on port 1: the Redis queue refuses every connection.
    c = client_with(queue_url="redis://127.0.0.1:1/0")
    body = assert_problem(c.get("/readyz"), 503, "service-unavailable")
    assert set(body["checks"]) == {"queue"}
    # The row is the source of truth: the job is queued and the sweeper will enqueue it.
    response = submit(c)
    assert response.status_code == 202
    assert c.get(response.headers["location"]).json()["status"] == "queued"
    metrics = c.get("/metrics").text
    assert "overture_queue_up 0" in metrics and "overture_queue_depth" not in metrics


_JSON = st.recursive(
    st.none()
    | st.booleans()
    | st.integers(min_value=-(10**20), max_value=10**20)
    | st.floats(allow_nan=True, allow_infinity=True)
    | st.text(max_size=12),
    lambda children: (
        st.lists(children, max_size=4) | st.dictionaries(st.text(max_size=6), children, max_size=3)
    ),
    max_leaves=8,
)


@settings(max_examples=150, deadline=None)
@given(st.dictionaries(st.sampled_from(sorted(JobSpec.model_fields)), _JSON, max_size=4))
def test_any_json_spec_is_accepted_or_refused_with_a_422(spec: dict) -> None:
    try:
        parse_spec(json.dumps(spec))
    except ServiceError as exc:
        assert exc.status == 422 and exc.slug == "validation-error"
        assert exc.extensions["field"] in (*JobSpec.model_fields, "spec")


@pytest.mark.parametrize(
    ("spec", "errors"),
    [
        # Each field is checked with the ones it depends on: the crf range is the codec's, the
        # codecs the format's (before the fix: "codec for mp4 ...; got 'vp9'", "crf for h264").
        (
            {"format": "webm", "codec": "vp9", "crf": 64},
            [("crf", "crf for vp9 must be an integer 0..63 (default 32), got 64")],
        ),
        (
            {"format": "mp4", "codec": "av1", "crf": 64, "preset": "14", "frames": 1},
            [
                ("crf", "crf for av1 must be an integer 0..63 (default 32), got 64"),
                ("preset", "preset for av1 must be one of"),
                ("frames", ""),
            ],
        ),
        ({"format": "gif", "codec": "h264"}, [("codec", "codec for gif must be one of gif")]),
    ],
)
def test_encoding_fields_are_checked_with_their_format_and_codec(spec, errors) -> None:
    with pytest.raises(ServiceError) as caught:
        parse_spec(json.dumps(spec))
    found = [(e["field"], e["message"]) for e in caught.value.extensions["errors"]]
    assert sorted(f for f, _ in found) == sorted(f for f, _ in errors), found
    for field, start in errors:
        assert dict(found)[field].startswith(start), found
