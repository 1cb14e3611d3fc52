"""Labelled libraries for evaluation: motion files, their class labels and optional groups.

Labels come from a CSV table with a ``file`` column (the generated sample library's
``labels.csv`` has ``file,label``; Bandai-Namco's has ``file,dataset,content,style,take,frames,
fps,session_group``), or, when there is no table, from a known file-naming scheme: MSR Action3D's
``aXX_sYY_eZZ_skeleton3D.txt`` gives the columns ``action`` (``"a07"``), ``subject`` (``"s04"``)
and ``repetition`` (``"e01"``).

Rows can be selected by exact column values (``filters={"dataset": "dataset-2"}``), and any
column can serve as the label or as the group of the cross-group protocol.
"""

from __future__ import annotations

import csv
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

from rich.console import Console
from rich.progress import track

from indexer.errors import LibraryError
from motion.errors import MotionError
from motion.formats.msr_action3d import parse_msr_name
from motion.normalise import Mode, NormalisedMotion
from motion.pipeline import read_normalised

FILE_COLUMN = "file"
LABELS_CSV = "labels.csv"
MSR_COLUMNS: dict[str, str] = {"action": "a", "subject": "s", "repetition": "e"}
"""Columns derived from an MSR Action3D file name, and the prefix of their values."""


@dataclass
class LabelledLibrary:
    """Normalised motions with their labels, in table (or file-name) order.

    Attributes
    ----------
    paths : list of Path
    labels : list of str
    groups : list of str or None
        The group column's values, when one was asked for.
    motions : list of NormalisedMotion
    skipped : list of (Path, str)
        Files that could not be read and the reason, when ``skip_unreadable`` was set.
    """

    paths: list[Path]
    labels: list[str]
    groups: list[str] | None
    motions: list[NormalisedMotion]
    skipped: list[tuple[Path, str]] = field(default_factory=list)

    def __len__(self) -> int:
        return len(self.paths)

    @property
    def classes(self) -> list[str]:
        """The distinct labels, sorted."""
        return sorted(set(self.labels))


@dataclass(frozen=True)
class _Entry:
    path: Path
    row: dict[str, str]
    where: str
    line: int | None


def parse_filters(items: Iterable[str]) -> dict[str, str]:
    """``["dataset=dataset-2", "style=normal"]`` → ``{"dataset": "dataset-2", "style": "normal"}``.

    Raises
    ------
    ValueError
        An item without ``=`` or with an empty column name.
    """
    filters: dict[str, str] = {}
    for item in items:
        column, sep, value = item.partition("=")
        if not sep or not column.strip():
            raise ValueError(f"a filter is COLUMN=VALUE, got {item!r}")
        filters[column.strip()] = value.strip()
    return filters


def _resolve(name: str, csv_path: Path, src: Path, line: int) -> Path:
    """The listed file, relative to the CSV's folder first, then to ``src``."""
    tried = [csv_path.parent / name, src / name]
    for path in tried:
        if path.is_file():
            return path
    places = " or ".join(dict.fromkeys(str(p) for p in tried))
    raise LibraryError(
        f"listed file {name!r} not found (looked for {places})", file=csv_path, line=line
    )


def _check_columns(header: Sequence[str], wanted: Iterable[str], where: Path | str) -> None:
    missing = [c for c in dict.fromkeys(wanted) if c not in header]
    if missing:
        raise LibraryError(
            f"no column {', '.join(map(repr, missing))}; the columns are {', '.join(header)}",
            file=where,
            line=1,
        )


def _csv_entries(
    csv_path: Path, src: Path, columns: list[str], filters: Mapping[str, str]
) -> list[_Entry]:
    with csv_path.open(newline="", encoding="utf-8-sig") as f:
        reader = csv.DictReader(f)
        header = list(reader.fieldnames or [])
        _check_columns(header, [FILE_COLUMN, *columns, *filters], csv_path)
        rows = [(reader.line_num, dict(row)) for row in reader]
    selected = [
        (line, row)
        for line, row in rows
        if all((row.get(k) or "").strip() == v for k, v in filters.items())
    ]
    return [
        _Entry(_resolve(row[FILE_COLUMN], csv_path, src, line), row, str(csv_path), line)
        for line, row in selected
    ]


def _msr_row(path: Path) -> dict[str, str] | None:
    labels = parse_msr_name(path)
    if labels is None:
        return None
    row = {k: f"{prefix}{labels[k]:02d}" for k, prefix in MSR_COLUMNS.items()}
    return {FILE_COLUMN: path.name, **row}


def _named_entries(src: Path, columns: list[str], filters: Mapping[str, str]) -> list[_Entry]:
    """Entries from file names when there is no table (MSR Action3D's scheme)."""
    rows = [(p, r) for p in sorted(src.rglob("*")) if p.is_file() and (r := _msr_row(p))]
    if not rows:
        raise LibraryError(
            f"no {LABELS_CSV} and no file named by a known scheme "
            "(MSR Action3D aXX_sYY_eZZ_skeleton3D.txt); give a labels CSV",
            file=src,
        )
    _check_columns([FILE_COLUMN, *MSR_COLUMNS], [*columns, *filters], f"{src} (file names)")
    return [
        _Entry(path, row, str(path), None)
        for path, row in rows
        if all(row[k] == v for k, v in filters.items())
    ]


