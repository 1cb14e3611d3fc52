"""``mocap index …`` and ``mocap search``: build, change, inspect and query an index bundle."""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from mocap_cli.common import (
    IndexLabelColumnOption,
    IndexLabelsOption,
    IndexOption,
    IndexTagsOption,
    JsonOption,
    MotionSourcesArgument,
    SkeletonOption,
    console,
    err_console,
)

BodyOption = Annotated[
    str,
    typer.Option(
        "--body",
        help="Match this part of the body only: whole, upper, lower, arms, legs, left-arm, "
        "right-arm, left-leg, right-leg, or Joint=weight pairs (docs/retrieval.md)",
    ),
]

SubsequenceOption = Annotated[
    bool,
    typer.Option(
        "--subsequence",
        help="Search inside the clips: each hit is the best stretch of a clip, with start_s and "
        "end_s (docs/retrieval.md, 'Subsequence search')",
    ),
]
RecordWindowsOption = Annotated[
    bool,
    typer.Option(
        "--subsequence",
        help="Also record the first-stage windows of subsequence search beside the bundle "
        "(subsequence.json; computed at the first subsequence query otherwise)",
    ),
]

index_app = typer.Typer(help="Build and maintain an index bundle.", no_args_is_help=True)


def _labels(labels: Path | None, label_column: str) -> dict[Path, str]:
    from indexer.library_index import read_labels

    return read_labels(labels, label_column) if labels is not None else {}


VerboseOption = Annotated[
    bool,
    typer.Option(
        "--verbose",
        "-v",
        help="Also list the files of the folders that were passed over as not motion "
        "(e.g. a dataset's cfg/*.txt)",
    ),
]


def _print(report: dict[str, Any]) -> None:
    sys.stdout.write(json.dumps(report, indent=2) + "\n")


def _sources(sources: list[Path]) -> tuple[list[Path], list[Path]]:
    """The motion files of ``sources``, and the files of its folders that are not motion
    (``.txt`` notes and configuration): those are passed over quietly, not reported as
    skipped motions."""
    from motion.formats import split_motion_files

    return split_motion_files(sources)


def _not_motion(others: list[Path], verbose: bool) -> dict[str, Any]:
    return {"not_motion": [str(p) for p in others]} if verbose else {}


LearnOnOption = Annotated[
    int | None,
    typer.Option(
        "--learn-on",
        min=1,
        help="Learn the models on this many clips drawn at random (--seed) instead of all; "
        "every clip is encoded either way",
    ),
]
SeedOption = Annotated[int, typer.Option("--seed", min=0, help="Seed of the --learn-on sample")]
JobsOption = Annotated[
    bool,
    typer.Option(
        "--jobs",
        help="Encode the clips in index-add jobs that `mocap worker` processes run (the MOCAP_* "
        "settings of `mocap worker`: SQLite by default, Dramatiq with MOCAP_BROKER_URL); "
        "without --workers, --index must be the workers' MOCAP_INDEX_DIR",
    ),
]
ShardsOption = Annotated[
    int | None,
    typer.Option(
        "--shards",
        min=1,
        max=100_000,
        help="With --jobs: index-add jobs (default: 1 per 100 clips)",
    ),
]
ChunkSizeOption = Annotated[
    int | None,
    typer.Option(
        "--chunk-size",
        min=1,
        max=1000,
        help="With --jobs: clips per bundle commit in a job (default: the whole shard)",
    ),
]
WorkersOption = Annotated[
    int,
    typer.Option(
        "--workers",
        min=0,
        max=64,
        help="With --jobs: start this many local worker processes for the build (0: the "
        "`mocap worker` processes already running on the jobs database do the work)",
    ),
]
JobsTimeoutOption = Annotated[
    float | None,
    typer.Option("--timeout", min=1.0, help="With --jobs: stop waiting after this many seconds"),
]


