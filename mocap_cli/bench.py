"""``mocap bench …``: benchmarks that print JSON, with their baseline measured in the same run."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer

from mocap_cli.common import JsonOnlyOption, err_console

bench_app = typer.Typer(help="Benchmarks (JSON on stdout).", no_args_is_help=True)


@bench_app.command("encode")
def encode(
    as_json: JsonOnlyOption = True,
    frames: Annotated[int, typer.Option(help="Frames coded per run")] = 20_000,
    q: Annotated[int | None, typer.Option("--q", help="Atoms (default: both settings)")] = None,
    m: Annotated[int | None, typer.Option("--m", help="Atoms per frame")] = None,
    repeats: Annotated[int, typer.Option(help="Timed runs; medians are reported")] = 3,
) -> None:
    """Batch-OMP against scikit-learn's orthogonal_mp_gram: frames/s, ratio, support agreement.

    Without --q/--m both the thesis's setting (q 700, m 35) and the tuned one (q 128, m 5) run.
    """
    from indexer.bench import bench_encode, bench_encode_suite

    result: Any
    if q is None and m is None:
        result = bench_encode_suite(n_frames=frames, repeats=repeats)
    else:
        result = bench_encode(n_frames=frames, n_atoms=q or 700, n_nonzero=m or 35, repeats=repeats)
    sys.stdout.write(json.dumps(result, indent=2 if as_json else None) + "\n")


@bench_app.command("query")
def query(
    index: Annotated[Path, typer.Option("--index", help="An index bundle to grow copies of")],
    clips: Annotated[int, typer.Option(min=1, max=2_000_000, help="Library size N")] = 3000,
    queries: Annotated[int, typer.Option(min=1, max=10_000, help="Queries timed")] = 50,
    candidates: Annotated[
        int | None,
        typer.Option(min=1, max=100_000, help="First-stage candidates (default: the index's own)"),
    ] = None,
    grow: Annotated[
        str,
        typer.Option(help="Perturb the 'motion' and re-encode, or the stored 'sequence' (10^6)"),
    ] = "motion",
    nlist: Annotated[
        int | None, typer.Option(min=1, max=65_536, help="IVF lists (default: the policy's)")
    ] = None,
    nprobe: Annotated[
        int | None, typer.Option(min=1, max=65_536, help="IVF lists scanned (default: policy)")
    ] = None,
    exhaustive_up_to: Annotated[
        int, typer.Option(min=0, help="Also rank by DTW against every clip up to this N")
    ] = 100_000,
    reference_candidates: Annotated[
        int, typer.Option(min=1, max=100_000, help="Candidates of the flat reference pipeline")
    ] = 1000,
    candidate_sweep: Annotated[
        str, typer.Option(help="Candidate counts also ranked, comma-separated ('' for none)")
    ] = "100,200,400,1000",
    keep_grown: Annotated[
        Path | None,
        typer.Option(help="Grow into this folder and keep it; reuse it if it holds this growth"),
    ] = None,
    as_json: JsonOnlyOption = True,
) -> None:
    """Flat and IVF first stage on the same N-clip library: p50/p99, recall@20, memory, build."""
    import dataclasses

    from indexer.ann import DEFAULT_POLICY
    from indexer.bench_query import bench_query

    if grow not in ("motion", "sequence"):
        err_console.print(f"[red]--grow {grow!r}: choose motion or sequence[/red]")
        raise typer.Exit(2)
    try:
        sweep = tuple(int(c) for c in candidate_sweep.split(",") if c.strip())
    except ValueError:
        err_console.print(f"[red]--candidate-sweep {candidate_sweep!r}: e.g. 100,200[/red]")
        raise typer.Exit(2) from None
    policy = dataclasses.replace(DEFAULT_POLICY, nlist=nlist, nprobe=nprobe)
    result = bench_query(
        index,
        n_clips=clips,
        n_queries=queries,
        candidates=candidates,
        reference_candidates=reference_candidates,
        candidate_sweep=sweep,
        grow="sequence" if grow == "sequence" else "motion",
        policy=policy,
        exhaustive_up_to=exhaustive_up_to,
        keep_grown=keep_grown,
    )
    sys.stdout.write(json.dumps(result, indent=2 if as_json else None) + "\n")


@bench_app.command("subsequence")
def subsequence(
    index: Annotated[Path, typer.Option("--index", help="An index bundle of long takes to grow")],
    queries: Annotated[
        list[Path], typer.Argument(help="Query files, or folders of them", exists=True)
    ],
    hours: Annotated[float, typer.Option(min=0.01, max=1000, help="Hours of motion")] = 10.0,
    n_queries: Annotated[int, typer.Option("--queries", min=1, help="Queries timed")] = 20,
    query_s: Annotated[float, typer.Option(min=0.5, max=60, help="Seconds of each query")] = 3.0,
    exact_up_to_frames: Annotated[
        int | None, typer.Option(min=0, help="Scan libraries up to this many frames whole")
    ] = None,
    pool: Annotated[
        int | None, typer.Option(min=1, help="Stretches compared by DTW (default: the searcher's)")
    ] = None,
    coarse_pool: Annotated[
        int | None, typer.Option(min=1, help="Stretches given the fine segment cost")
    ] = None,
    exhaustive: Annotated[
        bool, typer.Option(help="Also scan every stretch: the recall reference")
    ] = True,
    body: Annotated[
        str | None,
        typer.Option(help="Match a part of the body only (arms, right-arm, …), the reference too"),
    ] = None,
    seed: Annotated[int, typer.Option(min=0)] = 0,
    as_json: JsonOnlyOption = True,
) -> None:
    """A 3-s query inside hours of grown takes: p50/p99, recall@20 against the exhaustive
    scan, memory, build time (docs/retrieval.md, "Subsequence search")."""
    import dataclasses

    from indexer.subsequence import SubsequenceParams
    from indexer.subsequence_bench import bench_subsequence

    files = sorted(
        f for q in queries for f in (q.rglob("*") if q.is_dir() else [q]) if f.is_file()
        and f.suffix.lower() in (".bvh", ".jsonl", ".trc")
    )  # fmt: skip
    if not files:
        err_console.print("[red]no .bvh, .jsonl or .trc query files[/red]")
        raise typer.Exit(2)
    params = SubsequenceParams()
    if exact_up_to_frames is not None:
        params = dataclasses.replace(params, exact_up_to_frames=exact_up_to_frames)
    if pool is not None:
        params = dataclasses.replace(params, pool=pool)
    if coarse_pool is not None:
        params = dataclasses.replace(params, coarse_pool=coarse_pool)
    from indexer.body import BodyError, parse_body

    try:
        params.validate()
        parse_body(body)  # a bad part fails before the library is grown
    except (ValueError, BodyError) as exc:
        err_console.print(f"[red]{exc}[/red]")
        raise typer.Exit(2) from exc
    result = bench_subsequence(
        index,
        files,
        hours=hours,
        n_queries=n_queries,
        query_s=query_s,
        seed=seed,
        params=params,
        exhaustive=exhaustive,
        body=body,
    )
    sys.stdout.write(json.dumps(result, indent=2 if as_json else None) + "\n")


@bench_app.command("server")
def server(
    clips: Annotated[int, typer.Option(min=10, max=200_000, help="Library size N")] = 3000,
    requests: Annotated[int, typer.Option(min=10, help="Sequential search requests")] = 300,
    clients: Annotated[int, typer.Option(min=1, max=500, help="Concurrent clients")] = 50,
    duration: Annotated[float, typer.Option(min=1, help="Seconds of concurrent load")] = 60.0,
    ws_seconds: Annotated[float, typer.Option(min=1, help="Seconds streamed at 30 fps")] = 20.0,
    slow_seconds: Annotated[
        float, typer.Option(min=0, help="Seconds of the slow-reader stream (0: skip)")
    ] = 60.0,
    correction_model: Annotated[
        Path | None, typer.Option(help="Posture-correction model for the streams")
    ] = None,
    seed: Annotated[int, typer.Option(min=0)] = 0,
) -> None:
    """The server through a real uvicorn on loopback: search latency, load, stream costs."""
    from service.bench import bench_server

    result = bench_server(
        n_clips=clips,
        requests=requests,
        clients=clients,
        duration_s=duration,
        ws_seconds=ws_seconds,
        slow_seconds=slow_seconds,
        correction_model=correction_model,
        seed=seed,
        say=lambda text: err_console.print(f"[dim]{text}[/dim]"),
    )
    sys.stdout.write(json.dumps(result, indent=2) + "\n")


@bench_app.command("mapping")
def mapping(
    as_json: JsonOnlyOption = True,
    repeats: Annotated[int, typer.Option(help="Timed runs; medians are reported")] = 50,
) -> None:
    """The structural mapper on a 173-point rig against the name table on the sample skeleton."""
    from motion.bench import bench_mapping

    result = bench_mapping(repeats=repeats)
    sys.stdout.write(json.dumps(result, indent=2 if as_json else None) + "\n")


@bench_app.command("read")
def read(
    files: Annotated[
        list[Path] | None,
        typer.Argument(help="BVH files (default: generated sample clips)", exists=True),
    ] = None,
    sample: Annotated[int, typer.Option(min=1, max=1000, help="Generated clips")] = 12,
    repeats: Annotated[int, typer.Option(min=1, help="Passes; medians are reported")] = 5,
    as_json: JsonOnlyOption = True,
) -> None:
    """BVH read + kinematics + mapping + normalisation: the vectorised chain against the
    line-by-line parser and scipy's Euler conversion, alternating file by file."""
    from motion.bench_read import bench_read

    result = bench_read(files or (), n_sample=sample, repeats=repeats)
    sys.stdout.write(json.dumps(result, indent=2 if as_json else None) + "\n")


