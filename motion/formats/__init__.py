"""Readers and writers of motion files, and :func:`read_motion`, which picks the reader.

Formats: ``"bvh"`` (:mod:`.bvh`), ``"trc"`` (:mod:`.trc`), ``"kinect-jsonl"``
(:mod:`.kinect_jsonl`), ``"msr-action3d"`` (:mod:`.msr_action3d`) and ``"asf-amc"``
(:mod:`.asf_amc`: an ``.amc`` motion read with its ``.asf`` skeleton, which is found beside a
path or given as ``skeleton=``; an ``.asf`` alone is not a motion).

The format is taken from the extension of ``name`` or of the path when it is a known one;
otherwise (bytes without a name, an unknown extension, or ``.txt``, which says little) the
beginning of the content decides. A ``.txt`` file whose content is not recognised is read as
MSR Action3D, the only ``.txt`` format. :func:`motion_files` finds motion files in folders.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Iterable
from pathlib import Path

from motion.clip import BvhClip, PointMotion
from motion.errors import MotionFormatError
from motion.formats._text import Source
from motion.formats.asf_amc import AMC_KEYWORDS, ASF_KEYWORDS, AsfSkeleton, read_asf_amc
from motion.formats.bvh import read_bvh
from motion.formats.kinect_jsonl import read_kinect_jsonl
from motion.formats.msr_action3d import read_msr_action3d
from motion.formats.trc import read_trc
from motion.limits import DEFAULT_LIMITS, ReadLimits

Reader = Callable[..., BvhClip | PointMotion]

READERS: dict[str, Reader] = {
    "bvh": read_bvh,
    "trc": read_trc,
    "kinect-jsonl": read_kinect_jsonl,
    "msr-action3d": read_msr_action3d,
    "asf-amc": read_asf_amc,
}
FORMATS: tuple[str, ...] = tuple(READERS)

EXTENSIONS: dict[str, str] = {
    ".bvh": "bvh",
    ".trc": "trc",
    ".jsonl": "kinect-jsonl",
    ".ndjson": "kinect-jsonl",
    ".amc": "asf-amc",
}
# ``.txt`` is not in EXTENSIONS because detection sniffs such files before trusting the suffix.
_SUFFIX_FORMATS: dict[str, str] = {**EXTENSIONS, ".txt": "msr-action3d"}
MOTION_SUFFIXES: frozenset[str] = frozenset(_SUFFIX_FORMATS)
"""Every file-name suffix (lower case) of a file of one of :data:`FORMATS`."""
_SNIFF_BYTES = 64 * 1024

__all__ = [
    "EXTENSIONS",
    "FORMATS",
    "MOTION_SUFFIXES",
    "READERS",
    "Source",
    "detect_format",
    "format_suffixes",
    "looks_like_motion",
    "motion_files",
    "read_motion",
    "sniff_format",
    "split_motion_files",
]


def format_suffixes(*formats: str) -> frozenset[str]:
    """The file-name suffixes (lower case) of files of the given formats.

    Raises
    ------
    ValueError
        For a name that is not one of :data:`FORMATS`.
    """
    unknown = [f for f in formats if f not in FORMATS]
    if unknown:
        raise ValueError(f"unknown format {unknown[0]!r}, expected one of {', '.join(FORMATS)}")
    return frozenset(s for s, f in _SUFFIX_FORMATS.items() if f in formats)


def motion_files(paths: Iterable[Path], suffixes: Collection[str] = MOTION_SUFFIXES) -> list[Path]:
    """Expand folders into the motion files under them, keeping the order of ``paths``.

    Parameters
    ----------
    paths : iterable of Path
        Files, kept as given whatever their suffix, and folders, searched recursively.
    suffixes : collection of str
        Lower-case suffixes of the files to take from folders (default: all motion files).

    Returns
    -------
    list of Path
        Each folder's matches sorted, in place of the folder; duplicates are kept.
    """
    out: list[Path] = []
    for path in paths:
        if path.is_dir():
            out.extend(sorted(p for p in path.rglob("*") if p.suffix.lower() in suffixes))
        else:
            out.append(path)
    return out


def looks_like_motion(path: Path) -> bool:
    """Whether a file found in a folder is worth reading as a motion.

    A suffix that names a format (``.bvh``, ``.trc``, ...) is trusted. ``.txt``, which datasets
    also use for their notes and configuration (a ``cfg/*.txt`` beside the takes), counts only
    when its beginning looks like a motion (:func:`sniff_format`), or when it is empty or cannot
    be read (the reader then says what is wrong).
    """
    if path.suffix.lower() != ".txt":
        return True
    try:
        text = _head(path, str(path))
    except MotionFormatError:
        return True
    return not text.strip() or sniff_format(text) is not None


def split_motion_files(
    paths: Iterable[Path], suffixes: Collection[str] = MOTION_SUFFIXES
) -> tuple[list[Path], list[Path]]:
    """:func:`motion_files`, less the files found in folders that are not motion.

    Returns
    -------
    motion : list of Path
        As :func:`motion_files` lists them, without the others.
    others : list of Path
        Files found in folders with a motion suffix that :func:`looks_like_motion` refuses
        (files named directly are always kept).
    """
    motion: list[Path] = []
    others: list[Path] = []
    for path in paths:
        if path.is_dir():
            for found in motion_files([path], suffixes):
                (motion if looks_like_motion(found) else others).append(found)
        else:
            motion.append(path)
    return motion, others


def _head(source: Source, display: str) -> str:
    """The first few kilobytes of the source as text."""
    if isinstance(source, bytes):
        data = source[:_SNIFF_BYTES]
    else:
        try:
            with Path(source).open("rb") as fh:
                data = fh.read(_SNIFF_BYTES)
        except OSError as exc:
            raise MotionFormatError(
                f"cannot read file: {exc.strerror or exc}", file=display
            ) from exc
    return data.decode("utf-8-sig", errors="replace")


def _is_number(token: str) -> bool:
    try:
        float(token)
    except ValueError:
        return False
    return True


def sniff_format(text: str) -> str | None:
    """The format the beginning of a file looks like, or ``None``.

    Parameters
    ----------
    text : str
        The first lines of the file (a partial last line is ignored).
    """
    lines = (line.strip() for line in text.replace("\r", "\n").split("\n"))
    # BVH exporters may open with comment lines, AMC files (CMU's "#!OML:ASF ...") too.
    first = next((line for line in lines if line and not line.startswith(("#", "//"))), "")
    if first.upper().startswith("HIERARCHY"):
        return "bvh"
    if first and first.split()[0].lower() in AMC_KEYWORDS:
        return "asf-amc"
    if first.startswith(("PathFileType", "Frame#")):
        return "trc"
    if first.startswith("{"):
        return "kinect-jsonl"
    tokens = first.split()
    if len(tokens) == 4 and all(_is_number(t) for t in tokens):
        return "msr-action3d"
    return None


def _display_name(source: Source, name: str | None) -> str:
    if name is not None:
        return name
    return "<upload>" if isinstance(source, bytes) else str(source)


def detect_format(source: Source, *, name: str | None = None) -> str:
    """Name the format of a file: one of :data:`FORMATS`.

    Parameters
    ----------
    source : path or bytes
    name : str, optional
        File name of an upload (its extension is used like a path's).

    Raises
    ------
    MotionFormatError
        When neither the extension nor the content is recognised.
    """
    display = _display_name(source, name)
    suffix = Path(display).suffix.lower()
    if suffix in EXTENSIONS:
        return EXTENSIONS[suffix]
    head = _head(source, display)
    sniffed = sniff_format(head)
    if sniffed is not None:
        return sniffed
    if suffix == ".txt":
        return "msr-action3d"
    if _is_asf(head):
        raise MotionFormatError(
            "an ASF skeleton, not a motion: read the AMC files that use it (it is found beside "
            "them, or given as their skeleton)",
            file=display,
        )
    raise MotionFormatError(
        "unknown motion format (expected BVH, TRC, AMC, Kinect JSON lines or MSR Action3D)",
        file=display,
    )


def _is_asf(text: str) -> bool:
    """Whether the first line that is not a comment is an ASF keyword (``:version`` ...)."""
    for line in text.replace("\r", "\n").split("\n"):
        tokens = line.split("#", 1)[0].split()
        if tokens:
            return tokens[0].lower() in ASF_KEYWORDS
    return False


def read_motion(
    source: Source,
    *,
    name: str | None = None,
    fmt: str | None = None,
    limits: ReadLimits = DEFAULT_LIMITS,
    skeleton: Source | AsfSkeleton | None = None,
) -> BvhClip | PointMotion:
    """Read a motion file of any supported format.

    Parameters
    ----------
    source : path or bytes
    name : str, optional
        Name used for the extension and in error messages.
    fmt : str, optional
        One of :data:`FORMATS`, to skip detection.
    limits : ReadLimits
    skeleton : path, bytes or AsfSkeleton, optional
        The ASF skeleton of an AMC motion (needed for bytes; a path's is found beside it).
        Passed to the ASF/AMC reader only, ignored for other formats.

    Returns
    -------
    BvhClip or PointMotion
        A :class:`BvhClip` for BVH, a :class:`PointMotion` for the others.

    Raises
    ------
    MotionFormatError
        An unknown ``fmt`` or format, or anything the chosen reader refuses.
    """
    if fmt is None:
        fmt = detect_format(source, name=name)
    reader = READERS.get(fmt)
    if reader is None:
        raise MotionFormatError(
            f"unknown format {fmt!r}, expected one of {', '.join(FORMATS)}",
            file=_display_name(source, name),
        )
    if fmt == "asf-amc":
        return reader(source, name=name, limits=limits, skeleton=skeleton)
    return reader(source, name=name, limits=limits)