def _value(entry: _Entry, column: str) -> str:
    value = entry.row[column].strip() if entry.row.get(column) else ""
    if not value:
        raise LibraryError(
            f"empty {column!r} for {entry.path.name}", file=entry.where, line=entry.line
        )
    return value


def _find_table(src: Path, labels_csv: Path | None) -> tuple[Path, Path | None]:
    """The library folder and its labels table (given, the folder's own, or none)."""
    if labels_csv is None and src.is_file() and src.suffix.lower() == ".csv":
        return src.parent, src
    if not src.is_dir():
        raise LibraryError("not a folder (nor a labels CSV)", file=src)
    if labels_csv is None and (src / LABELS_CSV).is_file():
        return src, src / LABELS_CSV
    if labels_csv is not None and not Path(labels_csv).is_file():
        raise LibraryError("labels CSV not found", file=labels_csv)
    return src, labels_csv


def _read(
    entries: list[_Entry],
    mode: Mode,
    progress: bool,
    skip: bool,
    level: bool | None = None,
    retime: bool = True,
) -> tuple[list[NormalisedMotion | None], list[tuple[Path, str]]]:
    """Each entry's normalised motion (``None`` where it was skipped), and the skipped files."""
    motions: list[NormalisedMotion | None] = []
    skipped: list[tuple[Path, str]] = []
    # On stderr, so that a command printing JSON on stdout can show progress too.
    bar = track(
        entries, description="Loading clips", disable=not progress, console=Console(stderr=True)
    )
    for entry in bar:
        try:
            motions.append(read_normalised(entry.path, mode=mode, level=level, retime=retime))
        except MotionError as exc:
            if not skip:
                exc.add_note(f"while loading {entry.path} into a labelled library")
                raise
            motions.append(None)
            skipped.append((entry.path, str(exc)))
    return motions, skipped


def load_labelled(
    src: Path,
    labels_csv: Path | None = None,
    *,
    label_column: str = "label",
    group_column: str | None = None,
    filters: Mapping[str, str] | None = None,
    mode: Mode = "clip",
    progress: bool = True,
    skip_unreadable: bool = False,
    level: bool | None = None,
    retime: bool = True,
) -> LabelledLibrary:
    """Read and normalise every clip of a labelled library.

    Parameters
    ----------
    src : Path
        The library folder (or its labels CSV). Without ``labels_csv``, ``src/labels.csv`` is the
        table when it exists; otherwise labels come from the file names under ``src``
        (MSR Action3D: columns ``action``, ``subject``, ``repetition``).
    labels_csv : Path, optional
        A table with a ``file`` column; each file is looked for relative to the table's folder,
        then relative to ``src``.
    label_column : str
        The column holding the class (``"label"``, ``"content"``, ``"action"``, …).
    group_column : str, optional
        A column for the cross-group protocol (``"session_group"``, ``"subject"``, …).
    filters : mapping of str to str, optional
        Keep only the rows whose columns have exactly these values.
    mode : {"clip", "frame"}
        Normalisation mode (:func:`motion.normalise.normalise`).
    progress : bool
        Show a progress bar while reading.
    skip_unreadable : bool
        Leave out (and list in ``skipped``) files that raise a domain error, instead of raising.
    level : bool, optional
        Level tilted cameras (:func:`motion.normalise.normalise`; None: the source's default).
    retime : bool
        Put rows with uneven timestamps on an even clock (:func:`motion.retime.on_uniform_clock`).

    Returns
    -------
    LabelledLibrary

    Raises
    ------
    LibraryError
        No table and no known naming scheme, a missing column, a listed file that does not
        exist, an empty label, or no row left after the filters.
    MotionError
        A file that cannot be read or normalised (unless ``skip_unreadable``), with a note
        naming the file.
    """
    folder, table = _find_table(Path(src), labels_csv)
    wanted = [label_column] + ([group_column] if group_column else [])
    chosen = dict(filters or {})
    if table is None:
        entries = _named_entries(folder, wanted, chosen)
    else:
        entries = _csv_entries(Path(table), folder, wanted, chosen)
    if not entries:
        shown = ", ".join(f"{k}={v}" for k, v in chosen.items())
        raise LibraryError(f"no clip left after the filters {shown}", file=table or folder)
    labels = [_value(e, label_column) for e in entries]
    groups = [_value(e, group_column) for e in entries] if group_column else None
    motions, skipped = _read(entries, mode, progress, skip_unreadable, level, retime)
    keep = [k for k, m in enumerate(motions) if m is not None]
    return LabelledLibrary(
        paths=[entries[k].path for k in keep],
        labels=[labels[k] for k in keep],
        groups=None if groups is None else [groups[k] for k in keep],
        motions=[m for m in motions if m is not None],
        skipped=skipped,
    )
