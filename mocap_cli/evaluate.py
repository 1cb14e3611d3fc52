"""``mocap eval …``: evaluations that print JSON and write plots beside it."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Any, cast

import typer

from indexer.pyramid import Normalisation
from mocap_cli.common import (
    ClassColumnOption,
    FilterOption,
    FullJsonOption,
    IndexOption,
    LabelsCsvOption,
    LibraryArgument,
)
from mocap_cli.index import BodyOption
from motion.normalise import Mode

eval_app = typer.Typer(help="Evaluations (JSON on stdout, plots in --out).", no_args_is_help=True)

LevelOption = Annotated[
    bool | None,
    typer.Option(
        "--level/--no-level",
        help="Level tilted cameras of the queries (default: Kinect input only, see "
        "docs/retrieval.md)",
        show_default=False,
    ),
]


def _overrides(items: list[str] | None, known: Iterable[str]) -> dict[str, Any]:
    """``--param NAME=VALUE`` pairs, typed (:func:`indexer.overrides.parse_overrides`)."""
    from indexer.overrides import parse_overrides

    try:
        return parse_overrides(items or [], known)
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--param") from exc


RetimeOption = Annotated[
    bool,
    typer.Option(
        "--retime/--no-retime",
        help="Put Kinect rows with uneven timestamps on an even clock (docs/retrieval.md)",
    ),
]


@eval_app.command("retrieval")
def retrieval(
    src: LibraryArgument,
    labels: LabelsCsvOption = None,
    label_column: ClassColumnOption = "label",
    method: Annotated[str, typer.Option(help="Ranking method (see docs/retrieval.md)")] = (
        "embed+band-dtw"
    ),
    out: Annotated[Path | None, typer.Option(help="Folder for confusion.png/json, pr.png")] = None,
    as_json: FullJsonOption = False,
    cross_group: Annotated[
        str | None, typer.Option(help="Column whose groups query each other only")
    ] = None,
    filter_: FilterOption = None,
    q: Annotated[int, typer.Option("--q", help="Dictionary atoms")] = 16,
    m: Annotated[int, typer.Option("--m", help="Atoms per frame")] = 5,
    sigma: Annotated[float, typer.Option(help="TSR gap")] = 0.25,
    sigma_unit: Annotated[str, typer.Option(help="frames or seconds")] = "seconds",
    levels: Annotated[int, typer.Option(help="Pyramid levels L")] = 3,
    normalisation: Annotated[str, typer.Option(help="none, level or cube")] = "level",
    candidates: Annotated[int, typer.Option(help="First-stage candidates re-ranked")] = 200,
    exact_up_to: Annotated[
        int, typer.Option(help="Re-rank every clip of libraries up to this size (0: never)")
    ] = 1000,
    window: Annotated[float, typer.Option(help="DTW band half-width, seconds")] = 0.8,
    duration_ratio: Annotated[float, typer.Option(help="Duration gate (0 disables)")] = 3.0,
    components: Annotated[int, typer.Option(help="PCA dimensions per frame")] = 24,
    squared: Annotated[bool, typer.Option("--squared/--euclidean", help="DTW step cost")] = True,
    baselines: Annotated[bool, typer.Option(help="Also run the DTW and bag-of-codes baselines")] = (
        True
    ),
    mode: Annotated[str, typer.Option(help="Normalisation mode: clip or frame")] = "clip",
    skip_unreadable: Annotated[
        bool, typer.Option(help="Leave out (and list) clips that cannot be read or normalised")
    ] = True,
    level: LevelOption = None,
    retime: RetimeOption = True,
    weigh_reliability: Annotated[
        bool,
        typer.Option(
            help="Count inferred, derived and interpolated joints less (docs/retrieval.md)"
        ),
    ] = True,
    param: Annotated[
        list[str] | None,
        typer.Option(
            "--param",
            help="A feature or ranking parameter NAME=VALUE (repeatable), e.g. "
            "velocity_cap_cm=null or subsequence_ratio=null (docs/retrieval.md)",
        ),
    ] = None,
    body: BodyOption = "whole",
    learn_on: Annotated[
        int | None,
        typer.Option(
            "--learn-on",
            min=1,
            help="Learn the models on this many clips drawn at random (--seed) instead of "
            "all, as `mocap index build --learn-on`; every clip is encoded and queried",
        ),
    ] = None,
    seed: Annotated[int, typer.Option("--seed", min=0, help="Seed of the --learn-on sample")] = 0,
) -> None:
    """Leave-one-out retrieval over a labelled library, with baselines, as JSON."""
    from indexer.body import parse_body
    from indexer.engine import check_body_method
    from indexer.library import load_labelled, parse_filters
    from indexer.methods import METHODS
    from indexer.overrides import ABLATION_PARAMS
    from indexer.retrieval_eval import PRINTED_KEYS, EvalSettings, run_retrieval_eval

    if method not in METHODS:
        raise typer.BadParameter(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    settings = replace(
        EvalSettings(),
        method=method,
        n_atoms=q,
        n_nonzero=m,
        sigma=sigma,
        sigma_unit=sigma_unit,
        n_levels=levels,
        normalisation=cast(Normalisation, normalisation),
        candidates=candidates,
        exact_up_to=exact_up_to,
        window_s=window,
        n_components=components,
        squared=squared,
        max_duration_ratio=duration_ratio or None,
        baselines=baselines,
        weigh_reliability=weigh_reliability,
        body=body,
        learn_on=learn_on,
        learn_seed=seed,
    )
    if not parse_body(body).is_whole:  # a bad part fails before the library is read
        check_body_method(method)
    settings = replace(settings, **_overrides(param, ABLATION_PARAMS))
    library = load_labelled(
        src,
        labels,
        label_column=label_column,
        group_column=cross_group,
        filters=parse_filters(filter_ or []),
        mode=cast(Mode, mode),
        skip_unreadable=skip_unreadable,
        level=level,
        retime=retime,
    )
    result = run_retrieval_eval(
        library, settings=settings, cross_group=cross_group is not None, out_dir=out
    )
    result["skipped"] = [{"file": str(p), "reason": why} for p, why in library.skipped]
    if out is not None:
        (out / "retrieval.json").write_text(json.dumps(result, indent=2))
    printed: dict[str, Any] = result
    if not as_json:
        printed = {k: result[k] for k in PRINTED_KEYS if k in result}
        if "baselines" in result:
            printed["baselines"] = result["baselines"]
    sys.stdout.write(json.dumps(printed, indent=2) + "\n")


@eval_app.command("cross")
def cross(
    queries: Annotated[Path, typer.Argument(help="Folder of query recordings (or their CSV)")],
    queries_labels: Annotated[
        Path | None, typer.Option(help="Labels CSV of the queries (a 'file' column)")
    ] = None,
    label_column: Annotated[str, typer.Option(help="The class column of --queries-labels")] = (
        "label"
    ),
    index: IndexOption = Path("index"),
    map_csv: Annotated[
        Path | None,
        typer.Option(
            "--map", help="CSV rows query_label,library_label; unmapped classes are skipped"
        ),
    ] = None,
    group: Annotated[
        list[str] | None,
        typer.Option(help="NAME=label,label: also report the share of top-1 results in the set"),
    ] = None,
    filter_: FilterOption = None,
    method: Annotated[str, typer.Option(help="Ranking method (see docs/retrieval.md)")] = (
        "embed+band-dtw"
    ),
    baselines: Annotated[bool, typer.Option(help="Also run DTW on the same pairs")] = True,
    level: LevelOption = None,
    retime: RetimeOption = True,
    out: Annotated[Path | None, typer.Option(help="Folder for cross.json and cross.png")] = None,
    as_json: FullJsonOption = False,
) -> None:
    """Labelled queries from one set against an index built from another, with DTW beside."""
    from indexer.cross_eval import CROSS_JSON, parse_groups, read_label_map, run_cross_eval
    from indexer.library import load_labelled, parse_filters
    from indexer.methods import METHODS

    if method not in METHODS:
        raise typer.BadParameter(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    try:
        groups = parse_groups(group or [])
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    label_map = read_label_map(map_csv) if map_csv is not None else None
    library = load_labelled(
        queries,
        queries_labels,
        label_column=label_column,
        filters=parse_filters(filter_ or []),
        skip_unreadable=True,
        level=level,
        retime=retime,
    )
    result = run_cross_eval(
        library,
        index,
        label_map=label_map,
        groups=groups,
        method=cast(Any, method),
        baselines=baselines,
        out_dir=out,
    )
    result["level"] = "auto" if level is None else ("on" if level else "off")
    mapped = [
        m
        for m, lab in zip(library.motions, library.labels, strict=True)
        if label_map is None or lab in label_map
    ]
    result["levelled_queries"] = sum(m.transform.levelling.applied for m in mapped)
    result["unreadable"] = [{"file": str(p), "reason": why} for p, why in library.skipped]
    if out is not None:
        (out / CROSS_JSON).write_text(json.dumps(result, indent=2))
    printed = result if as_json else {k: v for k, v in result.items() if k != "per_query"}
    sys.stdout.write(json.dumps(printed, indent=2) + "\n")


def _markdown(rows: list[dict[str, Any]]) -> str:
    keys = [k for k in rows[0] if k != "family"]
    lines = ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)]
    for row in rows:
        cells = [f"{v:.3f}" if isinstance(v, float) else str(v) for v in (row[k] for k in keys)]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


@eval_app.command("sweep")
def sweep(
    src: LibraryArgument,
    out: Annotated[Path, typer.Option(help="Folder for sweep.json and sweep.md")],
    labels: LabelsCsvOption = None,
    label_column: ClassColumnOption = "label",
    filter_: FilterOption = None,
    quick: Annotated[bool, typer.Option(help="A small STPM grid")] = False,
) -> None:
    """The parameter sweep of STPM (thesis settings included) and of the default pipeline."""
    from indexer.library import load_labelled, parse_filters
    from indexer.sweep import sweep_pipeline, sweep_stpm

    library = load_labelled(
        src, labels, label_column=label_column, filters=parse_filters(filter_ or [])
    )
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, Any]] = []
    for family in (sweep_pipeline(library), sweep_stpm(library, quick=quick)):
        for row in family:
            rows.append(row)
            sys.stdout.write(json.dumps(row) + "\n")
            sys.stdout.flush()
            (out / "sweep.json").write_text(json.dumps(rows, indent=2))
    pipeline = [r for r in rows if r["family"] == "pipeline"]
    stpm = [r for r in rows if r["family"] == "stpm"]
    (out / "sweep.md").write_text(
        "## Default pipeline\n\n" + _markdown(pipeline) + "\n## STPM\n\n" + _markdown(stpm)
    )


@eval_app.command("subsequence")
def subsequence(
    queries: Annotated[Path, typer.Argument(help="Folder of query recordings (or their CSV)")],
    recordings: Annotated[Path, typer.Option(help="Folder of the long recordings searched inside")],
    intervals: Annotated[
        Path, typer.Option(help="CSV recording,label,start_s,end_s of the recordings' actions")
    ],
    queries_labels: Annotated[
        Path | None, typer.Option(help="Labels CSV of the queries (a 'file' column)")
    ] = None,
    label_column: Annotated[str, typer.Option(help="The class column of --queries-labels")] = (
        "label"
    ),
    group_column: Annotated[
        str | None,
        typer.Option(
            help="A query sees only the recordings whose file name does not begin with its "
            "value in this column (its subject); empty: every recording"
        ),
    ] = "subject",
    k: Annotated[int, typer.Option("-k", min=1, max=100, help="Hits scored per query")] = 5,
    min_iou: Annotated[float, typer.Option(min=0.05, max=1.0, help="IoU that makes a hit")] = 0.5,
    baselines: Annotated[
        bool, typer.Option(help="Also run plain subsequence DTW on the same recordings")
    ] = True,
    every: Annotated[
        int, typer.Option(min=1, max=1000, help="Keep every N-th query only (1: all)")
    ] = 1,
    out: Annotated[
        Path | None, typer.Option(help="Folder for subsequence.json and subsequence.png")
    ] = None,
    as_json: FullJsonOption = False,
) -> None:
    """Labelled queries searched inside long recordings: precision at k with IoU ≥ 0.5."""
    from indexer.library import LabelledLibrary, load_labelled
    from indexer.library_index import load_clip
    from indexer.subsequence_eval import (
        by_group_prefix,
        load_recordings,
        read_intervals,
        run_subsequence_eval,
    )

    table = read_intervals(intervals)
    library = load_labelled(
        queries,
        queries_labels,
        label_column=label_column,
        group_column=group_column or None,
        skip_unreadable=True,
    )
    if every > 1:
        keep = list(range(0, len(library), every))
        library = LabelledLibrary(
            paths=[library.paths[i] for i in keep],
            labels=[library.labels[i] for i in keep],
            groups=None if library.groups is None else [library.groups[i] for i in keep],
            motions=[library.motions[i] for i in keep],
            skipped=library.skipped,
        )
    longs = load_recordings(recordings, table, lambda p: load_clip(p).motion)
    result = run_subsequence_eval(
        library,
        longs,
        allowed=by_group_prefix(library, longs),
        k=k,
        min_iou=min_iou,
        baselines=baselines,
        out_dir=out,
    )
    result["unreadable"] = [{"file": str(p), "reason": why} for p, why in library.skipped]
    printed = result if as_json else {k_: v for k_, v in result.items() if k_ != "per_query"}
    sys.stdout.write(json.dumps(printed, indent=2) + "\n")


@eval_app.command("assemble-bandai")
def assemble_bandai(
    bandai: Annotated[Path, typer.Argument(help="The Bandai-Namco folder (its labels.csv)")],
    out: Annotated[Path, typer.Option(help="Folder for the takes (under /tmp, not the repo)")],
    clips_per_take: Annotated[int, typer.Option(min=2, max=500, help="Clips per take")] = 25,
    blend_s: Annotated[
        float, typer.Option(min=0.0, max=5.0, help="Seconds of transition between clips")
    ] = 0.5,
    seed: Annotated[int, typer.Option(help="Shuffle seed")] = 0,
) -> None:
    """Long takes of dataset-2 clips with blended transitions, for `mocap eval subsequence`."""
    from indexer.subsequence_eval import assemble_bandai_takes

    summary = assemble_bandai_takes(
        bandai, out, clips_per_take=clips_per_take, blend_s=blend_s, seed=seed
    )
    sys.stdout.write(json.dumps(summary, indent=2) + "\n")
