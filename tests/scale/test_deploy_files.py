"""The deployment files name what the code really reads: commands, ports, variables, volumes.

Docker does not run on the test machine, so these tests read Dockerfile and compose.yaml and
hold every name in them against the real argparse parser (``service.cli.build_parser``), the
real ``Settings`` fields and each other. Drift (a renamed flag, a typo in a variable, the
files volume mounted where the code does not look) fails here instead of in production.
"""

from __future__ import annotations

import ast
import fnmatch
import json
import os
import re
import shlex
import subprocess
import sys
import tomllib
import urllib.parse
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import yaml

from service.cli import build_parser
from service.settings import Settings

from .conftest import REDIS_HOST, REDIS_PORT, free_port

REPO = Path(__file__).resolve().parents[2]
PREFIX = "OVERTURE_"
APP_SERVICES = ("api", "worker")


# -- reading the files -----------------------------------------------------------------------


@dataclass(frozen=True)
class Instruction:
    stage: int
    keyword: str
    args: str


def dockerfile() -> list[Instruction]:
    """Instructions of the Dockerfile, continuation lines joined, comments dropped."""
    text = (REPO / "Dockerfile").read_text()
    logical: list[str] = []
    current = ""
    for raw in text.splitlines():
        line = raw.strip()
        if not current and (not line or line.startswith("#")):
            continue
        if line.startswith("#"):
            continue
        if line.endswith("\\"):
            current += line[:-1] + " "
            continue
        logical.append(current + line)
        current = ""
    assert not current, "the Dockerfile ends inside a continued line"
    instructions = []
    stage = -1
    for line in logical:
        keyword, _, args = line.partition(" ")
        keyword = keyword.upper()
        if keyword == "FROM":
            stage += 1
        instructions.append(Instruction(stage, keyword, args.strip()))
    return instructions


def final_stage() -> list[Instruction]:
    instructions = dockerfile()
    last = max(i.stage for i in instructions)
    return [i for i in instructions if i.stage == last]


def exec_form(args: str) -> list[str]:
    """CMD / HEALTHCHECK CMD in JSON exec form (a shell form would need a shell in the image
    and would not forward signals to the process)."""
    value = json.loads(args)
    assert isinstance(value, list) and all(isinstance(v, str) for v in value), args
    return value


def dockerfile_env() -> dict[str, str]:
    env: dict[str, str] = {}
    for instruction in final_stage():
        if instruction.keyword == "ENV":
            for pair in shlex.split(instruction.args):
                name, sep, value = pair.partition("=")
                assert sep, f"use ENV name=value, not the legacy form: {instruction.args!r}"
                env[name] = value
    return env


def compose() -> dict[str, Any]:
    return yaml.safe_load((REPO / "compose.yaml").read_text())


def service_env(service: str) -> dict[str, str]:
    """What a container of ``service`` sees: the image's ENV, then compose's environment."""
    env = dict(dockerfile_env())
    raw = compose()["services"][service].get("environment", {})
    if isinstance(raw, list):
        raw = dict(item.split("=", 1) for item in raw)
    env.update({k: str(v) for k, v in raw.items()})
    return env


def settings_for(env: dict[str, str], monkeypatch: pytest.MonkeyPatch) -> Settings:
    """The real Settings, read from exactly these variables (validation errors surface)."""
    for name in list(os.environ):
        if name.startswith(PREFIX):
            monkeypatch.delenv(name)
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    return Settings()


def overture_command(service: str) -> list[str]:
    command = compose()["services"][service]["command"]
    if isinstance(command, str):
        command = shlex.split(command)
    return list(command)


def parse(command: list[str]) -> Any:
    """Run a command line through the real parser (argparse exits on an unknown flag)."""
    scripts = tomllib.loads((REPO / "pyproject.toml").read_text())["project"]["scripts"]
    assert command[0] in scripts, f"{command[0]!r} is not a console script of the project"
    try:
        return build_parser().parse_args(command[1:])
    except SystemExit as exc:
        raise AssertionError(f"the real parser rejects {command!r}") from exc


