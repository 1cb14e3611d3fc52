"""The ``mocap`` command line (Typer). Each command is a thin layer over library functions."""

from __future__ import annotations

import json
import sys
from enum import StrEnum
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.table import Table

from mocap_cli.bench import bench_app
from mocap_cli.common import (
    DomainErrorGroup,
    JsonOption,
    SkeletonOption,
    console,
    err_console,
    print_error,
)
from mocap_cli.correction import bench_correction, correct, correction_app, eval_correction
from mocap_cli.evaluate import eval_app
from mocap_cli.index import index_app
from mocap_cli.index import search as search_command
from mocap_cli.serve import keys_app, serve
from mocap_cli.synth import bench_synthesis, eval_synthesis, synth_app
from mocap_cli.variants import variants_command
from mocap_cli.worker import jobs_bench, worker_command
from motion.errors import MotionError

app = typer.Typer(
    name="mocap",
    help="Motion-capture retrieval, variation synthesis and Kinect posture correction.",
    no_args_is_help=True,
    pretty_exceptions_enable=False,
    cls=DomainErrorGroup,
)


class ConvertTarget(StrEnum):
    bvh = "bvh"
    kinect_jsonl = "kinect-jsonl"


class NormMode(StrEnum):
    clip = "clip"
    frame = "frame"


def sample_data(
    out_dir: Annotated[Path, typer.Argument(help="Folder to write the clips and labels.csv to")],
    clips_per_class: Annotated[int, typer.Option(min=1, max=200)] = 6,
    seed: Annotated[int, typer.Option()] = 0,
) -> None:
    """Write a labelled library of generated BVH clips (the demo and test library)."""
    from motion.sample_data import CLASSES, generate_library

    clips = generate_library(out_dir, clips_per_class=clips_per_class, seed=seed, progress=True)
    console.print(
        f"wrote {len(clips)} clips ({len(CLASSES)} classes x {clips_per_class}) and "
        f"labels.csv to {out_dir}"
    )


def describe(path: Path, *, skeleton: Path | None = None) -> dict[str, Any]:
    """What ``mocap info`` reports for one file (also its ``--json`` output).

    ``skeleton``: the ASF file of an AMC motion (by default the one found beside it).
    """
    from motion.clip import BvhClip
    from motion.formats import detect_format, read_motion
    from motion.mapping import map_to_common
    from motion.normalise import normalise
    from motion.pipeline import to_points

    fmt = detect_format(path)
    motion = read_motion(path, fmt=fmt, skeleton=skeleton)
    points = to_points(motion)
    info: dict[str, Any] = {
        "file": str(path),
        "format": fmt,
        "joints": len(motion.joints) if isinstance(motion, BvhClip) else len(points.names),
        "frames": points.n_frames,
        "fps": round(points.fps, 4),
        "duration_s": round(points.n_frames / points.fps, 3),
    }
    if isinstance(motion, BvhClip):
        info["channels"] = int(motion.values.shape[1])
    if "skeleton_file" in points.meta:
        info["skeleton_file"] = str(points.meta["skeleton_file"])
    common = map_to_common(points)
    normalised = normalise(common, mode="frame", report_tilt=True)
    info.update(
        units=normalised.transform.units,
        units_declared=common.units is not None,
        up_axis=normalised.transform.up.label,
        mapping=common.report.as_dict(),
        frames_with_missing_joints=int((~normalised.valid).sum()),
        levelling=normalised.transform.levelling.as_dict(),
    )
    return info


def info(
    paths: Annotated[list[Path], typer.Argument(help="Motion files or folders of them")],
    skeleton: SkeletonOption = None,
    as_json: JsonOption = False,
) -> None:
    """Format, joints, frames, fps, units, up axis and camera tilt found, and the mapping.

    AMC files are read with the ASF skeleton beside them, or with --skeleton.
    """
    from motion.formats import motion_files

    reports: list[dict[str, Any]] = []
    failures = 0
    for path in motion_files(paths):
        try:
            reports.append(describe(path, skeleton=skeleton))
        except MotionError as exc:
            failures += 1
            reports.append({"file": str(path), "error": exc.kind, "detail": str(exc)})
            if not as_json:
                print_error(exc)
    if not reports:
        err_console.print("error: no motion files found")
        raise typer.Exit(code=2)
    if as_json:
        payload: Any = reports[0] if len(reports) == 1 else reports
        sys.stdout.write(json.dumps(payload, indent=2) + "\n")
    elif len(reports) == 1 and "error" not in reports[0]:
        _print_one(reports[0])
    else:
        _print_table(reports)
    if failures:
        raise typer.Exit(code=2)


def _print_one(report: dict[str, Any]) -> None:
    table = Table(show_header=False, title=report["file"])
    for key in (
        "format",
        "skeleton_file",
        "joints",
        "channels",
        "frames",
        "fps",
        "duration_s",
        "units",
        "up_axis",
        "frames_with_missing_joints",
    ):
        if key in report:
            table.add_row(key, str(report[key]))
    levelling = report.get("levelling")
    if levelling is not None:
        table.add_row("levelling", _levelling_text(levelling))
    mapping = report["mapping"]
    table.add_row(
        "mapping",
        f"{mapping['table']}: {mapping['mapped']}/{mapping['of']} joints, "
        f"confidence {mapping['confidence']:.2f}",
    )
    for target, source in mapping["sources"].items():
        origin = mapping["origins"].get(target, "")
        table.add_row(f"  {target}", f"{source} · {origin}" if origin else source)
    for note in mapping["notes"]:
        table.add_row("note", note)
    if mapping["unused_source_points"]:
        table.add_row("unused", ", ".join(mapping["unused_source_points"]))
    console.print(table)


