"""Posture-correction commands: ``correction train``, ``correct``, ``eval/bench correction``."""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import typer

from mocap_cli.common import (
    CorrectionModelOption,
    DefinitionOffsetsOption,
    FullJsonOption,
    err_console,
)

correction_app = typer.Typer(help="Kinect posture correction.", no_args_is_help=True)

CLEAN_FORMATS = ("bvh", "trc")


class DataTerm(StrEnum):
    mixture = "mixture"
    quadratic = "quadratic"


KINECT_FORMATS = ("kinect-jsonl", "msr-action3d")


@correction_app.command("train")
def train(
    clips: Annotated[
        list[Path] | None, typer.Argument(help="Clean mocap clips (or folders) to simulate from")
    ] = None,
    model: Annotated[Path, typer.Option("--model", help="Model bundle to write (.npz)")] = Path(
        "correction.npz"
    ),
    pairs: Annotated[
        Path | None, typer.Option("--pairs", help="Folder of NAME.kinect/truth.jsonl pairs")
    ] = None,
    validation: Annotated[
        list[Path] | None,
        typer.Option("--validation", help="Clips held out to choose the energy units"),
    ] = None,
    n_inducing: Annotated[int, typer.Option(min=8, max=1024, help="Inducing points")] = 128,
    n_hyper: Annotated[
        int, typer.Option(min=20, max=5000, help="Pairs per joint for the hyperparameters")
    ] = 600,
    definition_offsets: DefinitionOffsetsOption = 0.0,
    seed: Annotated[int, typer.Option()] = 0,
    simulate: Annotated[
        list[str] | None,
        typer.Option(
            "--simulate",
            help="Noise families to sample the clips' captures from: 'all', 'current' or "
            "FAMILY=WEIGHT (repeatable, in order; weight 0 leaves a family out). See "
            "`mocap correction families`",
        ),
    ] = None,
    validate_family: Annotated[
        str | None,
        typer.Option(
            "--validate-family",
            help="Simulate the validation clips with this family (leave-one-family-out)",
        ),
    ] = None,
    pairs_weight: Annotated[
        int, typer.Option(min=1, max=100, help="Repeat the --pairs pairs this often in training")
    ] = 1,
    data_term: Annotated[
        DataTerm,
        typer.Option(
            "--data-term",
            help="E_R's form: 'quadratic' (the thesis's r², issue 7; the default) or "
            "'mixture' (issue 14: the probability that the observation is good, the sensor's "
            "noise as unit; the noise-family recipe)",
        ),
    ] = DataTerm.quadratic,
) -> None:
    """Fit the GP prior on simulated (and/or given) pairs and choose the energy units.

    Without --validation every fifth clip (every fifth pair with --pairs) is held out. Clips and
    --pairs together mix the user's pairs (weighted by --pairs-weight) with the simulated ones.
    """
    from motion.formats import format_suffixes, motion_files
    from worker.correction.errors import NoiseFamilyError
    from worker.correction.noise.families import (
        FAMILIES,
        parse_weights,
        simulate_family_pairs,
    )
    from worker.correction.simulator import SimulatorConfig
    from worker.correction.split import TRAIN_CAMERAS, VALIDATION_CAMERAS
    from worker.correction.training import load_pairs, simulate_pairs, train_model

    weights = parse_weights(simulate) if simulate else None
    if validate_family is not None and validate_family not in FAMILIES:
        raise NoiseFamilyError(f"unknown noise family {validate_family!r}")
    train_pairs: list[Any] = []
    val_pairs: list[Any] = []
    info: dict[str, Any] = {}
    if pairs is not None:
        every = load_pairs(pairs)
        own_train = [p for i, p in enumerate(every) if i % 5 != 4] or every
        train_pairs += own_train * pairs_weight
        val_pairs += [p for i, p in enumerate(every) if i % 5 == 4]
        info.update({"source": "pairs", "pairs_dir": str(pairs), "pairs_weight": pairs_weight})
    clean = format_suffixes(*CLEAN_FORMATS)
    files = motion_files(clips or [], clean)
    if not files and pairs is None:
        raise typer.BadParameter("give clean clips, or --pairs DIR")
    if files:
        held = motion_files(validation or [], clean)
        if not held:
            held = [f for i, f in enumerate(files) if i % 5 == 4]
            files = [f for i, f in enumerate(files) if i % 5 != 4]
        sim = SimulatorConfig(definition_offsets=definition_offsets)
        if weights is None:
            train_pairs += simulate_pairs(
                files, TRAIN_CAMERAS, config=sim, seed=seed, progress=True
            )
        else:
            train_pairs += simulate_family_pairs(
                files, TRAIN_CAMERAS, weights=weights, seed=seed, progress=True
            )
        if weights is None and validate_family is None:
            val_pairs += simulate_pairs(
                held, VALIDATION_CAMERAS, config=sim, seed=seed + 500_000, progress=True
            )
        else:
            val_pairs += simulate_family_pairs(
                held,
                VALIDATION_CAMERAS,
                weights=weights or parse_weights([]),
                force=validate_family,
                seed=seed + 500_000,
                progress=True,
            )
        info.update(
            {
                "source": "pairs+simulated" if pairs is not None else "simulated",
                "train_clips": [f.name for f in files],
                "validation_clips": [f.name for f in held],
                "cameras": [c.label() for c in TRAIN_CAMERAS],
                "definition_offsets": definition_offsets,
                "noise_weights": weights,
                "validation_family": validate_family,
                "trained_families": None
                if weights is None
                else sorted(n for n, w in weights.items() if w > 0),
            }
        )
    fitted = train_model(
        train_pairs,
        validation=val_pairs,
        n_inducing=n_inducing,
        n_hyper=n_hyper,
        seed=seed,
        progress=True,
        info=info,
        data_term=data_term.value,
        log=lambda line: err_console.print(line, highlight=False),
    )
    fitted.save(model)
    summary = {
        "model": str(model),
        **{k: v for k, v in fitted.training.items() if "clips" not in k},
    }
    sys.stdout.write(json.dumps(summary, indent=2) + "\n")


