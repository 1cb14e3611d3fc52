"""``mocap bench index-build``: index encoding in clips/s, in this process and by worker processes.

One run, the same clips and the same models throughout:

1. The models are learned once on a seeded sample (``learn_on`` clips) and written into an
   empty bundle (:func:`indexer.library_build.create_bundle`); learning is not timed further.
2. **Baseline**: this process reads and encodes every clip (:func:`indexer.library_index.
   encode_files`, one BLAS thread, as an ``index-add`` job does), after one untimed clip.
3. For each worker count *w*: a fresh SQLite jobs database and a copy of the empty bundle,
   *w* ``mocap worker`` processes (the command the image runs, polling the database), two
   untimed warm-up jobs per process (one clip each, files of their own). Every pool is started
   before any run. A run empties the bundle again (a new empty version with the same models),
   submits every clip as ``shards`` ``index-add`` jobs (:mod:`worker.jobs.sharded_build`) and
   is timed from the first job's start to the last one's end (the jobs table's times). Per
   process, the jobs' own reports give the seconds spent encoding (``stages_s.encode``: reading
   + encoding, no lock; ``encode_cpu``, its CPU time), hence clips/s per worker process; the
   commits (under the lock, waiting included) are reported beside.
4. ``repeats`` rounds, each the baseline then every pool in turn, so that a change in the
   machine's load (other work on a shared machine) falls on every setting alike.

Medians over the repeats; the speed-up is the median wall rate of *w* workers over that of one.
The default clips are generated (:mod:`motion.sample_data`) and reshaped to Bandai-Namco's
size (:func:`write_bandai_sized`): 30 fps, 120–220 frames (Bandai-Namco: median 160, mean 170
frames at 30 fps), 22 joints with 6 channels each.
"""

from __future__ import annotations

import os
import shutil
import statistics
import subprocess
import tempfile
from collections.abc import Callable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from motion.clip import POSITION_CHANNELS, BvhClip
from worker.jobs.sharded_build import (
    ShardedReport,
    merge_reports,
    split_shards,
    submit_shards,
    wait_for_shards,
)

BANDAI_FPS = 30.0
BANDAI_FRAMES = (120, 220)
"""Frames of a generated clip, drawn uniformly: Bandai-Namco's clips have a median of 160 and a
mean of 170 frames at 30 fps (398 clips; 20 to 1,901)."""
TARGETS = {"clips_per_s_per_worker": 50.0, "speedup_2_vs_1": 1.7}
"""Issue 19's targets for the build after model learning."""


def bandai_sized(clip: BvhClip, frames: int) -> BvhClip:
    """``clip`` at 30 fps, ``frames`` long, every joint with 6 channels, as Bandai-Namco's.

    A 60 fps clip keeps every other frame; a short one is extended by playing it back and
    forth (continuous at each turn); joints without position channels get them, holding their
    offset (what Bandai-Namco's files write).
    """
    values, frame_time = clip.values, clip.frame_time
    step = max(1, round(1.0 / (frame_time * BANDAI_FPS)))
    values, frame_time = values[::step], frame_time * step
    while values.shape[0] < frames and values.shape[0] > 1:
        values = np.concatenate([values, values[::-1][1:]])
    values = values[:frames]
    columns, joints, start = [], [], 0
    for joint in clip.joints:
        width = len(joint.channels)
        block = values[:, start : start + width]
        start += width
        if not any(c in POSITION_CHANNELS for c in joint.channels):
            held = np.tile(np.asarray(joint.offset, dtype=np.float64), (values.shape[0], 1))
            block = np.concatenate([held, block], axis=1)
            joint = replace(joint, channels=POSITION_CHANNELS + tuple(joint.channels))
        columns.append(block)
        joints.append(joint)
    return BvhClip(joints=joints, values=np.concatenate(columns, axis=1), frame_time=frame_time)


