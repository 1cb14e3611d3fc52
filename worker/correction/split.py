"""The documented Bandai-Namco split for posture correction, and the camera positions.

Bandai-Namco dataset-2 does not label its actors, but its styles fall into three session groups
that look like one actor each ({active, elderly, exhausted}, {feminine, youthful},
{masculine, normal}; see ``../shared/data/bandai-namco/README.md``). The split is by group:

- **train**: takes 001–003 of every content in the styles ``active``, ``elderly`` and
  ``feminine`` (90 clips) fit the GP; take 001 of every content in ``exhausted`` and ``youthful``
  (20 clips; the same two actors, other clips) is the *validation* set that picks the energy's
  length units;
- **evaluation**: take 001 of every content in the ``masculine`` and ``normal`` styles (20 clips,
  the third actor, never seen in training).

Training pairs are simulated from ``TRAIN_CAMERAS``; evaluation uses ``EVAL_CAMERAS``, which are
other positions (nearer, farther, other heights and azimuths).
"""

from __future__ import annotations

import csv
from pathlib import Path

from worker.correction.simulator import Camera

TRAIN_STYLES = ("active", "elderly", "exhausted", "feminine", "youthful")
VALIDATION_STYLES = ("exhausted", "youthful")
EVAL_STYLES = ("masculine", "normal")
TAKE = "001"
TRAIN_TAKES = ("001", "002", "003")

TRAIN_CAMERAS: tuple[Camera, ...] = (
    Camera(2.5, 0.8, 0.0),
    Camera(2.2, 0.9, 30.0),
    Camera(2.8, 0.7, -30.0),
    Camera(3.0, 0.8, 55.0),
    Camera(2.4, 0.8, -55.0),
)
VALIDATION_CAMERAS: tuple[Camera, ...] = (TRAIN_CAMERAS[1], TRAIN_CAMERAS[4])
"""Validation clips are simulated at two of the training cameras (to keep validation cheap)."""
EVAL_CAMERAS: tuple[Camera, ...] = (
    Camera(2.0, 1.0, 15.0),
    Camera(3.2, 0.6, -45.0),
)


def _rows(bandai: Path) -> list[dict[str, str]]:
    with (bandai / "labels.csv").open(newline="", encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def bandai_split(bandai: Path) -> dict[str, list[Path]]:
    """``{"train": [...], "validation": [...], "eval": [...]}`` clip paths under ``bandai``."""
    out: dict[str, list[Path]] = {"train": [], "validation": [], "eval": []}
    for row in _rows(bandai):
        if row["dataset"] != "dataset-2":
            continue
        path = bandai / row["file"]
        if row["style"] in VALIDATION_STYLES:
            if row["take"] == TAKE:
                out["validation"].append(path)
        elif row["style"] in TRAIN_STYLES:
            if row["take"] in TRAIN_TAKES:
                out["train"].append(path)
        elif row["style"] in EVAL_STYLES and row["take"] == TAKE:
            out["eval"].append(path)
    return {k: sorted(v) for k, v in out.items()}