@correction_app.command("families")
def families() -> None:
    """The noise families the simulator samples from (JSON: name, axis, what, motivated by)."""
    from worker.correction.noise.families import CURRENT, FAMILY_LIST

    rows = [
        {
            "name": f.name,
            "axis": f.axis,
            "current": CURRENT[f.axis] == f.name,
            "description": f.description,
            "motivated_by": f.motivated_by,
        }
        for f in FAMILY_LIST
    ]
    sys.stdout.write(json.dumps(rows, indent=2, ensure_ascii=False) + "\n")


def correct(
    recording: Annotated[Path, typer.Argument(help="Kinect recording (JSON lines, MSR, ...)")],
    model: Annotated[Path, typer.Option("--model", help="Model from mocap correction train")],
    out: Annotated[Path, typer.Option("--out", help="Output file: .jsonl or .bvh")],
) -> None:
    """Correct a Kinect recording; write Kinect JSON lines or BVH (by the extension of --out)."""
    from worker.correction.batch import (
        correct_input,
        read_kinect_input,
        write_bvh_file,
        write_jsonl,
    )
    from worker.correction.model import CorrectionModel

    suffix = out.suffix.lower()
    if suffix not in {".jsonl", ".ndjson", ".bvh"}:
        raise typer.BadParameter("--out must end in .jsonl, .ndjson or .bvh")
    loaded = CorrectionModel.load(model)
    data = read_kinect_input(recording)
    result = correct_input(data, loaded)
    if suffix == ".bvh":
        write_bvh_file(result, data.fps, out)
    else:
        write_jsonl(result, data.fps, out)
    sys.stdout.write(json.dumps({"out": str(out), **result.summary()}) + "\n")