def write_bandai_sized(out_dir: Path, n_clips: int, *, seed: int = 0) -> list[Path]:
    """``n_clips`` generated clips of every class in turn, Bandai-Namco-sized, as BVH files."""
    from motion.formats.bvh import write_bvh
    from motion.sample_data import CLASSES, generate_clip

    out_dir.mkdir(parents=True, exist_ok=True)
    paths = []
    for i in range(n_clips):
        label = CLASSES[i % len(CLASSES)]
        rng = np.random.default_rng([seed, i])
        frames = int(rng.integers(BANDAI_FRAMES[0], BANDAI_FRAMES[1] + 1))
        clip = bandai_sized(generate_clip(label, rng), frames)
        paths.append(write_bvh(clip, out_dir / f"{label}_{i:04d}.bvh"))
    return paths


def describe_clips(paths: Sequence[Path]) -> dict[str, Any]:
    """Frames, rates and channels of the clips (read from their headers and frame counts)."""
    from motion.formats.bvh import read_bvh

    frames, fps, channels = [], [], []
    for path in paths:
        if path.suffix.lower() != ".bvh":
            continue
        clip = read_bvh(path)
        frames.append(clip.n_frames)
        fps.append(clip.fps)
        channels.append(clip.values.shape[1])
    if not frames:
        return {"clips": len(paths)}
    seconds = [f / r for f, r in zip(frames, fps, strict=True)]
    return {
        "clips": len(paths),
        "median_frames": statistics.median(frames),
        "mean_frames": round(statistics.fmean(frames), 1),
        "mean_seconds": round(statistics.fmean(seconds), 2),
        "fps": sorted(set(fps)),
        "channels": sorted(set(channels)),
    }


def _median(values: Sequence[float]) -> float | None:
    return round(statistics.median(values), 2) if values else None


def _rate(n: int, seconds: float) -> float:
    return n / seconds if seconds > 0 else float("nan")


class _InProcess:
    """The baseline: this process encodes every clip (one BLAS thread, as a job does)."""

    def __init__(self, model: Any, files: Sequence[Path]) -> None:
        from indexer.library_build import encode_files
        from mocap_common.threads import one_blas_thread

        self.model, self.files = model, files
        self.rates: list[float] = []
        self.cpu_rates: list[float] = []
        with one_blas_thread():
            encode_files(files[:1], model)  # untimed: first-call costs (numba caches, imports)

    def run_once(self) -> None:
        from indexer.library_build import encode_files
        from mocap_common.threads import one_blas_thread

        with one_blas_thread():
            batch = encode_files(self.files, self.model)
        self.rates.append(_rate(len(self.files), batch.seconds))
        self.cpu_rates.append(_rate(len(self.files), batch.cpu_seconds))

    def figures(self) -> dict[str, Any]:
        return {
            "clips_per_s": [round(r, 2) for r in self.rates],
            "clips_per_s_median": _median(self.rates),
            "clips_per_cpu_s_median": _median(self.cpu_rates),
        }


def _start_workers(
    count: int, database_url: str, data_dir: Path, index_dir: Path, log_dir: Path
) -> list[subprocess.Popen[Any]]:
    from worker.jobs.bench import worker_command

    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    procs = []
    for number in range(count):
        cmd = worker_command(
            database_url=database_url,
            data_dir=data_dir,
            index_dir=index_dir,
            broker_url=None,
            extra=["--poll-interval-s", "0.1", "--no-migrate", "--log-level", "WARNING"],
        )
        log = (log_dir / f"worker-{number}.log").open("w")
        procs.append(subprocess.Popen(cmd, env=env, stdout=log, stderr=subprocess.STDOUT))
        log.close()
    return procs


def _per_process(report: Any) -> list[dict[str, Any]]:
    return [w.as_dict() for w in report.workers.values()]


