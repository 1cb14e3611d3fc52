"""Job kinds for the tests only (imported by workers through ``task_modules``/``--tasks``).

Every kind appends a line to ``LOG_DIR/<job id>.starts`` when an attempt starts, so a test can
count real runs independently of the job row.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from worker.jobs.context import TaskContext
from worker.jobs.registry import REGISTRY

MODULE = __name__


class LoggedParameters(BaseModel):
    log_dir: str
    seconds: float = 2.0
    steps: int = 20


def _log_start(ctx: TaskContext, log_dir: str) -> None:
    with (Path(log_dir) / f"{ctx.job_id}.starts").open("a", encoding="utf-8") as fh:
        fh.write(f"{ctx.attempt} {time.time():.6f}\n")


def starts(log_dir: Path, job_id: str) -> list[tuple[int, float]]:
    path = log_dir / f"{job_id}.starts"
    if not path.exists():
        return []
    return [
        (int(a), float(t))
        for a, t in (line.split() for line in path.read_text(encoding="utf-8").splitlines())
    ]


@REGISTRY.task("test-slow", parameters=LoggedParameters, time_limit_s=60, max_attempts=3)
def slow(ctx: TaskContext, params: LoggedParameters) -> dict[str, Any]:
    """Sleeps in steps with progress, then writes out.txt."""
    _log_start(ctx, params.log_dir)
    for step in range(params.steps):
        time.sleep(params.seconds / params.steps)
        ctx.progress((step + 1) / params.steps, f"step {step + 1}")
    (ctx.output_dir / "out.txt").write_text(f"attempt {ctx.attempt}\n", encoding="utf-8")
    return {"attempt": ctx.attempt}


@REGISTRY.task(
    "test-fail",
    parameters=LoggedParameters,
    time_limit_s=30,
    max_attempts=3,
    backoff_base_s=0.4,
)
def always_fail(ctx: TaskContext, params: LoggedParameters) -> None:
    """Fails every time."""
    _log_start(ctx, params.log_dir)
    (ctx.output_dir / "partial.txt").write_text("never published", encoding="utf-8")
    raise RuntimeError(f"always fails (attempt {ctx.attempt})")


@REGISTRY.task("test-spin", parameters=LoggedParameters, time_limit_s=1.0, max_attempts=1)
def spin(ctx: TaskContext, params: LoggedParameters) -> None:
    """Runs for ``seconds`` without ever calling progress or check."""
    _log_start(ctx, params.log_dir)
    deadline = time.monotonic() + params.seconds
    while time.monotonic() < deadline:
        time.sleep(0.02)


@REGISTRY.task("test-quiet", parameters=LoggedParameters, time_limit_s=60.0, max_attempts=1)
def quiet(ctx: TaskContext, params: LoggedParameters) -> None:
    """Like test-spin with a long time limit: only an asynchronous interruption stops it."""
    spin.func(ctx, params)