def settings_fields() -> set[str]:
    return {PREFIX + name.upper() for name in Settings.model_fields}


def overture_names(text: str) -> set[str]:
    return set(re.findall(r"\bOVERTURE_[A-Z0-9_]+\b", text))


# -- Dockerfile ------------------------------------------------------------------------------


def test_dockerfile_is_a_slim_multi_stage_image_run_by_a_non_root_user() -> None:
    instructions = dockerfile()
    bases = [i.args.split()[0] for i in instructions if i.keyword == "FROM"]
    assert len(bases) >= 2, "build and runtime stages"
    assert all(base == "python:3.11-slim" for base in bases), bases
    runtime = final_stage()
    copies = [i.args for i in runtime if i.keyword == "COPY"]
    assert any(c.startswith("--from=") for c in copies), "the runtime copies the built venv"
    users = [i.args for i in runtime if i.keyword == "USER"]
    assert users and users[-1] not in ("root", "0"), users
    # The user exists: it is created in the runtime stage.
    assert any(i.keyword == "RUN" and "useradd" in i.args and users[-1] in i.args for i in runtime)
    # No system ffmpeg: the one imageio-ffmpeg's wheel ships is used. Only the build stage
    # installs Debian packages (the C compiler for the kernel); the runtime has none.
    assert not any("ffmpeg" in i.args for i in instructions if "apt-get install" in i.args)
    assert not any(i.keyword == "RUN" and "apt-get" in i.args for i in runtime)