class _Pool:
    """``count`` ``mocap worker`` processes on a jobs database and a bundle of their own."""

    def __init__(
        self,
        count: int,
        *,
        model: Any,
        template: Path,
        files: Sequence[Path],
        shards: int,
        root: Path,
        timeout_s: float,
    ) -> None:
        from mocap_db import make_engine
        from mocap_db.migrations import upgrade_database

        self.count, self.model, self.files, self.timeout_s = count, model, files, timeout_s
        self.shards = split_shards(files, shards)
        self.base = root / f"workers-{count}"
        self.index_dir, self.data_dir = self.base / "lib" / "index", self.base / "data"
        (self.base / "lib").mkdir(parents=True)
        self.data_dir.mkdir()
        shutil.copytree(template, self.index_dir)
        url = f"sqlite:///{self.base}/jobs.db"
        upgrade_database(url)
        self.engine = make_engine(url)
        self.procs = _start_workers(count, url, self.data_dir, self.index_dir, self.base)
        self.runs: list[ShardedReport] = []
        self.warmed = 0

    def warm_up(self, warm_files: Sequence[Path]) -> None:
        """Two one-clip jobs per process, untimed (imports, model loading, numba caches)."""
        warm = submit_shards(
            engine=self.engine,
            shards=[[f] for f in warm_files[: 2 * self.count]],
            labels={},
            tags=[],
        )
        done = wait_for_shards(self.engine, warm, progress=False, timeout_s=self.timeout_s)
        report = merge_reports(done)
        if report.failed:
            raise RuntimeError(f"warm-up jobs failed: {report.failed}; logs in {self.base}")
        self.warmed = len(report.workers)

    def run_once(self) -> ShardedReport:
        from indexer.library_build import create_bundle

        create_bundle(self.index_dir, self.model)  # empty again, the same models
        jobs = submit_shards(engine=self.engine, shards=self.shards, labels={}, tags=[])
        done = wait_for_shards(self.engine, jobs, progress=False, timeout_s=self.timeout_s)
        report = merge_reports(done, data_dir=self.data_dir)
        if report.failed or report.added != len(self.files):
            raise RuntimeError(
                f"{self.count} workers: {report.added} of {len(self.files)} clips added, "
                f"failed jobs {report.failed}; logs in {self.base}"
            )
        self.runs.append(report)
        return report

    def close(self) -> None:
        from worker.jobs.bench import stop_process

        for proc in self.procs:
            stop_process(proc)
        self.engine.dispose()

    def figures(self) -> dict[str, Any]:
        n = len(self.files)
        walls = [r.wall_s for r in self.runs]
        per_process = [w for r in self.runs for w in _per_process(r)]

        def median_of(key: str) -> float | None:
            return _median([w[key] for w in per_process if w[key] is not None])

        return {
            "workers": self.count,
            "shards": len(self.shards),
            "warm_up_processes": self.warmed,
            "wall_s": [round(w, 3) for w in walls],
            "wall_clips_per_s_median": _median([_rate(n, w) for w in walls]),
            "per_process_clips_per_s_median": median_of("clips_per_s"),
            "per_process_clips_per_cpu_s_median": median_of("clips_per_cpu_s"),
            "per_process_busy_clips_per_s_median": _median(
                [
                    _rate(w["clips"], w["encode_s"] + w["commit_s"])
                    for w in per_process
                    if w["encode_s"] + w["commit_s"] > 0
                ]
            ),
            "commit_s_median": _median([r.stages.get("commit", 0.0) for r in self.runs]),
            "per_process": per_process,
        }


