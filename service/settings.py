"""Server configuration: one pydantic-settings class, every variable prefixed ``MOCAP_``."""

from __future__ import annotations

from pathlib import Path

from pydantic import Field
from pydantic_settings import BaseSettings, SettingsConfigDict

from motion.limits import ReadLimits


class Settings(BaseSettings):
    """Everything the server reads from its environment (``MOCAP_INDEX_DIR`` and so on)."""

    model_config = SettingsConfigDict(env_prefix="MOCAP_", extra="ignore")

    index_dir: Path = Field(Path("var/index"), description="The index bundle to serve")
    database_url: str = Field("sqlite:///var/mocap.db", description="API keys and jobs")
    data_dir: Path = Field(Path("var/data"), description="Uploaded clips and job results")
    broker_url: str | None = Field(None, description="redis://… for Dramatiq; unset: local worker")
    broker_namespace: str = Field("mocap", description="Redis key prefix of the Dramatiq broker")
    jobs_queue: str = Field("mocap-jobs", description="Dramatiq queue name")
    local_worker: bool = Field(True, description="Start the embedded worker with the server")
    index_reload_s: float = Field(2.0, gt=0, description="How often to look for a new bundle")
    correction_model: Path | None = Field(None, description="Posture-correction model for streams")

    max_upload_bytes: int = Field(16 * 1024 * 1024, ge=1024)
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

    def read_limits(self) -> ReadLimits:
        """The reader bounds for one query or upload."""
        return ReadLimits(
            max_bytes=self.max_upload_bytes,
            max_frames=self.max_query_frames,
            max_joints=self.max_query_joints,
        )
