"""``synthesis``: variants of a motion, learnt from example clips (the SLFM of thesis Ch. 4).

The examples are clips of the library (by id) and/or uploaded BVH files; the result is
``variant_000.bvh`` … on the examples' own skeleton, and ``report.json``.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from motion.errors import MotionError
from worker.jobs.context import TaskContext
from worker.jobs.errors import PermanentTaskError
from worker.jobs.registry import REGISTRY
from worker.jobs.tasks.uploads import check_upload_path, resolve_upload


class SynthesisParameters(BaseModel):
    """``synthesis``: variants learnt from two or more example clips (library ids, uploads)."""

    # strict: JSON's false is no clip id nor variant count (schemathesis sent clip_ids [false])
    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        json_schema_extra={
            "examples": [{"clip_ids": [3, 4, 5, 6], "variants": 5, "seconds": 5.0, "seed": 0}]
        },
    )

    clip_ids: list[int] = Field(default_factory=list, max_length=100, description="Library clips")
    uploads: list[str] = Field(
        default_factory=list, max_length=100, description="BVH files under DATA_DIR/uploads"
    )
    variants: int = Field(5, ge=1, le=200)
    seconds: float = Field(5.0, gt=0.0, le=120.0, description="Length of each variant")
    seed: int = Field(0, ge=0, le=2**32 - 1)
    loop: bool = Field(False, description="Each variant's end joins its start (cyclic motions)")

    @field_validator("uploads")
    @classmethod
    def _inside_uploads(cls, value: list[str]) -> list[str]:
        return [check_upload_path(item) for item in value]

    @model_validator(mode="after")
    def _two_examples(self) -> SynthesisParameters:
        if len(self.clip_ids) + len(self.uploads) < 2:
            raise ValueError("name at least two example clips in 'clip_ids' and 'uploads'")
        return self


def _library_sources(ctx: TaskContext, ids: list[int]) -> list[Path]:
    if not ids:
        return []
    from indexer.bundle import IndexBundle

    with IndexBundle.open(ctx.index_dir) as bundle:
        try:
            records = [bundle.clip(i) for i in ids]
        except MotionError as exc:
            raise PermanentTaskError(str(exc)) from exc
    paths = [Path(r.source_path) for r in records]
    for path in paths:
        if path.suffix.lower() != ".bvh" or not path.is_file():
            raise PermanentTaskError(f"clip source {path} is not a BVH file on this worker")
    return paths


@REGISTRY.task("synthesis", parameters=SynthesisParameters, time_limit_s=1800, max_attempts=2)
def synthesis(ctx: TaskContext, params: SynthesisParameters) -> dict[str, Any]:
    """Train on the examples and sample the variants."""
    from worker.synthesis.api import acceptance_summary, sample_variants, train

    clips = _library_sources(ctx, params.clip_ids)
    clips += [resolve_upload(ctx, item) for item in params.uploads]
    try:

        def progress(stage: str, fraction: float) -> None:
            ctx.progress(fraction, stage)

        model = train(clips=clips, seed=params.seed, progress=progress)
        written = sample_variants(
            model=model,
            variants=params.variants,
            seconds=params.seconds,
            seed=params.seed,
            out_dir=ctx.output_dir,
            progress=progress,
            loop=params.loop,
        )
    except MotionError as exc:
        raise PermanentTaskError(f"{exc.kind}: {exc}") from exc
    report = {
        "examples": [str(p) for p in clips],
        "variants": [v.path.name for v in written],
        "seconds": params.seconds,
        "seed": params.seed,
        "loop": params.loop,
        # Takes of one actor whose bone lengths differ slightly were retargeted to the first's.
        "notes": list(model.training_notes_),
        "acceptance": {
            **acceptance_summary(written),
            "per_variant": [
                {"variant": v.path.name, "rejected_draws": v.rejected, "accepted": v.accepted}
                for v in written
            ],
        },
    }
    (ctx.output_dir / "report.json").write_text(json.dumps(report, indent=2), encoding="utf-8")
    return {"variants": len(written)}