@index_app.command("build")
def build(
    sources: MotionSourcesArgument,
    index: IndexOption,
    labels: IndexLabelsOption = None,
    label_column: IndexLabelColumnOption = "label",
    tag: IndexTagsOption = None,
    verbose: VerboseOption = False,
    param: Annotated[
        list[str] | None,
        typer.Option(
            "--param",
            help="A model or ranking parameter NAME=VALUE (repeatable), e.g. "
            "velocity_cap_cm=null (docs/retrieval.md)",
        ),
    ] = None,
    subsequence: RecordWindowsOption = False,
    learn_on: LearnOnOption = None,
    seed: SeedOption = 0,
    jobs: JobsOption = False,
    shards: ShardsOption = None,
    chunk_size: ChunkSizeOption = None,
    workers: WorkersOption = 0,
    timeout: JobsTimeoutOption = None,
) -> None:
    """Learn the models over the clips and write a new bundle (swapped in atomically).

    With --jobs the models are learned here, written into the new bundle, and the clips are
    encoded by index-add jobs (docs/retrieval.md, "Building large indexes").
    """
    from indexer.library_build import build_index
    from indexer.overrides import BUILD_PARAMS, build_models, parse_overrides

    try:
        sequences, pyramid, ranking = build_models(parse_overrides(param or [], BUILD_PARAMS))
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--param") from exc
    if not jobs:
        for name, value in (
            ("--shards", shards),
            ("--chunk-size", chunk_size),
            ("--timeout", timeout),
        ):
            if value is not None:
                raise typer.BadParameter("needs --jobs", param_hint=name)
        if workers:
            raise typer.BadParameter("needs --jobs", param_hint="--workers")
    files, others = _sources(sources)
    label_map = _labels(labels, label_column)
    if jobs:
        result = _build_with_jobs(
            files,
            index,
            labels=label_map,
            tags=tag or [],
            models=(sequences, pyramid, ranking),
            learn_on=learn_on,
            seed=seed,
            shards=shards,
            chunk_size=chunk_size,
            workers=workers,
            timeout=timeout,
        )
    else:
        result = build_index(
            files,
            index,
            labels=label_map,
            tags=tag or [],
            sequences=sequences,
            pyramid=pyramid,
            params=ranking,
            learn_on=learn_on,
            seed=seed,
        ).as_dict()
    windows = _record_windows(index) if subsequence else {}
    _print({"index": str(index), **result, **windows, **_not_motion(others, verbose)})
    failed = result.get("jobs", {}).get("failed", [])
    if failed:
        err_console.print(f"[red]{len(failed)} index-add jobs did not succeed[/red]")
        raise typer.Exit(1)


def _build_with_jobs(
    files: list[Path],
    index: Path,
    *,
    labels: dict[Path, str],
    tags: list[str],
    models: tuple[Any, Any, Any],
    learn_on: int | None,
    seed: int,
    shards: int | None,
    chunk_size: int | None,
    workers: int,
    timeout: float | None,
) -> dict[str, Any]:
    from mocap_common.settings import load_settings
    from worker.jobs.sharded_build import JobsPlan, build_with_jobs, split_shards

    settings = load_settings()
    if workers and settings.jobs.broker_url:
        raise typer.BadParameter(
            "local workers poll the database; with MOCAP_BROKER_URL set, start "
            "`mocap worker` processes instead",
            param_hint="--workers",
        )
    if not workers and index.resolve() != settings.index_dir.resolve():
        raise typer.BadParameter(
            f"the workers add to MOCAP_INDEX_DIR ({settings.index_dir}), not {index}: set "
            f"MOCAP_INDEX_DIR={index} for them and for this command, or pass --workers N",
            param_hint="--index",
        )
    if shards is not None:
        try:
            split_shards(files, shards)
        except ValueError as exc:
            raise typer.BadParameter(str(exc), param_hint="--shards") from exc
    sequences, pyramid, ranking = models
    return build_with_jobs(
        files,
        index,
        JobsPlan(
            settings=settings,
            shards=shards,
            chunk_size=chunk_size,
            local_workers=workers,
            timeout_s=timeout,
        ),
        labels=labels,
        tags=tags,
        sequences=sequences,
        pyramid=pyramid,
        params=ranking,
        learn_on=learn_on,
        seed=seed,
        say=lambda text: err_console.print(f"[dim]{text}[/dim]"),
    )


def _record_windows(index: Path) -> dict[str, Any]:
    from indexer.subsequence_search import record_windows

    return {"subsequence": record_windows(index)}


@index_app.command("add")
def add(
    files: MotionSourcesArgument,
    index: IndexOption,
    labels: IndexLabelsOption = None,
    label_column: IndexLabelColumnOption = "label",
    tag: IndexTagsOption = None,
    verbose: VerboseOption = False,
    subsequence: RecordWindowsOption = False,
) -> None:
    """Add clips with the bundle's own models (the dictionary is not relearned)."""
    from indexer.library_build import add_to_index

    paths, others = _sources(files)
    report = add_to_index(paths, index, labels=_labels(labels, label_column), tags=tag or [])
    windows = _record_windows(index) if subsequence else {}
    _print({"index": str(index), **report.as_dict(), **windows, **_not_motion(others, verbose)})