@bench_app.command("index-build")
def index_build(
    sources: Annotated[
        list[Path] | None,
        typer.Argument(
            help="Motion files or folders (default: generated Bandai-Namco-sized clips)",
            exists=True,
        ),
    ] = None,
    workers: Annotated[
        str, typer.Option(help="Worker process counts, comma-separated, e.g. 1,2")
    ] = "1,2",
    clips: Annotated[int, typer.Option(min=2, max=100_000, help="Generated clips")] = 400,
    learn_on: Annotated[
        int, typer.Option(min=1, help="Clips the models are learned on (not timed)")
    ] = 64,
    shards: Annotated[
        int | None,
        typer.Option(min=1, max=10_000, help="index-add jobs a run (default: 2 per worker)"),
    ] = None,
    repeats: Annotated[int, typer.Option(min=1, max=50, help="Runs; medians are reported")] = 3,
    seed: Annotated[int, typer.Option(min=0)] = 0,
    as_json: JsonOnlyOption = True,
) -> None:
    """Index encoding after model learning: clips/s in this process (baseline), then by 1, 2, …
    `mocap worker` processes through index-add jobs; per-process rate and speed-up."""
    from worker.jobs.bench_index_build import bench_index_build

    try:
        counts = sorted({int(part) for part in workers.split(",") if part.strip()})
    except ValueError:
        counts = []
    if not counts or min(counts) < 1 or max(counts) > 16:
        raise typer.BadParameter(
            f"{workers!r}: worker counts from 1 to 16, comma-separated", param_hint="--workers"
        )
    result = bench_index_build(
        sources or (),
        workers=counts,
        clips=clips,
        learn_on=learn_on,
        shards=shards,
        repeats=repeats,
        seed=seed,
        say=lambda text: err_console.print(f"[dim]{text}[/dim]"),
    )
    sys.stdout.write(json.dumps(result, indent=2 if as_json else None) + "\n")
