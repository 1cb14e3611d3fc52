"""Posture-correction commands: ``correction train``, ``correct``, ``eval/bench correction``."""

from __future__ import annotations

import json
import sys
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
) -> None:
    """Fit the GP prior on simulated (or given) pairs and choose the energy units.

    Without --validation every fifth clip (every fifth pair with --pairs) is held out.
    """
    from motion.formats import format_suffixes, motion_files
    from worker.correction.simulator import SimulatorConfig
    from worker.correction.split import TRAIN_CAMERAS, VALIDATION_CAMERAS
    from worker.correction.training import load_pairs, simulate_pairs, train_model

    if pairs is not None:
        every = load_pairs(pairs)
        train_pairs = [p for i, p in enumerate(every) if i % 5 != 4] or every
        val_pairs = [p for i, p in enumerate(every) if i % 5 == 4]
        info: dict[str, Any] = {"source": "pairs", "pairs_dir": str(pairs)}
    else:
        clean = format_suffixes(*CLEAN_FORMATS)
        files = motion_files(clips or [], clean)
        if not files:
            raise typer.BadParameter("give clean clips, or --pairs DIR")
        held = motion_files(validation or [], clean)
        if not held:
            held = [f for i, f in enumerate(files) if i % 5 == 4]
            files = [f for i, f in enumerate(files) if i % 5 != 4]
        sim = SimulatorConfig(definition_offsets=definition_offsets)
        train_pairs = simulate_pairs(files, TRAIN_CAMERAS, config=sim, seed=seed, progress=True)
        val_pairs = simulate_pairs(
            held, VALIDATION_CAMERAS, config=sim, seed=seed + 500_000, progress=True
        )
        info = {
            "source": "simulated",
            "train_clips": [f.name for f in files],
            "validation_clips": [f.name for f in held],
            "cameras": [c.label() for c in TRAIN_CAMERAS],
            "definition_offsets": definition_offsets,
        }
    fitted = train_model(
        train_pairs,
        validation=val_pairs,
        n_inducing=n_inducing,
        n_hyper=n_hyper,
        seed=seed,
        progress=True,
        info=info,
        log=lambda line: err_console.print(line, highlight=False),
    )
    fitted.save(model)
    summary = {
        "model": str(model),
        **{k: v for k, v in fitted.training.items() if "clips" not in k},
    }
    sys.stdout.write(json.dumps(summary, indent=2) + "\n")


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
        result["real"] = evaluate_real(recs, loaded, progress=True)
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
