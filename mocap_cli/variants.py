"""``mocap variants``: “more like this” offline, the CLI side of ``POST /v1/search/variants``.

The same choice of examples as the server (:mod:`service.search_variants`: search, group the
results by skeleton, keep the best ``k`` of one), then training and sampling in this process, as
the ``synthesis`` job would (``mocap search`` and ``mocap synth`` are offline too).
"""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated, Any

import typer
from rich.table import Table

from mocap_cli.common import IndexOption, JsonOnlyOption, SkeletonOption, console, err_console
from mocap_cli.index import BodyOption


def variants_command(
    index: IndexOption,
    query: Annotated[
        Path | None,
        typer.Argument(help="A BVH, TRC, AMC or Kinect recording (or give --clip)"),
    ] = None,
    out: Annotated[
        Path | None, typer.Option("--out", help="Folder for the variants (required to train)")
    ] = None,
    clip: Annotated[
        int | None, typer.Option("--clip", min=0, help="A library clip id as the query")
    ] = None,
    k: Annotated[int, typer.Option("-k", "--k", min=2, max=50, help="Most examples")] = 10,
    candidates: Annotated[
        int | None,
        typer.Option(min=2, max=100, help="Search results grouped by skeleton (default 4 k)"),
    ] = None,
    group: Annotated[
        str, typer.Option(help="largest: the skeleton most results share; best: the best hit's")
    ] = "largest",
    method: Annotated[str | None, typer.Option(help="Ranking method")] = None,
    label: Annotated[str | None, typer.Option(help="Only clips with this label")] = None,
    tag: Annotated[list[str] | None, typer.Option(help="Only clips with these tags")] = None,
    variants: Annotated[int, typer.Option(min=1, max=200, help="Variants to write")] = 5,
    seconds: Annotated[float, typer.Option(min=0.01, max=120.0, help="Length of each")] = 5.0,
    seed: Annotated[int, typer.Option(min=0, max=2**32 - 1)] = 0,
    loop: Annotated[bool, typer.Option(help="Each variant's end joins its start")] = False,
    body: BodyOption = "whole",
    plan_only: Annotated[
        bool, typer.Option("--plan-only", help="Only choose the examples; train nothing")
    ] = False,
    skeleton: SkeletonOption = None,
    as_json: JsonOnlyOption = False,
) -> None:
    """More like this: variants trained on QUERY's closest library clips of one skeleton.

    With --body, the clips closest on that part of the body (the variants are whole-body).
    """
    from indexer.catalog import ClipFilter
    from indexer.library_index import LibraryIndex, load_clip
    from service import search_variants as mlt

    if (query is None) == (clip is None):
        raise typer.BadParameter("give a QUERY file or --clip ID (one of them)")
    if group not in ("largest", "best"):
        raise typer.BadParameter(f"--group is largest or best, not {group!r}")
    if out is None and not plan_only:
        raise typer.BadParameter("--out is required unless --plan-only")
    options = mlt.VariantsOptions.model_validate(
        {
            "k": k,
            "candidates": candidates,
            "method": method,
            "group": group,
            "variants": variants,
            "seconds": float(seconds),
            "seed": seed,
            "loop": loop,
            "body": body,
        },
        strict=False,
    )
    options.check()  # a bad --body exits 2 before the index is opened
    filters = ClipFilter(label=label, tags=tuple(tag) if tag else None) if label or tag else None
    with LibraryIndex(index) as library:
        if clip is not None:
            plan = mlt.plan_for_clip(index=library, clip_id=clip, options=options, filters=filters)
        else:
            assert query is not None
            plan = mlt.plan_variants(
                index=library,
                motion=load_clip(query, skeleton=skeleton).motion,
                options=options,
                filters=filters,
                query={"name": str(query)},
            )
    report: dict[str, Any] = {
        **plan.body(),
        "parameters": mlt.synthesis_parameters(plan, options),
    }
    if not as_json:
        _print_plan(report)
    if not plan_only:
        assert out is not None
        report.update(_synthesise(plan.source_paths, options, out))
        (out / "report.json").write_text(json.dumps(report, indent=2), encoding="utf-8")
        if not as_json:
            err_console.print(f"wrote {len(report['variants'])} variants and report.json to {out}")
    if as_json:
        sys.stdout.write(json.dumps(report, indent=2) + "\n")


def _synthesise(clips: list[Path], options: Any, out: Path) -> dict[str, Any]:
    """Train on ``clips`` and write the variants (as the ``synthesis`` job); a summary."""
    from worker.synthesis.api import acceptance_summary, sample_variants, train

    with _progress() as update:
        model = train(clips=clips, seed=options.seed, progress=update)
        written = sample_variants(
            model=model,
            variants=options.variants,
            seconds=options.seconds,
            seed=options.seed,
            out_dir=out,
            progress=update,
            loop=options.loop,
        )
    return {
        "variants": [v.path.name for v in written],
        "notes": list(model.training_notes_),
        "acceptance": acceptance_summary(written),
    }


@contextmanager
def _progress() -> Iterator[Callable[[str, float], None]]:
    """A transient progress bar on stderr, fed by ``progress(stage, fraction)`` callbacks."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

    columns = (TextColumn("{task.description}"), BarColumn(), TimeElapsedColumn())
    with Progress(*columns, console=err_console, transient=True) as bar:
        task = bar.add_task("synthesis", total=1.0)

        def update(stage: str, fraction: float) -> None:
            bar.update(task, completed=fraction, description=f"synthesis: {stage}")

        yield update


def _print_plan(report: dict[str, Any]) -> None:
    name = report["query"].get("name", report["query"].get("id"))
    part = report["query"].get("body")
    title = f"more like {name}" + (f" ({part['name']} only)" if part else "")
    table = Table("rank", "id", "label", "score", "source", title=title)
    for e in report["examples"]:
        table.add_row(
            str(e["rank"]), str(e["id"]), e["label"] or "", f"{e['score']:.3f}", e["source_path"]
        )
    console.print(table)
    others = len(report["skeletons"]) - 1
    console.print(
        f"{len(report['examples'])} examples of one skeleton among {report['candidates']} "
        f"candidates; {len(report['passed_over'])} passed over ({others} other skeletons)"
    )
