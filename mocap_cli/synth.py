"""``mocap synth train|sample``, ``mocap eval synthesis`` and ``mocap bench synthesis``."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Annotated

import typer
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

from mocap_cli.common import (
    ClassColumnOption,
    FullJsonOption,
    SynthModelOption,
    TrainingClipsArgument,
    err_console,
)

synth_app = typer.Typer(
    help="Motion variation synthesis (SLFM, thesis Ch. 4).", no_args_is_help=True
)


@contextmanager
def _bar(description: str) -> Iterator[Callable[[str, float], None]]:
    """A rich progress bar on stderr, fed by ``progress(stage, fraction)`` callbacks."""
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TimeElapsedColumn(),
        console=err_console,
        transient=True,
    ) as bar:
        task = bar.add_task(description, total=1.0)

        def update(stage: str, fraction: float) -> None:
            bar.update(task, completed=fraction, description=f"{description}: {stage}")

        yield update


@synth_app.command("train")
def train_command(
    clips: Annotated[list[Path], typer.Argument(help="Training BVH clips (two or more)")],
    model: Annotated[Path, typer.Option("--model", help="Model file to write (.npz)")],
    seed: Annotated[int, typer.Option(help="Seed of the inducing-point choice")] = 0,
    max_iter: Annotated[int, typer.Option(min=1, help="L-BFGS-B iterations per SLFM")] = 60,
    inducing: Annotated[int, typer.Option(min=4, help="Inducing inputs of sparse SLFMs")] = 60,
) -> None:
    """Fit the synthesis model on a few clips of one motion on one skeleton."""
    from worker.synthesis.api import train

    params = {"max_iter": max_iter, "n_inducing": inducing}
    with _bar("training") as update:
        fitted = train(clips=clips, model_out=model, seed=seed, progress=update, params=params)
    for note in fitted.training_notes_:
        err_console.print(f"warning: {note}")
    err_console.print(
        f"trained on {len(clips)} clips ({fitted.n_training_frames_} frames) in "
        f"{fitted.train_seconds_:.1f} s; wrote {model}"
    )


@synth_app.command("sample")
def sample_command(
    model: SynthModelOption,
    out: Annotated[Path, typer.Option("--out", help="Folder for the variants")],
    variants: Annotated[int, typer.Option(min=1, max=10_000)] = 10,
    seconds: Annotated[float, typer.Option(min=0.2, max=3600.0)] = 5.0,
    seed: Annotated[int, typer.Option()] = 0,
    compact: Annotated[
        bool, typer.Option(help="Pelvis as root, no position channels below it (for pybvh)")
    ] = False,
    loop: Annotated[
        bool, typer.Option(help="Each variant's end joins its start (cyclic motions)")
    ] = False,
) -> None:
    """Write variants as BVH on the training skeleton (reproducible for a seed)."""
    from worker.synthesis.api import acceptance_summary, sample_variants
    from worker.synthesis.model import MotionSynthesisModel

    fitted = MotionSynthesisModel.load(model)
    with _bar("sampling") as update:
        written = sample_variants(
            model=fitted,
            variants=variants,
            seconds=seconds,
            seed=seed,
            out_dir=out,
            progress=update,
            compact=compact,
            loop=loop,
        )
    counts = acceptance_summary(written)
    err_console.print(
        f"wrote {counts['variants']} variants to {out} ({counts['rejected_draws']} draws rejected "
        f"by the acceptance test, {counts['unaccepted_variants']} variants never passed it)"
    )


def eval_synthesis(
    clips: TrainingClipsArgument,
    library: Annotated[Path, typer.Option("--library", help="Labelled library folder")],
    labels: Annotated[Path, typer.Option("--labels", help="Labels CSV with a 'file' column")],
    out: Annotated[Path, typer.Option("--out", help="Folder for JSON, PNG and variants")],
    label_column: ClassColumnOption = "label",
    variants: Annotated[int, typer.Option(min=2, max=1000)] = 20,
    seconds: Annotated[
        float | None, typer.Option(help="Variant length (default: mean training length)")
    ] = None,
    seed: Annotated[int, typer.Option()] = 0,
    param: Annotated[
        list[str] | None,
        typer.Option(
            "--param",
            help="A model parameter NAME=VALUE to change (repeatable), e.g. phase_weight=0",
        ),
    ] = None,
    foot_cleanup: Annotated[
        bool, typer.Option("--foot-cleanup/--no-foot-cleanup", help="Foot-contact clean-up")
    ] = True,
    model: Annotated[
        Path | None,
        typer.Option(
            "--model",
            help="A model trained on these clips (skips training; --param then sets sampling "
            "parameters only)",
        ),
    ] = None,
    long_factor: Annotated[
        float | None,
        typer.Option(
            "--long-factor",
            min=1.0,
            max=100.0,
            help="Also measure long variants, K × the takes' mean length (JSON key 'long')",
        ),
    ] = None,
    long_variants: Annotated[
        int, typer.Option(min=1, max=100, help="Long variants (with --long-factor)")
    ] = 5,
    loop: Annotated[
        bool,
        typer.Option("--loop", help="Also measure looping variants' seams (JSON key 'loop')"),
    ] = False,
    as_json: FullJsonOption = False,
) -> None:
    """Variation (eq. 4.5), class kept, jerk, foot sliding, novelty and realism, as JSON."""
    from worker.synthesis.evaluation import run_synthesis_eval
    from worker.synthesis.model import MotionSynthesisModel

    params = _parse_params(param or [])
    fitted = MotionSynthesisModel.load(model) if model is not None else None

    with _bar("synthesis evaluation") as update:
        result = run_synthesis_eval(
            clips,
            library=library,
            labels=labels,
            label_column=label_column,
            variants=variants,
            seconds=seconds,
            seed=seed,
            out_dir=out,
            params=params,
            foot_cleanup=foot_cleanup,
            model=fitted,
            progress=update,
            long_factor=long_factor,
            long_variants=long_variants,
            loop=loop,
        )
    if params or not foot_cleanup:
        result["ablation"] = {"params": params, "foot_cleanup": foot_cleanup}
    (out / "synthesis.json").write_text(json.dumps(result, indent=2))
    printed = result if as_json else {k: v for k, v in result.items() if k != "jerk_cm_s3"}
    sys.stdout.write(json.dumps(printed, indent=2) + "\n")


def _parse_params(items: list[str]) -> dict[str, object]:
    """``NAME=VALUE`` pairs of :class:`MotionSynthesisModel` parameters, typed as JSON values
    (``true``, ``0.5``, ``3``) or kept as strings."""
    from mocap_common.name_values import parse_name_values
    from worker.synthesis.model import MotionSynthesisModel

    try:
        return parse_name_values(items, MotionSynthesisModel().get_params())
    except ValueError as exc:
        raise typer.BadParameter(str(exc), param_hint="--param") from exc


def bench_synthesis(
    clips: TrainingClipsArgument,
    seconds: Annotated[float, typer.Option(help="Length of each timed variant")] = 10.0,
    repeats: Annotated[int, typer.Option(min=1, max=50, help="Timed variants")] = 5,
    train_repeats: Annotated[int, typer.Option(min=1, max=20, help="Timed trainings")] = 3,
    against: Annotated[
        Path | None,
        typer.Option(
            "--against",
            help="A folder of another system's BVH variants (on the takes' skeleton) to score "
            "with the realism measures beside ours (JSON: ours, theirs)",
        ),
    ] = None,
    seed: Annotated[int, typer.Option(help="With --against: our model's and variants' seed")] = 0,
    param: Annotated[
        list[str] | None,
        typer.Option("--param", help="With --against: a model parameter NAME=VALUE"),
    ] = None,
) -> None:
    """Training and sampling time (medians), exact-versus-VFE SLFM baseline, machine (JSON);
    with --against, another system's variants scored beside ours."""
    if against is not None:
        from worker.synthesis.bench import bench_against

        compared = bench_against(clips, against, seed=seed, params=_parse_params(param or []))
        sys.stdout.write(json.dumps(compared, indent=2) + "\n")
        return
    from worker.synthesis.bench import bench

    result = bench(clips, seconds=seconds, repeats=repeats, train_repeats=train_repeats)
    sys.stdout.write(json.dumps(result, indent=2) + "\n")


