"""Diagnostic kinds, for checking a deployment and for the benchmark; they touch nothing.

``noop``
    Returns at once; its summary echoes ``echo``.
``sleep``
    Sleeps ``seconds`` in ``steps`` steps, reporting progress after each (so it can be
    cancelled), and writes ``slept.json``.
"""

from __future__ import annotations

import json
import time
from typing import Any

from pydantic import BaseModel, ConfigDict, Field

from worker.jobs.context import TaskContext
from worker.jobs.registry import REGISTRY


class NoopParameters(BaseModel):
    """``noop``: returns at once (checks that jobs run at all)."""

    model_config = ConfigDict(extra="forbid", json_schema_extra={"examples": [{"echo": "hello"}]})

    echo: str | None = Field(None, max_length=1000, description="Returned in the summary")


class SleepParameters(BaseModel):
    """``sleep``: sleeps, reporting progress (for cancellation and benchmarks)."""

    model_config = ConfigDict(
        extra="forbid", json_schema_extra={"examples": [{"seconds": 2.0, "steps": 4}]}
    )

    seconds: float = Field(1.0, ge=0.0, le=3600.0, description="How long to sleep in all")
    steps: int = Field(10, ge=1, le=10_000, description="Progress reports (and cancel points)")


@REGISTRY.task("noop", parameters=NoopParameters, time_limit_s=60, max_attempts=3)
def noop(ctx: TaskContext, params: NoopParameters) -> dict[str, Any]:
    """Diagnostic: does nothing."""
    return {"echo": params.echo}


@REGISTRY.task("sleep", parameters=SleepParameters, time_limit_s=3700, max_attempts=3)
def sleep(ctx: TaskContext, params: SleepParameters) -> dict[str, Any]:
    """Diagnostic: sleeps, reporting progress."""
    for step in range(params.steps):
        time.sleep(params.seconds / params.steps)
        ctx.progress((step + 1) / params.steps, f"step {step + 1} of {params.steps}")
    report = {"seconds": params.seconds, "steps": params.steps, "attempt": ctx.attempt}
    (ctx.output_dir / "slept.json").write_text(json.dumps(report), encoding="utf-8")
    return report