def bench_index_build(
    sources: Sequence[Path] = (),
    *,
    workers: Sequence[int] = (1, 2),
    clips: int = 400,
    learn_on: int = 64,
    shards: int | None = None,
    repeats: int = 3,
    seed: int = 0,
    timeout_s: float = 1800.0,
    say: Callable[[str], None] = lambda _text: None,
) -> dict[str, Any]:
    """The figures of the module docstring, as a JSON-able dict.

    Parameters
    ----------
    sources : sequence of Path
        Motion files or folders; empty: ``clips`` generated Bandai-Namco-sized clips.
    workers : sequence of int
        Worker process counts to measure.
    clips : int
        Generated clips (without ``sources``).
    learn_on : int
        Clips the models are learned on (seeded sample).
    shards : int, optional
        ``index-add`` jobs per run; default two per worker of the largest count (so one
        worker's commit overlaps the other's encoding; one each would queue the two commits
        at the end).
    """
    from indexer.library_build import BuildReport, create_bundle, learn_models
    from motion.formats import split_motion_files

    load_before = os.getloadavg()
    with tempfile.TemporaryDirectory(prefix="mocap-bench-build-") as tmp:
        root = Path(tmp)
        source: dict[str, Any]
        if sources:
            files, _ = split_motion_files(sources)
            source = {"kind": "files", "paths": [str(s) for s in sources]}
        else:
            files = write_bandai_sized(root / "clips", clips, seed=seed)
            source = {"kind": "generated, Bandai-Namco-sized", "seed": seed}
        warm_files = write_bandai_sized(root / "warm", 2 * max(workers), seed=seed + 1_000_003)
        say(f"{len(files)} clips; learning the models on {min(learn_on, len(files))}")
        report = BuildReport()
        learned = learn_models(files, report, learn_on=learn_on, seed=seed, progress=False)
        learned.clips.clear()
        readable = [f for f in files if f not in learned.unreadable]
        template = root / "template" / "index"
        template.parent.mkdir()
        create_bundle(template, learned.model)
        n_shards = shards or 2 * max(workers)
        baseline = _InProcess(learned.model, readable)
        pools: list[_Pool] = []
        try:
            for count in workers:
                pools.append(
                    _Pool(
                        count,
                        model=learned.model,
                        template=template,
                        files=readable,
                        shards=n_shards,
                        root=root,
                        timeout_s=timeout_s,
                    )
                )
            for pool in pools:
                pool.warm_up(warm_files)
            # Interleaved, so that a change of the machine's load falls on every setting.
            for repeat in range(repeats):
                baseline.run_once()
                say(f"run {repeat + 1}: in this process {baseline.rates[-1]:.1f} clips/s")
                for pool in pools:
                    run = pool.run_once()
                    rate = len(readable) / run.wall_s if run.wall_s > 0 else float("nan")
                    say(f"run {repeat + 1}: {pool.count} workers {rate:.1f} clips/s")
        finally:
            for pool in pools:
                pool.close()
        runs = [pool.figures() for pool in pools]
        described = describe_clips(readable)
    by_count = {r["workers"]: r for r in runs}
    speedup = None
    if 1 in by_count and 2 in by_count:
        one, two = by_count[1]["wall_clips_per_s_median"], by_count[2]["wall_clips_per_s_median"]
        speedup = round(two / one, 3) if one and two else None
    by_round = None
    if 1 in by_count and 2 in by_count:
        # Each round's two runs are seconds apart: their ratio is the least exposed to load drift.
        pairs = zip(by_count[1]["wall_s"], by_count[2]["wall_s"], strict=True)
        by_round = [round(one / two, 3) for one, two in pairs if two > 0]
    rate_one = by_count[1]["per_process_clips_per_s_median"] if 1 in by_count else None
    in_process = baseline.figures()["clips_per_s_median"]
    return {
        "benchmark": "index-build",
        "source": {**source, **described, "unreadable": len(learned.unreadable)},
        "machine": {
            "cpus": os.cpu_count(),
            "load_before": [round(x, 2) for x in load_before],
            "load_after": [round(x, 2) for x in os.getloadavg()],
        },
        "learning": {
            "learn_on": min(learn_on, len(files)),
            "seed": seed,
            "seconds": round(report.stages.get("learn", 0.0), 2),
        },
        "repeats": repeats,
        "in_process": baseline.figures(),
        "worker_runs": runs,
        "speedup_2_vs_1": speedup,
        "speedup_2_vs_1_by_round": by_round,
        "jobs_over_in_process_1_worker": (
            round(rate_one / in_process, 3) if rate_one and in_process else None
        ),
        "targets": {
            **TARGETS,
            "clips_per_s_per_worker_met": rate_one is not None
            and rate_one >= TARGETS["clips_per_s_per_worker"],
            "speedup_met": speedup is not None and speedup >= TARGETS["speedup_2_vs_1"],
        },
    }