@synth_app.command("sample-data")
def sample_data_command(
    out: Annotated[Path, typer.Argument(help="Folder for the generated training clips")],
    label: Annotated[str, typer.Option(help="Motion class (walk, run, jump, ...)")] = "walk",
    clips: Annotated[int, typer.Option(min=2, max=50)] = 6,
    seed: Annotated[int, typer.Option()] = 0,
) -> None:
    """Write a generated training set on one skeleton (for trying synthesis without real data)."""
    from worker.synthesis.sample_set import write_sample_set

    try:
        paths = write_sample_set(out, label=label, n=clips, seed=seed)
    except ValueError as exc:
        raise typer.BadParameter(str(exc)) from exc
    err_console.print(f"wrote {len(paths)} {label} clips to {out}")


@synth_app.command("filmstrips")
def filmstrips_command(
    model: SynthModelOption,
    clip: Annotated[Path, typer.Option("--clip", help="A training clip to show beside them")],
    out: Annotated[Path, typer.Option("--out", help="Folder for the PNGs")],
    variants: Annotated[int, typer.Option(min=1, max=20)] = 3,
    seconds: Annotated[
        float | None,
        typer.Option(help="Default: the clip's length (with --loop: whole cycles near it)"),
    ] = None,
    seed: Annotated[int, typer.Option()] = 0,
    panels: Annotated[int, typer.Option(min=2, max=16)] = 8,
    loop: Annotated[bool, typer.Option(help="Variants whose end joins their start")] = False,
) -> None:
    """Filmstrips (common skeleton) of a training clip and of variants, one PNG each."""
    import numpy as np

    from motion.formats.bvh import read_bvh
    from worker.synthesis.filmstrips import write_filmstrips
    from worker.synthesis.model import MotionSynthesisModel

    fitted = MotionSynthesisModel.load(model)
    train = read_bvh(clip)
    n = train.n_frames if seconds is None else round(seconds / fitted.structure_.frame_time)
    if loop and seconds is None:
        n = fitted.loop_frames(n)  # whole cycles near the clip's length: the takes' tempo
    drawn = [
        fitted.sample(max(n, 8 if loop else 4), np.random.default_rng([seed, i]), loop=loop)
        for i in range(variants)
    ]
    write_filmstrips(train, clip.name, drawn, out, seed=seed, panels=panels)
    err_console.print(f"wrote {variants + 1} filmstrips and comparison.png to {out}")
