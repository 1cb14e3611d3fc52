"""The deployment's configuration: one pydantic-settings model, every variable prefixed ``MOCAP_``.

The server (``mocap serve``) and the job workers (``mocap worker``) read the same model, so a
container only sets its environment; :class:`JobsSettings` is the section both use to queue and
run jobs. Command-line options, where a command has them, override the environment.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

ENV_PREFIX = "MOCAP_"
DEFAULT_DATABASE_URL = "sqlite:///var/mocap.db"
DEFAULT_JOBS_QUEUE = "mocap-jobs"
DEFAULT_BROKER_NAMESPACE = "mocap"


class JobsSettings(BaseSettings):
    """How jobs are queued and run (``MOCAP_BROKER_URL``, ``MOCAP_JOB_LEASE_S``, ...)."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="ignore")

    broker_url: str | None = Field(None, description="redis://… for Dramatiq; unset: local worker")
    broker_namespace: str = Field(
        DEFAULT_BROKER_NAMESPACE, description="Redis key prefix of the Dramatiq broker"
    )
    jobs_queue: str = Field(DEFAULT_JOBS_QUEUE, description="Dramatiq queue name")
    local_worker: bool = Field(True, description="Start the embedded worker with the server")
    worker_threads: int = Field(2, ge=1, le=64, description="Dramatiq threads per worker")
    worker_processes: int = Field(1, ge=1, le=64, description="Local worker processes")
    job_lease_s: float = Field(30.0, ge=0.5, description="Lease per claim (s)")
    job_sweep_s: float = Field(5.0, ge=0.1, description="Lease sweep period (s)")
    job_resend_s: float = Field(60.0, ge=0.5, description="Re-send unclaimed jobs after (s)")


class Settings(BaseSettings):
    """Everything the server and the workers read from their environment."""

    model_config = SettingsConfigDict(env_prefix=ENV_PREFIX, extra="ignore")

    index_dir: Path = Field(Path("var/index"), description="The index bundle to serve")
    database_url: str = Field(DEFAULT_DATABASE_URL, description="API keys and jobs")
    data_dir: Path = Field(Path("var/data"), description="Uploaded clips and job results")
    jobs: JobsSettings = Field(default_factory=JobsSettings)
    index_reload_s: float = Field(2.0, gt=0, description="How often to look for a new bundle")
    correction_model: Path | None = Field(None, description="Posture-correction model for streams")
    node_modules: Path | None = Field(
        None,
        description="Where `npm ci` installed the viewer's three.js (default: the checkout's)",
    )

    max_upload_bytes: int = Field(16 * 1024 * 1024, ge=1024)
    max_model_upload_bytes: int = Field(
        128 * 1024 * 1024, ge=1024, description="Largest model file (.npz) POST /v1/uploads takes"
    )
    max_query_frames: int = Field(20_000, ge=10)
    max_query_joints: int = Field(256, ge=20)
    max_k: int = Field(1000, ge=1)
    max_page: int = Field(1000, ge=1)
    max_upload_files: int = Field(200, ge=1)

    rate_limit_per_minute: float = Field(600.0, gt=0, description="Requests per key and minute")
    rate_limit_burst: int = Field(60, ge=1)

    ws_max_message_bytes: int = Field(64 * 1024, ge=1024)
    ws_max_connections: int = Field(64, ge=1)
    ws_queue_frames: int = Field(256, ge=8, description="Frames buffered per connection")
    ws_max_capture_s: float = Field(60.0, gt=0, description="Longest capture of a query")
    ws_idle_timeout_s: float = Field(120.0, gt=0)
    shutdown_timeout_s: int = Field(
        5, ge=1, description="Longest wait (s) for open requests and streams at SIGTERM"
    )
    ws_send_timeout_s: float = Field(
        10.0, gt=0, description="A stream whose client reads nothing for this long is closed"
    )

    def environment(self) -> dict[str, str]:
        """These settings as ``MOCAP_*`` variables (for processes started with them)."""
        flat = {**self.model_dump(exclude={"jobs"}), **self.jobs.model_dump()}
        return {f"{ENV_PREFIX}{k.upper()}": str(v) for k, v in flat.items() if v is not None}


def load_settings(**overrides: Any) -> Settings:
    """The environment's settings with ``overrides`` on top (those that are not ``None``).

    Keys of the jobs section (``broker_url``, ``job_lease_s``, ...) go to ``settings.jobs``; this
    is how command-line options override ``MOCAP_*`` variables.
    """
    given = {k: v for k, v in overrides.items() if v is not None}
    jobs = {k: given.pop(k) for k in list(given) if k in JobsSettings.model_fields}
    settings = Settings(**given)
    if jobs:
        settings.jobs = JobsSettings(**{**settings.jobs.model_dump(), **jobs})
    return settings
