"""One settings model for the server and the workers: environment first, options on top."""

from __future__ import annotations

from pathlib import Path

import pytest

from mocap_common.settings import (
    DEFAULT_DATABASE_URL,
    DEFAULT_JOBS_QUEUE,
    JobsSettings,
    Settings,
    load_settings,
)


def test_defaults_are_written_once(monkeypatch: pytest.MonkeyPatch) -> None:
    for name in ("MOCAP_DATABASE_URL", "MOCAP_JOBS_QUEUE", "MOCAP_BROKER_URL"):
        monkeypatch.delenv(name, raising=False)
    settings = Settings()
    assert settings.database_url == DEFAULT_DATABASE_URL == "sqlite:///var/mocap.db"
    assert settings.jobs.jobs_queue == DEFAULT_JOBS_QUEUE == "mocap-jobs"
    assert settings.jobs.broker_url is None and settings.jobs.local_worker


def test_the_jobs_section_reads_the_same_variables_as_before(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setenv("MOCAP_BROKER_URL", "redis://127.0.0.1:6379/0")
    monkeypatch.setenv("MOCAP_JOBS_QUEUE", "q")
    monkeypatch.setenv("MOCAP_JOB_LEASE_S", "12")
    monkeypatch.setenv("MOCAP_WORKER_THREADS", "3")
    monkeypatch.setenv("MOCAP_LOCAL_WORKER", "false")
    jobs = Settings().jobs
    assert (jobs.broker_url, jobs.jobs_queue, jobs.job_lease_s) == (
        "redis://127.0.0.1:6379/0",
        "q",
        12,
    )
    assert jobs.worker_threads == 3 and not jobs.local_worker


def test_options_override_the_environment_and_none_means_not_given(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    monkeypatch.setenv("MOCAP_DATA_DIR", str(tmp_path / "env"))
    monkeypatch.setenv("MOCAP_JOB_LEASE_S", "12")
    settings = load_settings(data_dir=None, index_dir=tmp_path / "i", job_lease_s=5.0)
    assert settings.data_dir == tmp_path / "env" and settings.index_dir == tmp_path / "i"
    assert settings.jobs.job_lease_s == 5.0
    with pytest.raises(ValueError, match="job_lease_s"):
        load_settings(job_lease_s=0.1)


def test_environment_round_trips_through_the_variables(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    original = load_settings(index_dir=tmp_path, broker_url="redis://h/0", max_k=7)
    env = original.environment()
    assert env["MOCAP_BROKER_URL"] == "redis://h/0" and env["MOCAP_MAX_K"] == "7"
    assert "MOCAP_JOBS" not in env and "MOCAP_CORRECTION_MODEL" not in env
    for name, value in env.items():
        monkeypatch.setenv(name, value)
    assert Settings() == original
    assert isinstance(Settings().jobs, JobsSettings)
