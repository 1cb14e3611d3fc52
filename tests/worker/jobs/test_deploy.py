"""The deployment files, checked without a Docker engine: they parse, and the commands and
variables they use are the CLI's own (the compose worker's command is run here for real)."""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest
import typer.main
import yaml  # type: ignore[import-untyped]
from sqlalchemy.engine import Engine

from mocap_cli.app import app
from mocap_db import make_engine
from tests.support.jobs import REDIS_URL, wait_for
from tests.support.paths import PROJECT_ROOT
from worker.jobs import store
from worker.jobs.bench import stop_process
from worker.jobs.dramatiq_backend import DramatiqEnqueuer
from worker.jobs.models import JobStatus

COMPOSE = PROJECT_ROOT / "docker-compose.yml"
DOCKERFILE = PROJECT_ROOT / "Dockerfile"


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    data = yaml.safe_load(COMPOSE.read_text(encoding="utf-8"))
    assert isinstance(data, dict)
    return data


def cli_command(args: list[str]) -> Any:
    """The click-style command ``mocap ARGS[0]`` (typer's own click: duck-typed)."""
    group: Any = typer.main.get_command(app)
    return group.commands[args[0]]


def option_names(command: Any) -> set[str]:
    return {opt for p in command.params for opt in getattr(p, "opts", [])}


def known_env_vars() -> set[str]:
    from mocap_common.settings import JobsSettings, Settings

    fields = [*Settings.model_fields, *JobsSettings.model_fields]
    names = {f"MOCAP_{field.upper()}" for field in fields if field != "jobs"}
    worker = cli_command(["worker"])
    names |= {p.envvar for p in worker.params if isinstance(getattr(p, "envvar", None), str)}
    return names


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = DOCKERFILE.read_text(encoding="utf-8").replace("\\\n", " ")
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            word, _, rest = line.partition(" ")
            out.append((word.upper(), rest.strip()))
    return out


def test_the_dockerfile_is_multi_stage_non_root_and_checks_healthz() -> None:
    instructions = dockerfile_instructions()
    stages = [rest for word, rest in instructions if word == "FROM"]
    assert len(stages) >= 2
    assert any(word == "COPY" and "--from=build" in rest for word, rest in instructions)
    users = [rest for word, rest in instructions if word == "USER"]
    assert users and users[-1] not in ("root", "0")
    [health] = [rest for word, rest in instructions if word == "HEALTHCHECK"]
    assert "/healthz" in health and ":8000" in health
    entry = next(rest for word, rest in instructions if word == "ENTRYPOINT")
    cmd = next(rest for word, rest in instructions if word == "CMD")
    assert yaml.safe_load(entry) == ["mocap"]
    assert yaml.safe_load(cmd) == ["serve", "--host", "0.0.0.0", "--port", "8000"]
    # Every directory the image copies exists, so the build context has what the build needs.
    for word, rest in instructions:
        if word == "COPY" and "--from" not in rest:
            for src in rest.split()[:-1]:
                assert (PROJECT_ROOT / src).exists(), src


def test_compose_services_volumes_and_configuration(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert {"api", "worker", "redis", "postgres"} <= set(services)
    assert set(compose["volumes"]) >= {"data", "library"}
    api, worker = services["api"], services["worker"]
    assert "data:/srv/mocap/data" in api["volumes"]
    assert "library:/srv/mocap/library" in api["volumes"]
    assert "library:/srv/mocap/library" in worker["volumes"]
    assert worker["deploy"]["replicas"] >= 2
    for name in ("api", "worker"):
        service = services[name]
        assert "env_file" not in service  # environment variables only
        env = service["environment"]
        assert env["MOCAP_BROKER_URL"].startswith("redis://redis:")
        assert env["MOCAP_DATABASE_URL"].startswith("postgresql+psycopg://")
        # The bundle is a folder inside the volume: a bundle swap renames DIR, and a mount
        # point cannot be renamed.
        assert Path(env["MOCAP_INDEX_DIR"]).parent == Path("/srv/mocap/library")
        unknown = set(env) - known_env_vars()
        assert not unknown, f"{name}: variables no code reads: {unknown}"


def test_the_images_commands_are_the_clis_commands(compose: dict[str, Any]) -> None:
    for name in ("api", "worker"):
        args = compose["services"][name]["command"]
        command = cli_command(args)
        given = {a for a in args[1:] if a.startswith("--")}
        assert given <= option_names(command), (name, given - option_names(command))
    exe = shutil.which("mocap", path=str(Path(sys.executable).parent))
    assert exe is not None
    for name in ("api", "worker"):
        args = compose["services"][name]["command"]
        done = subprocess.run([exe, args[0], "--help"], capture_output=True, text=True, timeout=60)
        assert done.returncode == 0, done.stderr


def test_the_compose_worker_runs_from_its_environment_alone(
    compose: dict[str, Any], pg_url: str, redis_namespace: str, tmp_path: Path
) -> None:
    """``mocap worker`` with the compose service's environment (hosts pointed at this machine's
    services, paths at a temporary folder) and no options: a job sent through Redis runs."""
    env = {k: str(v) for k, v in compose["services"]["worker"]["environment"].items()}
    assert env["MOCAP_BROKER_URL"] == "redis://redis:6379/0"
    env["MOCAP_BROKER_URL"] = REDIS_URL
    env["MOCAP_DATABASE_URL"] = pg_url
    env["MOCAP_DATA_DIR"] = str(tmp_path / "data")
    env["MOCAP_INDEX_DIR"] = str(tmp_path / "library" / "index")
    env["MOCAP_BROKER_NAMESPACE"] = redis_namespace
    clean = {k: v for k, v in os.environ.items() if not k.startswith("MOCAP_")}
    exe = shutil.which("mocap", path=str(Path(sys.executable).parent))
    assert exe is not None
    args = compose["services"]["worker"]["command"]
    log = (tmp_path / "worker.log").open("w")
    proc = subprocess.Popen(
        [exe, *args], env={**clean, **env}, stdout=log, stderr=subprocess.STDOUT, cwd=tmp_path
    )
    engine: Engine = make_engine(pg_url)
    enqueuer = DramatiqEnqueuer(REDIS_URL, namespace=redis_namespace)
    try:
        job = store.submit_job(
            engine=engine, kind="noop", parameters={"echo": "compose"}, enqueuer=enqueuer
        ).job
        done = wait_for(engine, job.id, timeout=60)
        assert done.status == JobStatus.succeeded, (tmp_path / "worker.log").read_text()
        assert done.result_summary == {"echo": "compose"}
        assert (tmp_path / "data" / "results" / job.id).is_dir()
    finally:
        stop_process(proc)
        enqueuer.close()
        engine.dispose()
    assert proc.returncode == 0, (tmp_path / "worker.log").read_text()
    assert re.search(
        r"dramatiq worker: queue mocap-test-\w+:mocap-jobs", (tmp_path / "worker.log").read_text()
    )