def eval_correction(
    clips: Annotated[
        list[Path] | None,
        typer.Argument(help="Clean clips (simulated) and/or real Kinect recordings (measured)"),
    ] = None,
    model: CorrectionModelOption = Path("correction.npz"),
    pairs: Annotated[Path | None, typer.Option("--pairs", help="Folder of given pairs")] = None,
    out: Annotated[Path | None, typer.Option("--out", help="Folder for JSON and PNG")] = None,
    as_json: FullJsonOption = False,
    definition_offsets: DefinitionOffsetsOption = 0.0,
    seed: Annotated[int, typer.Option()] = 9000,
    noise_family: Annotated[
        list[str] | None,
        typer.Option(
            "--noise-family",
            help="Also simulate the clips with this family on its axis and the other axes "
            "drawn from --simulate (repeatable): the held-out figure of leave-one-family-out",
        ),
    ] = None,
    simulate_weights: Annotated[
        list[str] | None,
        typer.Option("--simulate", help="Weights of the other axes for --noise-family"),
    ] = None,
) -> None:
    """Raw vs corrected error, the ablation of thesis Table 5.3, per-joint error and frames/s.

    Clean clips (.bvh, .trc) are put through the simulator at the evaluation cameras; real Kinect
    recordings (.txt MSR Action3D, .jsonl) have no ground truth and get bone-length std, jitter
    and the distance to reliable input joints; when both are given the simulator's statistics
    are reported beside the real ones.
    """
    from motion.formats import format_suffixes, motion_files
    from worker.correction.batch import read_kinect_input
    from worker.correction.evaluation import evaluate_pairs, evaluate_real, simulator_statistics
    from worker.correction.model import CorrectionModel
    from worker.correction.simulator import SimulatorConfig, simulate
    from worker.correction.split import EVAL_CAMERAS
    from worker.correction.stats import Recording
    from worker.correction.training import load_pairs, simulate_pairs

    clean_suffixes = format_suffixes(*CLEAN_FORMATS)
    kinect_suffixes = format_suffixes(*KINECT_FORMATS)
    files = motion_files(clips or [], clean_suffixes | kinect_suffixes)
    clean = [f for f in files if f.suffix.lower() in clean_suffixes]
    real_files = [f for f in files if f.suffix.lower() in kinect_suffixes]
    if not clean and not real_files and pairs is None:
        raise typer.BadParameter("give clips, recordings or --pairs DIR")
    result: dict[str, Any] = {"model": str(model)}
    loaded = CorrectionModel.load(model)
    result["weights"] = loaded.weights.as_dict()
    sim = SimulatorConfig(definition_offsets=definition_offsets)
    simulated = []
    if clean:
        simulated = simulate_pairs(clean, EVAL_CAMERAS, config=sim, seed=seed, progress=True)
        result["simulated"] = {
            "cameras": [c.label() for c in EVAL_CAMERAS],
            "definition_offsets": definition_offsets,
            **evaluate_pairs(simulated, loaded, out_dir=out, progress=True),
        }
    if noise_family:
        from worker.correction.noise.families import FAMILIES, parse_weights
        from worker.correction.noise.families import simulate_family_pairs as family_pairs

        if not clean:
            raise typer.BadParameter("--noise-family needs clean clips to simulate")
        weights = parse_weights(simulate_weights or ["all"])
        result["families"] = {}
        for family in noise_family:
            if family not in FAMILIES:
                from worker.correction.errors import NoiseFamilyError

                raise NoiseFamilyError(f"unknown noise family {family!r}")
            held = family_pairs(
                clean, EVAL_CAMERAS, weights=weights, force=family, seed=seed, progress=True
            )
            result["families"][family] = {
                "cameras": [c.label() for c in EVAL_CAMERAS],
                "other_axes_weights": weights,
                **evaluate_pairs(
                    held,
                    loaded,
                    out_dir=None if out is None else out / f"family-{family}",
                    progress=True,
                    target_ratio=0.65,
                ),
            }
    if pairs is not None:
        given = load_pairs(pairs)
        result["pairs"] = evaluate_pairs(
            given, loaded, out_dir=None if out is None else out / "pairs", progress=True
        )
    if real_files:
        recs = []
        for f in real_files:
            data = read_kinect_input(f)
            recs.append(Recording(data.positions, data.tracking, data.fps, data.name))
        result["real"] = evaluate_real(recs, loaded, progress=True, out_dir=out)
        if clean:
            # Simulated at the real recordings' rate so that jitter compares like with like.
            from worker.correction.simulator import clean_positions

            fps_real = float(sorted(r.fps for r in recs)[len(recs) // 2])
            low = []
            for i, f in enumerate(clean):
                pos, fps = clean_positions(f)
                step = max(1, round(fps / fps_real))
                low.append(
                    simulate(
                        pos[::step],
                        fps=fps / step,
                        camera=EVAL_CAMERAS[i % 2],
                        config=sim,
                        seed=i,
                    )
                )
            result["simulator_statistics"] = simulator_statistics(recs, low)
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        (out / "correction.json").write_text(json.dumps(result, indent=2))
    printed = result
    if not as_json and "simulator_statistics" in result:
        # The short form leaves out only the per-joint inferred shares of the statistics.
        printed = dict(result)
        printed["simulator_statistics"] = {
            side: {k: v for k, v in stats.items() if k != "inferred_fraction_per_joint"}
            for side, stats in result["simulator_statistics"].items()
        }
    sys.stdout.write(json.dumps(printed, indent=2) + "\n")


def bench_correction(
    model: CorrectionModelOption,
    frames: Annotated[int, typer.Option(min=100, max=1_000_000)] = 3000,
    repeats: Annotated[int, typer.Option(min=1, max=20)] = 5,
) -> None:
    """Frames/s and p50/p99 per-frame latency of one stream (JSON)."""
    from worker.correction.benchmark import bench_correction as run

    result = run(model, frames=frames, repeats=repeats)
    sys.stdout.write(json.dumps(result, indent=2) + "\n")
