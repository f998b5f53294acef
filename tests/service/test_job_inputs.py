"""A job's stored inputs (GET /v1/jobs/{id}/inputs/{role}) and the format list (GET
/v1/formats), in-process against the real app and worker (issue 14: "Edit these settings"
brings the images back from the service; the form offers only what a format allows).

The inputs answer the bytes as uploaded, with their Content-Type and the client's file name;
another key's job, an unknown id or role, a canceled job and a job past its retention are a
404 problem+json; a signed link of scope ``inputs`` opens them without a key.
"""

from __future__ import annotations

from api_helpers import assert_problem, image_bytes, run_worker, submit
from waiting import wait_for

from engine.media.formats import CODECS, FILE_FORMATS, OUTPUT_FORMATS
from service.keys import KeyStore
from service.store import JobStore
from service.sweeper import expire_jobs


def roles_of(job: dict) -> dict[str, dict]:
    return {item["role"]: item for item in job["inputs"]}


def test_the_inputs_are_listed_and_answer_the_uploaded_bytes(client) -> None:
    foreground = image_bytes(40, 30, seed=1)
    background = image_bytes(40, 30, "JPEG", seed=2)
    files = {
        "foreground": ("chelsea.png", foreground, "image/png"),
        "background": ("street.jpg", background, "image/jpeg"),
    }
    job = client.post("/v1/jobs", files=files, data={"spec": '{"frames": 3}'}).json()
    listed = roles_of(job)
    assert list(listed) == ["foreground", "background"]
    assert listed["foreground"]["name"] == "chelsea.png"
    assert listed["background"]["link"] == f"/v1/jobs/{job['id']}/inputs/background"
    got = client.get(listed["foreground"]["link"])
    assert got.status_code == 200
    assert got.content == foreground
    assert got.headers["content-type"] == "image/png"
    assert got.headers["content-disposition"] == 'inline; filename="chelsea.png"'
    back = client.get(listed["background"]["link"])
    assert back.content == background
    assert back.headers["content-type"] == "image/jpeg"
    assert back.headers["content-disposition"] == 'inline; filename="street.jpg"'
    # Still there once the job succeeded (until its retention ends).
    assert run_worker(client, job["id"]) == "succeeded"
    done = client.get(f"/v1/jobs/{job['id']}").json()
    assert list(roles_of(done)) == ["foreground", "background"]
    assert client.get(listed["foreground"]["link"]).content == foreground


def test_a_sequence_lists_each_image_in_order(client) -> None:
    parts = [image_bytes(24, 16, seed=k) for k in range(3)]
    files = [("foreground", (f"step-{k}.png", data, "image/png")) for k, data in enumerate(parts)]
    job = client.post("/v1/jobs", files=files, data={"spec": '{"frames": 2}'}).json()
    listed = roles_of(job)
    assert list(listed) == ["foreground", "sequence-1", "sequence-2"]
    assert [item["name"] for item in job["inputs"]] == ["step-0.png", "step-1.png", "step-2.png"]
    for item, data in zip(job["inputs"], parts, strict=True):
        assert client.get(item["link"]).content == data
    assert_problem(client.get(f"/v1/jobs/{job['id']}/inputs/sequence-3"), 404, "not-found")


def test_a_name_outside_ascii_is_given_as_filename_star(client) -> None:
    job = submit(client, {"frames": 2}, filename="café 1.png").json()
    answer = client.get(f"/v1/jobs/{job['id']}/inputs/foreground")
    assert answer.headers["content-disposition"] == "inline; filename*=utf-8''caf%C3%A9%201.png"


def test_unknown_job_role_or_missing_background_is_404_problem(client) -> None:
    job = submit(client, {"frames": 2}).json()
    assert_problem(client.get(f"/v1/jobs/{'0' * 32}/inputs/foreground"), 404, "not-found")
    assert_problem(client.get(f"/v1/jobs/{job['id']}/inputs/background"), 404, "not-found")
    refused = client.get(f"/v1/jobs/{job['id']}/inputs/sequence-01")
    assert 400 <= refused.status_code < 500
    assert refused.headers["content-type"].startswith("application/problem+json")