def _levelling_text(levelling: dict[str, Any]) -> str:
    """``tilt 9.6° (trunk, confidence 0.50): applied: levelled from trunk (sd 3.0°)``."""
    if levelling["source"] == "none":
        return str(levelling["note"])
    return (
        f"tilt {levelling['tilt_deg']:.1f}° ({levelling['source']}, confidence "
        f"{levelling['confidence']:.2f}): {levelling['note']}"
    )


def _print_table(reports: list[dict[str, Any]]) -> None:
    table = Table("file", "format", "joints", "frames", "fps", "units", "up", "tilt", "mapping")
    for r in reports:
        if "error" in r:
            cells = ["", "", "", "", "", "", ""]
            table.add_row(Path(r["file"]).name, f"[red]{r['error']}[/red]", *cells)
            continue
        lev = r.get("levelling") or {}
        tilt = (
            "—"
            if lev.get("source", "none") == "none"
            else f"{lev['tilt_deg']:.1f}° {lev['source']}"
        )
        if lev.get("applied"):
            tilt += " ✓"
        table.add_row(
            Path(r["file"]).name,
            r["format"],
            str(r["joints"]),
            str(r["frames"]),
            str(r["fps"]),
            r["units"],
            r["up_axis"],
            tilt,
            f"{r['mapping']['table']} {r['mapping']['mapped']}/20",
        )
    console.print(table)
    ok = sum("error" not in r for r in reports)
    console.print(f"{ok} of {len(reports)} files read and mapped onto the 20 common joints")


def convert(
    path: Annotated[Path, typer.Argument(help="Input motion file")],
    out: Annotated[Path, typer.Argument(help="Output file")],
    to: Annotated[ConvertTarget, typer.Option("--to", help="Output format")],
    skeleton: SkeletonOption = None,
) -> None:
    """Convert a motion to BVH (common 20-joint skeleton) or Kinect JSON lines."""
    from motion.bvh_export import positions_to_bvh
    from motion.clip import BvhClip, PointMotion
    from motion.formats import read_motion
    from motion.formats.bvh import write_bvh
    from motion.formats.kinect_jsonl import write_kinect_jsonl
    from motion.mapping import map_to_common
    from motion.normalise import normalise
    from motion.pipeline import to_points
    from motion.skeleton import JOINTS

    motion = read_motion(path, skeleton=skeleton)
    if to is ConvertTarget.bvh and isinstance(motion, BvhClip):
        write_bvh(motion, out)
    else:
        common = map_to_common(to_points(motion))
        normalised = normalise(common, mode="clip")
        if to is ConvertTarget.bvh:
            write_bvh(positions_to_bvh(normalised.world_positions, fps=common.fps), out)
        else:
            metres = normalised.world_positions / 100.0
            tracking = np.where(normalised.filled, 0, common.tracking).astype(np.int8)
            write_kinect_jsonl(
                PointMotion(
                    names=list(JOINTS),
                    positions=metres,
                    fps=common.fps,
                    tracking=tracking,
                    skeleton="kinect_v1",
                    units="m",
                ),
                out,
            )
    console.print(f"wrote {out}")


def plot(
    path: Annotated[Path, typer.Argument(help="Motion file")],
    out: Annotated[Path, typer.Option("--out", help="PNG to write")],
    panels: Annotated[int, typer.Option(min=1, max=32)] = 8,
    mode: Annotated[NormMode, typer.Option(help="Normalisation mode")] = NormMode.clip,
    skeleton: SkeletonOption = None,
) -> None:
    """A filmstrip of stick figures of the normalised 20-joint skeleton."""
    from motion.pipeline import read_normalised
    from motion.plot import plot_filmstrip

    normalised = read_normalised(path, mode=mode.value, skeleton=skeleton)
    # Keep the root's height so that jumps and squats show; travel is removed per panel.
    lifted = normalised.positions.copy()
    lifted[..., 1] += normalised.root_trajectory[:, None, 1]
    plot_filmstrip(lifted, out, fps=normalised.fps, title=path.name, n_panels=panels)
    console.print(f"wrote {out}")


# Registration order is the order of `mocap --help`.
app.command("search")(search_command)
app.command("variants")(variants_command)
app.command("correct")(correct)
app.command("worker")(worker_command)
app.command("serve")(serve)
app.command("sample-data")(sample_data)
app.command("info")(info)
app.command("convert")(convert)
app.command("plot")(plot)
app.add_typer(eval_app, name="eval")
app.add_typer(bench_app, name="bench")
app.add_typer(index_app, name="index")
app.add_typer(synth_app, name="synth")
app.add_typer(correction_app, name="correction")
app.add_typer(keys_app, name="keys")
eval_app.command("synthesis")(eval_synthesis)
eval_app.command("correction")(eval_correction)
bench_app.command("synthesis")(bench_synthesis)
bench_app.command("correction")(bench_correction)
bench_app.command("jobs")(jobs_bench)


def main() -> None:
    """Console-script entry point; a domain error exits with code 2 (see ``DomainErrorGroup``)."""
    app()