@index_app.command("remove")
def remove(
    ids: Annotated[list[int], typer.Argument(help="Clip ids")],
    index: IndexOption,
) -> None:
    """Remove clips by id."""
    from indexer.library_build import remove_from_index

    removed = remove_from_index(ids, index)
    _print({"index": str(index), "removed": removed})


@index_app.command("info")
def info(index: IndexOption) -> None:
    """Counts, parameters, files and checksums of a bundle (it is verified on the way)."""
    from indexer.bundle import IndexBundle

    with IndexBundle.open(index) as bundle:
        manifest = bundle.manifest
        labels: dict[str, int] = {}
        for record in bundle.clips():
            key = record.label or "(none)"
            labels[key] = labels.get(key, 0) + 1
    _print({"index": str(index), "clips": len(bundle), "labels": labels, "manifest": manifest})


def search(
    query: Annotated[Path, typer.Argument(help="A BVH, TRC, AMC or Kinect recording")],
    index: IndexOption,
    k: Annotated[int, typer.Option("-k", min=1, max=1000, help="Results")] = 20,
    method: Annotated[str, typer.Option(help="Ranking method")] = "embed+band-dtw",
    label: Annotated[str | None, typer.Option(help="Only clips with this label")] = None,
    tag: Annotated[list[str] | None, typer.Option(help="Only clips with these tags")] = None,
    min_duration: Annotated[float | None, typer.Option(help="Seconds")] = None,
    max_duration: Annotated[float | None, typer.Option(help="Seconds")] = None,
    skeleton: SkeletonOption = None,
    as_json: JsonOption = False,
    body: BodyOption = "whole",
    subsequence: SubsequenceOption = False,
) -> None:
    """The clips of the library that move most like QUERY (an AMC with its ASF skeleton).

    With --subsequence, the stretches of the clips that do, each with its start and end.
    """
    from indexer.body import parse_body
    from indexer.catalog import ClipFilter
    from indexer.library_index import LibraryIndex, load_clip
    from indexer.methods import METHODS

    if method not in METHODS:
        raise typer.BadParameter(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    if subsequence:
        from indexer.subsequence_search import SUBSEQUENCE_METHODS

        if method not in SUBSEQUENCE_METHODS:
            raise typer.BadParameter(
                f"method {method!r} compares whole clips only; --subsequence needs "
                f"{' or '.join(SUBSEQUENCE_METHODS)}",
                param_hint="--method",
            )
    part = parse_body(body)
    filters = None
    if label or tag or min_duration is not None or max_duration is not None:
        filters = ClipFilter(
            label=label, tags=tuple(tag or ()), min_duration=min_duration, max_duration=max_duration
        )
    with LibraryIndex(index) as library:
        hits, timings = library.search(
            load_clip(query, skeleton=skeleton).motion,
            k=k,
            method=method,
            filters=filters,
            body=part,
            subsequence=subsequence,
        )
    result = {
        "query": str(query),
        "method": method,
        "body": part.as_dict(),
        **({"subsequence": True} if subsequence else {}),
        "k": k,
        "results": [h.as_dict() for h in hits],
        "timings_ms": {n: v for n, v in timings.items() if n.endswith("_ms")},
        **(
            {"stretches_compared": int(timings["stretches_compared"])}
            if "stretches_compared" in timings
            else {}
        ),
    }
    if as_json:
        _print(result)
        return
    columns = ["rank", "id", "label", "score", "duration s"]
    if subsequence:
        columns += ["start s", "end s"]
    table = Table(*columns, "source", title=str(query))
    for rank, hit in enumerate(hits, 1):
        cells = [str(rank), str(hit.id), hit.label or "", f"{hit.score:.3f}"]
        cells.append(f"{hit.duration_s:.2f}")
        if subsequence:
            cells += [f"{hit.start_s or 0.0:.2f}", f"{hit.end_s or 0.0:.2f}"]
        table.add_row(*cells, Path(hit.source_path).name)
    console.print(table)
    console.print(f"{timings['total_ms']:.1f} ms")