def test_a_canceled_jobs_inputs_are_404_and_no_longer_listed(client) -> None:
    job = submit(client, {"frames": 2}).json()
    link = f"/v1/jobs/{job['id']}/inputs/foreground"
    assert client.get(link).status_code == 200
    assert client.delete(f"/v1/jobs/{job['id']}").status_code == 202
    body = assert_problem(client.get(link), 404, "not-found")
    assert "canceled" in body["detail"]
    assert client.get(f"/v1/jobs/{job['id']}").json()["inputs"] == []


def test_inputs_past_retention_are_404(client) -> None:
    job = submit(client, {"frames": 2, "retention_seconds": 1}).json()
    assert run_worker(client, job["id"]) == "succeeded"
    link = f"/v1/jobs/{job['id']}/inputs/foreground"
    assert client.get(link).status_code == 200
    wait_for(lambda: client.get(link).status_code == 404, timeout=10, what="the inputs to expire")
    store = JobStore.from_url(client.settings.resolved_database_url)
    assert expire_jobs(store, client.settings) == [job["id"]]
    assert_problem(client.get(link), 404, "not-found")
    assert client.get(f"/v1/jobs/{job['id']}").json()["inputs"] == []


def test_another_keys_inputs_are_404_and_a_signed_link_needs_no_key(client_with) -> None:
    client = client_with(auth="required")
    keys = KeyStore(JobStore.from_url(client.settings.resolved_database_url).engine)
    owner = {"Authorization": f"Bearer {keys.create('a').key}"}
    other = {"Authorization": f"Bearer {keys.create('b').key}"}
    data = image_bytes(30, 20, seed=5)
    job = submit(client, {"frames": 2}, foreground=data, headers=owner).json()
    link = f"/v1/jobs/{job['id']}/inputs/foreground"
    assert client.get(link, headers=owner).content == data
    assert_problem(client.get(link, headers=other), 404, "not-found")
    assert_problem(client.get(link), 401, "unauthorized")
    (item,) = job["inputs"]
    assert item["signed_link"].startswith(link + "?expires=")
    assert client.get(item["signed_link"]).content == data
    assert job["signed_links"]["inputs"].startswith(f"/v1/jobs/{job['id']}/inputs/{{role}}?")
    # A signed link of another scope opens no input.
    events = job["signed_links"]["events"]
    query = events.split("?", 1)[1]
    assert_problem(client.get(f"{link}?{query}"), 403, "forbidden")


def test_the_format_list_is_the_engines_table_and_needs_no_key(client_with) -> None:
    client = client_with(auth="required")
    answer = client.get("/v1/formats")
    assert answer.status_code == 200
    items = {item["name"]: item for item in answer.json()["items"]}
    assert list(items) == list(FILE_FORMATS)
    for name, item in items.items():
        kind = OUTPUT_FORMATS[name]
        assert [c["name"] for c in item["codecs"]] == list(kind.codecs)
        assert item["alpha"] == kind.alpha
        assert item["media_type"] == kind.media_type
        for codec in item["codecs"]:
            engine = CODECS[codec["name"]]
            crf = codec["crf"]
            assert (crf and (crf["min"], crf["max"], crf["default"])) == (engine.crf or None)
            assert codec["presets"] == list(engine.presets)
            assert codec["default_preset"] == engine.preset
    assert items["mp4"]["codecs"][0]["crf"] == {"min": 0, "max": 51, "default": 20}
    assert items["gif"]["max_fps"] == 50
    assert items["webm"]["codecs"][0]["presets"] == []


def test_the_format_list_names_what_the_service_accepts(client) -> None:
    """Every codec, crf bound and preset the list offers is one a job is accepted with, and
    one past a listed crf range is refused on the same field."""
    for item in client.get("/v1/formats").json()["items"]:
        for codec in item["codecs"]:
            spec: dict = {"frames": 2, "format": item["name"], "codec": codec["name"]}
            if codec["crf"]:
                spec["crf"] = codec["crf"]["max"]
            if codec["presets"]:
                spec["preset"] = codec["presets"][-1]
            assert submit(client, spec).status_code == 202, spec
            if codec["crf"]:
                over = {**spec, "crf": codec["crf"]["max"] + 1}
                body = assert_problem(submit(client, over), 422, "validation-error")
                assert body["errors"][0]["field"] == "crf"
