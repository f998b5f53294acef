"""The Kubernetes manifests (deploy/kubernetes/) are valid and name what the code reads.

Every core object is validated offline by ``kubernetes-validate`` (its bundled schemas,
strict: an unknown field fails). kubernetes-validate has no schemas of custom resources, so
KEDA's ScaledObject and TriggerAuthentication are validated with JSON Schemas of their own
(tests/scale/schemas/, written from KEDA's CRD reference, strict too). Then, as
test_deploy_files.py does for compose: each container's command goes through the real
argparse parser, its environment builds the real Settings, the probes and ports agree with
the CLI's port, the workers' grace period with ``OVERTURE_SHUTDOWN_SECONDS``, and KEDA's
query runs against a real job table.
"""

from __future__ import annotations

import json
import os
import re
import urllib.parse
from pathlib import Path
from typing import Any

import jsonschema
import kubernetes_validate
import psycopg
import pytest
import yaml

from service.migrate import upgrade
from service.settings import Settings
from service.store import JobStore

from .test_deploy_files import PREFIX, parse, settings_fields

REPO = Path(__file__).resolve().parents[2]
MANIFESTS = REPO / "deploy" / "kubernetes"
SCHEMAS = Path(__file__).resolve().parent / "schemas"
KUBERNETES_VERSION = "1.30"
CUSTOM_KINDS = {"ScaledObject", "TriggerAuthentication"}


def manifests() -> list[dict[str, Any]]:
    docs = []
    for path in sorted(MANIFESTS.glob("*.yaml")):
        for doc in yaml.safe_load_all(path.read_text()):
            if doc is not None:
                doc["__file__"] = path.name
                docs.append(doc)
    return docs


def objects(kind: str) -> dict[str, dict[str, Any]]:
    return {d["metadata"]["name"]: d for d in manifests() if d["kind"] == kind}


def without_file(doc: dict[str, Any]) -> dict[str, Any]:
    return {k: v for k, v in doc.items() if k != "__file__"}


def deployment_container(name: str) -> dict[str, Any]:
    (container,) = objects("Deployment")[name]["spec"]["template"]["spec"]["containers"]
    return container


def container_env(container: dict[str, Any]) -> dict[str, str]:
    """What the container sees: its envFrom ConfigMaps and Secrets, then its env."""
    maps, secrets = objects("ConfigMap"), objects("Secret")
    env: dict[str, str] = {}
    for source in container.get("envFrom", []):
        if "configMapRef" in source:
            env.update(maps[source["configMapRef"]["name"]]["data"])
        if "secretRef" in source:
            env.update(secrets[source["secretRef"]["name"]]["stringData"])
    env.update({item["name"]: item["value"] for item in container.get("env", [])})
    return env


