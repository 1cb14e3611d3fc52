"""``correction``: a whole uploaded Kinect recording corrected (thesis Ch. 5), in batch.

The result is ``NAME.corrected.jsonl`` (Kinect JSON lines: tracking 2 where observed, 1 where
reconstructed), ``NAME.corrected.bvh`` and ``report.json``. The model is an uploaded model file,
or the worker's ``MOCAP_CORRECTION_MODEL``.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator

from motion.errors import MotionError
from worker.jobs.context import TaskContext
from worker.jobs.errors import PermanentTaskError
from worker.jobs.registry import REGISTRY
from worker.jobs.tasks.uploads import EXAMPLE_FOLDER, check_upload_path, resolve_upload


class CorrectionParameters(BaseModel):
    """``correction``: a Kinect recording corrected frame by frame."""

    model_config = ConfigDict(
        extra="forbid",
        json_schema_extra={
            "examples": [
                {
                    "upload": f"{EXAMPLE_FOLDER}/take.jsonl",
                    "model": f"{EXAMPLE_FOLDER[::-1]}/correction.npz",
                }
            ]
        },
    )

    upload: str = Field(
        description="The recording (Kinect JSON lines or MSR Action3D) as `POST /v1/uploads` "
        "named it"
    )
    model: str | None = Field(
        None,
        description="A correction model as `POST /v1/uploads` named it; default: the workers' "
        "MOCAP_CORRECTION_MODEL",
    )

    @field_validator("upload", "model")
    @classmethod
    def _inside_uploads(cls, value: str | None) -> str | None:
        return None if value is None else check_upload_path(value)


def _model_path(ctx: TaskContext, params: CorrectionParameters) -> Path:
    if params.model is not None:
        return resolve_upload(ctx, params.model)
    configured = os.environ.get("MOCAP_CORRECTION_MODEL")
    if not configured or not Path(configured).is_file():
        raise PermanentTaskError("no model: upload one, or set MOCAP_CORRECTION_MODEL on workers")
    return Path(configured)


@REGISTRY.task("correction", parameters=CorrectionParameters, time_limit_s=1800, max_attempts=2)
def correction(ctx: TaskContext, params: CorrectionParameters) -> dict[str, Any]:
    """Correct every frame of the recording."""
    from worker.correction.batch import correct_recording

    recording = resolve_upload(ctx, params.upload)
    model = _model_path(ctx, params)
    try:
        result = correct_recording(
            recording=recording,
            model=model,
            out_dir=ctx.output_dir,
            progress=lambda done, total: ctx.progress(done / max(total, 1), f"{done} frames"),
        )
    except MotionError as exc:
        raise PermanentTaskError(f"{exc.kind}: {exc}") from exc
    report = {"recording": params.upload, "frames": result.frames, "summary": result.summary}
    (ctx.output_dir / "report.json").write_text(json.dumps(report, indent=2), encoding="utf-8")
    return {"frames": result.frames, "files": [result.jsonl.name, result.bvh.name]}
