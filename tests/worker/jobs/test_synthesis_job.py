"""The ``synthesis`` job kind end to end: a batch of two on the embedded worker (SQLite)."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from mocap_db import make_engine
from tests.support.jobs import wait_for
from worker.jobs import store
from worker.jobs.errors import InvalidJobParametersError
from worker.jobs.local import start_local_worker
from worker.jobs.models import JobStatus
from worker.jobs.registry import TaskRegistry
from worker.jobs.views import JobSpec


def test_synthesis_refuses_bad_parameters(registry: TaskRegistry) -> None:
    spec = registry.get("synthesis")
    for bad in (
        {},
        {"uploads": ["a.bvh"]},  # fewer than two examples
        {"uploads": ["a.bvh", "/abs.bvh"]},
        {"uploads": ["a.bvh", "../b.bvh"]},
        {"uploads": ["a.bvh", "b.bvh"], "variants": 0},
        {"uploads": ["a.bvh", "b.bvh"], "seconds": 0},
        {"uploads": ["a.bvh", "b.bvh"], "unknown": 1},
    ):
        with pytest.raises(InvalidJobParametersError):
            spec.validate(bad)


@pytest.mark.slow
def test_synthesis_job_writes_variants(
    tmp_path: Path, registry: TaskRegistry, sqlite_url: str
) -> None:
    from motion.formats.bvh import read_bvh
    from worker.synthesis.sample_set import write_sample_set

    data, index = tmp_path / "data", tmp_path / "index"
    index.mkdir()
    examples = write_sample_set(data / "uploads" / "walks", label="walk", n=3, seed=3)
    bad = data / "uploads" / "walks" / "broken.bvh"
    bad.write_text("HIERARCHY\nROOT a\n{\n")
    engine = make_engine(sqlite_url)
    handle = start_local_worker(
        database_url=sqlite_url, data_dir=data, index_dir=index, poll_interval_s=0.1
    )
    try:
        params = {
            "uploads": [f"walks/{p.name}" for p in examples],
            "variants": 2,
            "seconds": 1.0,
            "seed": 4,
        }
        # One batch: a good training set and one with a broken example.
        job, failing = (
            sub.job
            for sub in store.submit_batch(
                engine=engine,
                specs=[
                    JobSpec(kind="synthesis", parameters=params),
                    JobSpec(
                        kind="synthesis",
                        parameters={"uploads": [f"walks/{examples[0].name}", "walks/broken.bvh"]},
                    ),
                ],
                registry=registry,
                enqueuer=handle,
            )
        )
        done = wait_for(engine, job.id, timeout=300)
        failed = wait_for(engine, failing.id, timeout=300)
    finally:
        handle.stop()
        engine.dispose()
    assert done.status == JobStatus.succeeded, done.error
    assert sorted(done.result_files) == ["report.json", "variant_000.bvh", "variant_001.bvh"]
    results = data / "results" / job.id
    variant = read_bvh(results / "variant_000.bvh")
    assert variant.joint_names == read_bvh(examples[0]).joint_names
    assert variant.n_frames == round(1.0 * variant.fps)
    report = json.loads((results / "report.json").read_text())
    assert report["variants"] == ["variant_000.bvh", "variant_001.bvh"] and report["seed"] == 4
    acceptance = report["acceptance"]
    assert acceptance["variants"] == 2 and len(acceptance["per_variant"]) == 2
    assert acceptance["rejected_draws"] == sum(
        v["rejected_draws"] for v in acceptance["per_variant"]
    )
    # A broken example fails the job for good, naming the file.
    assert failed.status == JobStatus.failed
    assert failed.error is not None and "broken.bvh" in str(failed.error)


@pytest.mark.data
@pytest.mark.slow
def test_synthesis_job_from_takes_with_mixed_pelvis_offsets(
    tmp_path: Path, registry: TaskRegistry, sqlite_url: str, shared_data: Path
) -> None:
    """Issue 12: ten dataset-1 walks whose ``Hips`` offsets differ (position channels override
    them) are one skeleton."""
    import shutil

    from motion.formats.bvh import read_bvh

    takes = sorted((shared_data / "bandai-namco" / "dataset-1" / "data").glob("*_walk_*.bvh"))[:10]
    offsets = {tuple(read_bvh(p).joints[1].offset.round(3)) for p in takes}
    assert len(takes) == 10 and len(offsets) > 1, offsets  # the mix this test is about
    data, index = tmp_path / "data", tmp_path / "index"
    index.mkdir()
    uploads = data / "uploads" / "walks"
    uploads.mkdir(parents=True)
    for take in takes:  # an upload, as a user's client would make it (a temporary folder)
        shutil.copyfile(take, uploads / take.name)
    engine = make_engine(sqlite_url)
    handle = start_local_worker(
        database_url=sqlite_url, data_dir=data, index_dir=index, poll_interval_s=0.1
    )
    try:
        job = store.submit_job(
            engine=engine,
            kind="synthesis",
            parameters={
                "uploads": [f"walks/{p.name}" for p in takes],
                "variants": 2,
                "seconds": 2.0,
                "seed": 1,
            },
            registry=registry,
            enqueuer=handle,
        ).job
        done = wait_for(engine, job.id, timeout=900)
    finally:
        handle.stop()
        engine.dispose()
    assert done.status == JobStatus.succeeded, done.error
    report = json.loads((data / "results" / job.id / "report.json").read_text())
    assert report["notes"] == []  # same bone lengths: nothing was retargeted
    variant = read_bvh(data / "results" / job.id / "variant_000.bvh")
    assert variant.joint_names == read_bvh(takes[0]).joint_names