def settings_of(env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Settings:
    for name in list(os.environ):
        if name.startswith(PREFIX):
            monkeypatch.delenv(name)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    return Settings()


def test_every_manifest_is_valid_against_offline_schemas() -> None:
    docs = manifests()
    kinds = {d["kind"] for d in docs}
    assert {"Deployment", "Service", "Job", "ConfigMap", "Secret", "ScaledObject"} <= kinds
    for doc in docs:
        body = without_file(doc)
        if doc["kind"] in CUSTOM_KINDS:
            group, version = doc["apiVersion"].split("/")
            schema = json.loads(
                (
                    SCHEMAS / f"{doc['kind'].lower()}-{group.split('.')[0]}-{version}.json"
                ).read_text()
            )
            jsonschema.Draft202012Validator(schema).validate(body)
        else:
            kubernetes_validate.validate(body, KUBERNETES_VERSION, strict=True)


def test_the_schemas_refuse_a_mistake() -> None:
    """Neither check is a formality: a misspelt field or a missing target fails, in a core
    object (kubernetes-validate, strict) and in KEDA's (the local schema)."""
    api = json.loads(json.dumps(without_file(objects("Deployment")["overture-api"])))
    api["spec"]["template"]["spec"]["containers"][0]["readinessProbes"] = {}
    with pytest.raises(kubernetes_validate.ValidationError):
        kubernetes_validate.validate(api, KUBERNETES_VERSION, strict=True)
    (scaled,) = objects("ScaledObject").values()
    schema = json.loads((SCHEMAS / "scaledobject-keda-v1alpha1.json").read_text())
    wrong = json.loads(json.dumps(without_file(scaled)))
    wrong["spec"]["maxReplicas"] = wrong["spec"].pop("maxReplicaCount")
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(wrong, schema)
    wrong = json.loads(json.dumps(without_file(scaled)))
    del wrong["spec"]["scaleTargetRef"]["name"]
    with pytest.raises(jsonschema.ValidationError):
        jsonschema.validate(wrong, schema)


def test_commands_and_variables_are_the_real_cli_and_settings(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    containers = [
        c
        for kind in ("Deployment", "Job")
        for obj in objects(kind).values()
        for c in obj["spec"]["template"]["spec"]["containers"]
    ]
    assert len(containers) == 3
    commands = {parse(c["command"] + c.get("args", [])).command for c in containers}
    assert commands == {"api", "worker", "migrate"}
    text = "".join(p.read_text() for p in MANIFESTS.glob("*.yaml"))
    names = set(re.findall(r"\bOVERTURE_[A-Z0-9_]+\b", text))
    unknown = names - settings_fields()
    assert not unknown, f"not read by service/settings.py: {sorted(unknown)}"
    for container in containers:
        env = container_env(container)
        settings = settings_of(env, monkeypatch)
        database = urllib.parse.urlsplit(settings.resolved_database_url)
        assert database.scheme == "postgresql+psycopg", "the job table is PostgreSQL"
        assert settings.resolved_queue_url.startswith("redis://")
        assert settings.storage_kind == "s3", "pods share no folder: objects in a bucket"
        assert {"AWS_ACCESS_KEY_ID", "AWS_SECRET_ACCESS_KEY"} <= set(env)


def test_api_probes_port_and_service_agree_with_the_cli(monkeypatch: pytest.MonkeyPatch) -> None:
    container = deployment_container("overture-api")
    args = parse(container["command"])
    settings = settings_of(container_env(container), monkeypatch)
    port = args.port or settings.port
    assert (args.host or settings.host) == "0.0.0.0"
    (declared,) = container["ports"]
    assert declared["containerPort"] == port
    readiness, liveness = container["readinessProbe"], container["livenessProbe"]
    assert readiness["httpGet"]["path"] == "/readyz"
    assert liveness["httpGet"]["path"] == "/healthz"
    for probe in (readiness, liveness):
        assert probe["httpGet"]["port"] in (declared["name"], port)
    service = objects("Service")["overture-api"]
    pod_labels = objects("Deployment")["overture-api"]["spec"]["template"]["metadata"]["labels"]
    assert service["spec"]["selector"].items() <= pod_labels.items()
    (service_port,) = service["spec"]["ports"]
    assert service_port["targetPort"] in (declared["name"], port)


@pytest.mark.parametrize("name", ["overture-api", "overture-worker"])
def test_pods_stop_gracefully_and_keep_scratch_to_themselves(
    name: str, monkeypatch: pytest.MonkeyPatch
) -> None:
    deployment = objects("Deployment")[name]
    pod = deployment["spec"]["template"]["spec"]
    settings = settings_of(container_env(deployment_container(name)), monkeypatch)
    # Every process is gone within shutdown_seconds of SIGTERM (tests/service/test_shutdown.py):
    # a grace period at least that, with a margin, means Kubernetes never SIGKILLs a render.
    grace = pod["terminationGracePeriodSeconds"]
    assert settings.shutdown_seconds + 5 <= grace <= settings.shutdown_seconds + 60
    assert (
        deployment["spec"]["selector"]["matchLabels"].items()
        <= (pod_labels := deployment["spec"]["template"]["metadata"]["labels"]).items()
    ), pod_labels
    volumes = {v["name"]: v for v in pod.get("volumes", [])}
    assert all("emptyDir" in v for v in volumes.values()), "no volume shared between pods"
    (mount,) = deployment_container(name)["volumeMounts"]
    assert Path(mount["mountPath"]) == settings.scratch_path
    assert "emptyDir" in volumes[mount["name"]]


def test_keda_scales_the_worker_deployment_on_the_job_table(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    (scaled,) = objects("ScaledObject").values()
    assert scaled["spec"]["scaleTargetRef"]["name"] in objects("Deployment")
    assert scaled["spec"]["scaleTargetRef"]["name"] == "overture-worker"
    (trigger,) = scaled["spec"]["triggers"]
    assert trigger["type"] == "postgresql", "the job table, not Redis"
    auth = objects("TriggerAuthentication")[trigger["authenticationRef"]["name"]]
    (ref,) = auth["spec"]["secretTargetRef"]
    assert ref["parameter"] == "connection"
    connection = objects("Secret")[ref["name"]]["stringData"][ref["key"]]
    assert connection.startswith("postgresql://"), "libpq's spelling, not SQLAlchemy's"
    worker = container_env(deployment_container("overture-worker"))
    database = urllib.parse.urlsplit(settings_of(worker, monkeypatch).resolved_database_url)
    keda = urllib.parse.urlsplit(connection)
    assert (keda.hostname, keda.port, keda.path) == (
        database.hostname,
        database.port,
        database.path,
    )
    # One pod per OVERTURE_WORKERS jobs: each pod renders that many at once.
    assert float(trigger["metadata"]["targetQueryValue"]) == int(worker["OVERTURE_WORKERS"])


@pytest.mark.scale
def test_keda_query_counts_the_jobs_that_need_a_worker(pg_schema: Any) -> None:
    """KEDA's query, run on a real job table (migrated by our code, rows written by the store):
    queued and running jobs count, finished ones do not."""
    (scaled,) = objects("ScaledObject").values()
    query = scaled["spec"]["triggers"][0]["metadata"]["query"]
    store = JobStore.from_url(pg_schema.sqlalchemy_url())
    try:
        upgrade(store.engine)
        ids = [
            store.create(
                {"frames": 2},
                {"foreground": "inputs/foreground.png"},
                frames_total=2,
                max_attempts=3,
            )[0].id
            for _ in range(5)
        ]
        with psycopg.connect(pg_schema.libpq_url()) as conn:
            assert conn.execute(query).fetchone() == (5,)
        assert store.claim(ids[0], "w:1:a", 60) is not None
        assert store.claim(ids[1], "w:1:b", 60) is not None
        assert store.succeed(ids[1], "w:1:b", {"format": "gif"}, render_seconds=0.1)
        assert store.cancel(ids[2])
        with psycopg.connect(pg_schema.libpq_url()) as conn:
            (count,) = conn.execute(query).fetchone() or (None,)
        assert count == 3  # two queued, one running
        age = store.oldest_queued_age()
        assert age is not None and 0 <= age < 60
    finally:
        store.close()