def test_dockerfile_command_and_health_check_use_the_real_cli_and_port(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    runtime = final_stage()
    (cmd,) = [exec_form(i.args) for i in runtime if i.keyword == "CMD"]
    assert parse(cmd).command == "serve"
    (health,) = [i.args for i in runtime if i.keyword == "HEALTHCHECK"]
    probe = exec_form(health[health.index("CMD") + 3 :].strip())
    assert probe[0] == "python", "a slim image has no curl: the interpreter probes"
    assert "/healthz" in probe[-1] and "curl" not in health
    ast.parse(probe[-1])  # the one-liner is valid Python
    port = settings_for(dockerfile_env(), monkeypatch).port
    exposed = {
        int(p.split("/")[0]) for i in runtime if i.keyword == "EXPOSE" for p in i.args.split()
    }
    assert exposed == {port}
    # The probe reads the port the server reads, so the two cannot disagree.
    assert "OVERTURE_PORT" in probe[-1] and str(port) in probe[-1]


def test_dockerfile_builds_the_kernel_ahead_of_time_for_a_portable_cpu() -> None:
    """The build stage compiles the kernel for a named x86-64 level, not the builder's own CPU
    (``host``), rebuilding even if a build came along; the runtime stage proves with a real
    render command that the ahead-of-time kernel is the one that runs."""
    (build,) = [i.args for i in dockerfile() if i.keyword == "RUN" and "build_kernels" in i.args]
    (command,) = re.findall(r"python -m engine\.build_kernels [^&|;]+", build)
    args = shlex.split(command)[3:]
    assert "--force" in args
    cpu = args[args.index("--cpu") + 1]
    assert cpu != "host" and cpu.startswith("x86-64"), cpu
    (run,) = [i.args for i in final_stage() if i.keyword == "RUN" and "overture render" in i.args]
    (line,) = re.findall(r"overture render [^|;&]+", run)
    assert parse(shlex.split(line)).command == "render"
    assert "kernel_build() == 'aot'" in run


def test_dockerfile_copies_only_what_the_package_needs_and_dockerignore_lets_it_through() -> None:
    patterns = [
        line.strip()
        for line in (REPO / ".dockerignore").read_text().splitlines()
        if line.strip() and not line.startswith("#")
    ]

    def sent(path: str) -> bool:
        # .dockerignore semantics: the last matching pattern wins; "!" re-includes.
        included = True
        for pattern in patterns:
            negate = pattern.startswith("!")
            body = pattern[1:] if negate else pattern
            body = body.rstrip("/")
            parts = Path(path).parts
            prefixes = ["/".join(parts[: k + 1]) for k in range(len(parts))]
            if any(fnmatch.fnmatchcase(p, body) for p in prefixes) or fnmatch.fnmatchcase(
                path, body
            ):
                included = negate
        return included

    sources = []
    for instruction in dockerfile():
        if instruction.keyword == "COPY" and not instruction.args.startswith("--from"):
            sources.extend(shlex.split(instruction.args)[:-1])
    assert sources, "the build stage copies the project"
    for source in sources:
        assert (REPO / source).exists(), source
        assert sent(source), f".dockerignore drops {source}, which the Dockerfile copies"
    for path in ("engine/spec.py", "service/migrate.py", "service/migrations/env.py"):
        assert sent(path), path
    for path in (".venv/bin/python", ".git/HEAD", "data/overture.db", "tests/scale/conftest.py"):
        assert not sent(path), f"{path} would be sent to the Docker build"


def test_installed_package_carries_migrations_and_front_end() -> None:
    """The image installs the project (not editable): Alembic's scripts and the static front
    end must be package data, or `overture migrate` / `GET /` break only in the image."""
    config = tomllib.loads((REPO / "pyproject.toml").read_text())
    patterns = config["tool"]["setuptools"]["package-data"]["service"]
    packaged = {p for pattern in patterns for p in (REPO / "service").glob(pattern) if p.is_file()}
    needed = [
        p
        for folder in ("migrations", "static")
        for p in (REPO / "service" / folder).rglob("*")
        if p.is_file() and "__pycache__" not in p.parts
    ]
    assert any(p.name == "env.py" for p in needed)
    missing = sorted(str(p.relative_to(REPO)) for p in needed if p not in packaged)
    assert not missing, f"not package data: {missing}"


# -- compose.yaml ----------------------------------------------------------------------------


def test_compose_has_the_services_and_workers_scale() -> None:
    services = compose()["services"]
    assert {"api", "worker", "postgres", "redis"} <= set(services)
    worker = services["worker"]
    # `--scale worker=N` needs no fixed name and no published port on the worker.
    assert "container_name" not in worker and "ports" not in worker
    api, worker = services["api"], services["worker"]
    assert api["image"] == worker["image"], "one image for API and workers"


def test_compose_commands_exist_in_the_real_parser() -> None:
    api = parse(overture_command("api"))
    assert api.command == "api"
    worker = parse(overture_command("worker"))
    assert worker.command == "worker"
    for name, service in compose()["services"].items():
        if str(service.get("image", "")).startswith("overture"):
            assert parse(overture_command(name)).command in ("api", "worker", "migrate", "serve")


def test_compose_api_port_is_the_published_and_health_checked_port(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    services = compose()["services"]
    args = parse(overture_command("api"))
    settings = settings_for(service_env("api"), monkeypatch)
    port = getattr(args, "port", None) or settings.port
    host = getattr(args, "host", None) or settings.host
    assert host == "0.0.0.0", "inside a container the API must listen beyond loopback"
    published = [str(p) for p in services["api"]["ports"]]
    assert any(p.split(":")[-1].split("/")[0] == str(port) for p in published), published
    health = services["api"]["healthcheck"]["test"]
    probe = health if isinstance(health, str) else " ".join(health)
    assert f":{port}/healthz" in probe
    ast.parse(health[-1])


def test_compose_variables_are_settings_fields(monkeypatch: pytest.MonkeyPatch) -> None:
    text = (REPO / "compose.yaml").read_text() + (REPO / "Dockerfile").read_text()
    names = overture_names(text)
    assert names, "the deployment is configured through OVERTURE_* variables"
    unknown = names - settings_fields()
    assert not unknown, f"not read by service/settings.py: {sorted(unknown)}"
    pg = compose()["services"]["postgres"]["environment"]
    for service in APP_SERVICES:
        settings = settings_for(service_env(service), monkeypatch)
        # The URLs reach the compose services by name, with the credentials postgres gets.
        database = urllib.parse.urlsplit(settings.resolved_database_url)
        assert database.scheme == "postgresql+psycopg"
        assert (database.hostname, database.port) == ("postgres", 5432)
        assert (database.username, database.password) == (
            pg["POSTGRES_USER"],
            pg["POSTGRES_PASSWORD"],
        )
        assert database.path == f"/{pg['POSTGRES_DB']}"
        queue = urllib.parse.urlsplit(settings.resolved_queue_url)
        assert (queue.scheme, queue.hostname, queue.port) == ("redis", "redis", 6379)


def test_compose_storage_is_the_minio_bucket_and_nothing_else_is_shared(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """api and worker keep inputs and outputs in the bucket minio-init creates, reach MinIO by
    its service name with the credentials MinIO is given, hand out presigned URLs on the port
    MinIO publishes, and share no volume: each has its own scratch folder in the image."""
    spec = compose()
    services = spec["services"]
    minio = services["minio"]
    assert minio["image"].split(":")[0] == "minio/minio"
    init = services["minio-init"]
    assert init["image"].split(":")[0] == "minio/mc"
    assert init["depends_on"]["minio"]["condition"] == "service_healthy"
    script = " ".join(init["command"]) if isinstance(init["command"], list) else init["command"]
    (alias_url, user, password) = re.search(r"mc alias set \S+ (\S+) (\S+) (\S+)", script).groups()
    buckets = re.findall(r"mc mb (?:--ignore-existing )?\S+?/(\S+)", script)
    assert buckets, script
    root = minio["environment"]
    assert (user, password) == (root["MINIO_ROOT_USER"], root["MINIO_ROOT_PASSWORD"])
    minio_port = 9000  # `minio server` listens on :9000 unless --address says otherwise
    assert "--address" not in minio["command"]
    assert urllib.parse.urlsplit(alias_url).port == minio_port
    published = {str(p).split(":")[-1]: str(p).split(":")[0] for p in minio["ports"]}
    for service in APP_SERVICES:
        env = service_env(service)
        settings = settings_for(env, monkeypatch)
        assert settings.storage_kind == "s3", service
        assert settings.storage_url is not None
        bucket = urllib.parse.urlsplit(settings.storage_url).netloc
        assert bucket in buckets, f"{service} uses {bucket!r}, minio-init creates {buckets}"
        endpoint = urllib.parse.urlsplit(settings.s3_endpoint_url or "")
        assert (endpoint.hostname, endpoint.port) == ("minio", minio_port)
        assert (env["AWS_ACCESS_KEY_ID"], env["AWS_SECRET_ACCESS_KEY"]) == (user, password)
        public = urllib.parse.urlsplit(settings.s3_public_endpoint_url or "")
        assert public.hostname == "localhost" and published.get(str(minio_port)) == str(
            public.port
        ), "presigned URLs name the port MinIO publishes"
        depends = services[service]["depends_on"]
        assert depends["minio-init"]["condition"] == "service_completed_successfully"
        assert not services[service].get("volumes"), f"{service} shares no folder"
        # The image makes the scratch folder (owned by its user).
        run = " ".join(i.args for i in final_stage() if i.keyword == "RUN")
        assert str(settings.scratch_path) in run
    assert "objects" in spec["volumes"] and "objects:/data" in minio["volumes"]


def test_compose_waits_for_healthy_dependencies() -> None:
    services = compose()["services"]
    for name in APP_SERVICES:
        depends = services[name]["depends_on"]
        for server in ("postgres", "redis"):
            assert depends[server]["condition"] == "service_healthy", (name, server)
        for dependency, rule in depends.items():
            if rule["condition"] == "service_healthy":
                assert "healthcheck" in services[dependency], dependency
        assert "healthcheck" in services[name], name
        if not parse(overture_command(name)).migrate:
            # --no-migrate is only right after a one-shot `overture migrate` has finished.
            migrators = [
                dep
                for dep, rule in depends.items()
                if rule["condition"] == "service_completed_successfully"
                and str(services[dep].get("image", "")).startswith("overture")
                and parse(overture_command(dep)).command == "migrate"
            ]
            assert migrators, f"{name} skips migrations but waits for no `overture migrate`"


@pytest.mark.scale
def test_worker_health_check_passes_against_real_servers_and_fails_without(
    pg_schema: Any, queue_name: str, redis_client: Any, s3_env: dict[str, str]
) -> None:
    """The worker's probe is real code: run it against this machine's servers (and moto's S3
    server for MinIO), then against a port where nothing listens: the queue's, then the
    storage's."""
    test = compose()["services"]["worker"]["healthcheck"]["test"]
    assert test[:3] == ["CMD", "python", "-c"], test
    env = {k: v for k, v in os.environ.items() if not k.startswith(PREFIX)}
    env.update(service_env("worker"))
    env.update(
        OVERTURE_DATABASE_URL=pg_schema.sqlalchemy_url(),
        OVERTURE_QUEUE_URL=f"redis://{REDIS_HOST}:{REDIS_PORT}/0",
        OVERTURE_QUEUE_NAME=queue_name,
        **s3_env,
    )
    # In the image `python` is the venv's; here it is this interpreter.
    probe = [sys.executable, *test[2:]]
    ok = subprocess.run(probe, env=env, cwd=REPO, capture_output=True, timeout=60)
    assert ok.returncode == 0, ok.stderr.decode(errors="replace")
    queue_url = env["OVERTURE_QUEUE_URL"]
    env["OVERTURE_QUEUE_URL"] = f"redis://127.0.0.1:{free_port()}/0"
    down = subprocess.run(probe, env=env, cwd=REPO, capture_output=True, timeout=60)
    assert down.returncode != 0, "the probe must fail when the queue is unreachable"
    env["OVERTURE_QUEUE_URL"] = queue_url
    env["OVERTURE_S3_ENDPOINT_URL"] = f"http://127.0.0.1:{free_port()}"
    gone = subprocess.run(probe, env=env, cwd=REPO, capture_output=True, timeout=60)
    assert gone.returncode != 0, "the probe must fail when the storage is unreachable"


# -- README ----------------------------------------------------------------------------------


def readme_section() -> str:
    text = (REPO / "README.md").read_text()
    match = re.search(r"^## Scaling out\n(.*?)(?=^## |\Z)", text, flags=re.M | re.S)
    assert match, "README.md has a 'Scaling out' section"
    return match.group(1)


def test_readme_section_gives_the_commands() -> None:
    section = readme_section()
    for needle in ("docker compose up", "--scale worker=", "overture api", "overture worker"):
        assert needle in section, needle
    commands = []
    for block in re.findall(r"```(?:sh|bash|console)?\n(.*?)```", section, flags=re.S):
        for line in block.splitlines():
            words = shlex.split(line.strip().lstrip("$ "), comments=True)
            # Leading VAR=value assignments are the shell's, not the parser's.
            while words and re.match(r"^[A-Z_][A-Z0-9_]*=", words[0]):
                words.pop(0)
            if words and words[0] == "overture":
                commands.append(words)
    assert {c[1] for c in commands} >= {"api", "worker", "migrate"}, commands
    for command in commands:
        parse(command)
    unknown = overture_names(section) - settings_fields()
    assert not unknown, f"README names settings that do not exist: {sorted(unknown)}"
