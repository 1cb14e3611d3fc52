"""Search service functions, shared by the REST routes, the websocket stream and the tests."""

from __future__ import annotations

import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from indexer.body import Body, parse_body
from indexer.catalog import ClipFilter
from indexer.library_index import Hit, LibraryIndex, load_clip
from indexer.methods import DEFAULT_METHOD, METHODS, Method
from mocap_common.settings import Settings
from motion.clip import PointMotion
from motion.errors import MotionFormatError
from motion.formats import detect_format
from motion.formats.asf_amc import AsfSkeleton, read_asf
from motion.formats.kinect_jsonl import frames_from_records
from motion.limits import ReadLimits
from motion.mapping import map_to_common
from motion.normalise import NormalisedMotion, normalise
from motion.pipeline import read_common
from motion.retime import on_uniform_clock
from schemas.api import ClipFilterIn
from service.errors import BadRequestError, NotFoundError
from service.json_body import loads_bounded
from service.paths import public_path


def milliseconds(timings: dict[str, float]) -> dict[str, float]:
    """The stage times of a search (``*_ms``), without its counts (``stretches_compared``)."""
    return {name: value for name, value in timings.items() if name.endswith("_ms")}


def query_limits(settings: Settings) -> ReadLimits:
    """The reader bounds for one query or upload."""
    return ReadLimits(
        max_bytes=settings.max_upload_bytes,
        max_frames=settings.max_query_frames,
        max_joints=settings.max_query_joints,
    )


def check_method(method: str | None) -> Method:
    if method is None:
        return DEFAULT_METHOD
    if method not in METHODS:
        raise BadRequestError(f"unknown method {method!r}; known: {', '.join(METHODS)}")
    return method


def clip_filter(filters: ClipFilterIn | None) -> ClipFilter | None:
    if filters is None or not filters.model_dump(exclude_none=True):
        return None
    return ClipFilter(
        label=filters.label,
        tags=tuple(filters.tags) if filters.tags else None,
        source_contains=filters.source_contains,
        min_duration=filters.min_duration,
        max_duration=filters.max_duration,
    )


def parse_json(body: bytes, *, name: str) -> Any:
    """Strict, bounded JSON (:func:`~service.json_body.loads_bounded`); else a typed error."""
    try:
        return loads_bounded(body)
    except (ValueError, UnicodeDecodeError) as exc:
        raise MotionFormatError(f"not valid JSON: {exc}", file=name) from exc


NamedBytes = tuple[bytes, str]
"""An uploaded part: its data and its file name."""


def upload_skeleton(
    data: bytes, *, filename: str, skeleton: NamedBytes | None, limits: ReadLimits
) -> tuple[str, AsfSkeleton | None]:
    """The upload's format and, for an AMC motion, its ASF skeleton read from ``skeleton``.

    Raises
    ------
    MotionFormatError
        An AMC upload without a skeleton part (naming the part it needs), or an unreadable one.
    """
    fmt = detect_format(data, name=filename)
    if fmt != "asf-amc":
        return fmt, None
    if skeleton is None:
        raise MotionFormatError(
            "an AMC motion needs its ASF skeleton: send the .asf file as a second multipart part "
            "named 'skeleton'",
            file=filename,
        )
    asf_data, asf_name = skeleton
    return fmt, read_asf(asf_data, name=asf_name, limits=limits)


def motion_from_upload(
    data: bytes, *, filename: str, limits: ReadLimits, skeleton: NamedBytes | None = None
) -> tuple[NormalisedMotion, AsfSkeleton | None]:
    """Read, map and normalise an uploaded BVH, TRC, Kinect or AMC file.

    ``skeleton``: the uploaded ASF part of an AMC file (ignored for the other formats). Returns
    the motion and the skeleton it was read with (None but for AMC).
    """
    if len(data) > limits.max_bytes:
        raise BadRequestError(f"{filename}: larger than {limits.max_bytes} bytes")
    fmt, asf = upload_skeleton(data, filename=filename, skeleton=skeleton, limits=limits)
    common = read_common(data, name=filename, fmt=fmt, limits=limits, skeleton=asf)
    return normalise(common, mode="clip"), asf


def motion_from_frames(
    records: Sequence[dict[str, Any]],
    *,
    fps: float | None,
    limits: ReadLimits,
    name: str,
    floor: Sequence[float] | None = None,
) -> NormalisedMotion:
    """Normalise Kinect frame records (the ``schemas/`` wire format).

    ``floor``: the sensor's floor clip plane ``[a, b, c, d]`` (the stream's ``hello``), if any.
    """
    if len(records) > limits.max_frames:
        raise BadRequestError(f"{len(records)} frames; the limit is {limits.max_frames}")
    header: list[dict[str, Any]] = []
    if fps is not None or floor is not None:
        header = [{"format": "kinect-jsonl", "version": 1}]
        if fps is not None:
            header[0]["fps"] = fps
        if floor is not None:
            header[0]["floor"] = list(floor)
    motion: PointMotion = frames_from_records([*header, *records], name=name, limits=limits)
    # a live Kinect drops frames as a recorded one does: rows go onto an even clock first
    return normalise(map_to_common(on_uniform_clock(motion)), mode="clip")


def hits_out(hits: Sequence[Hit], *, roots: Sequence[Path] = ()) -> list[dict[str, Any]]:
    """Ranked hits as the API shows them (source paths made public)."""
    return [
        {"rank": rank, **hit.as_dict(), "source_path": public_path(hit.source_path, roots=roots)}
        for rank, hit in enumerate(hits, 1)
    ]


def run_search(
    *,
    index: LibraryIndex,
    motion: NormalisedMotion,
    k: int,
    method: str | None = None,
    filters: ClipFilter | None = None,
    exclude: Sequence[int] = (),
    query: dict[str, Any],
    read_ms: float = 0.0,
    roots: Sequence[Path] = (),
    body: Body | str | None = None,
    subsequence: bool = False,
) -> dict[str, Any]:
    """Search and shape the response body of :class:`schemas.api.SearchResponse`.

    ``roots``: the folders shown paths are relative to (:func:`service.paths.path_roots`).
    ``body``: the part of the body to match (:func:`indexer.body.parse_body`); a part other
    than the whole body is echoed as the query's ``body``. ``subsequence``: the best stretch
    of each clip, hits with ``start_s`` / ``end_s`` (echoed as the query's ``subsequence``).
    """
    chosen = check_method(method)
    part = parse_body(body)
    hits, timings = index.search(
        motion,
        k=k,
        method=chosen,
        filters=filters,
        exclude=exclude,
        body=part,
        subsequence=subsequence,
    )
    shown = {**query, "frames": motion.n_frames, "fps": motion.fps}
    if not part.is_whole:
        shown["body"] = part.as_dict()
    if subsequence:
        shown["subsequence"] = True
    return {
        "method": chosen,
        "k": k,
        "query": shown,
        "results": hits_out(hits, roots=roots),
        "timings_ms": {"read_ms": read_ms, **milliseconds(timings)},
    }


def search_upload(
    *,
    index: LibraryIndex,
    data: bytes,
    filename: str,
    k: int,
    method: str | None,
    filters: ClipFilter | None,
    limits: ReadLimits,
    roots: Sequence[Path] = (),
    skeleton: NamedBytes | None = None,
    body: Body | str | None = None,
    subsequence: bool = False,
) -> dict[str, Any]:
    start = time.perf_counter()
    motion, asf = motion_from_upload(data, filename=filename, limits=limits, skeleton=skeleton)
    read_ms = (time.perf_counter() - start) * 1e3
    query: dict[str, Any] = {"name": filename, "bytes": len(data)}
    if asf is not None:
        query["skeleton"] = asf.file
    return run_search(
        index=index,
        motion=motion,
        k=k,
        method=method,
        filters=filters,
        query=query,
        read_ms=read_ms,
        roots=roots,
        body=body,
        subsequence=subsequence,
    )


def search_similar(
    *,
    index: LibraryIndex,
    clip_id: int,
    k: int,
    method: str | None,
    filters: ClipFilter | None,
    roots: Sequence[Path] = (),
    body: Body | str | None = None,
    subsequence: bool = False,
) -> dict[str, Any]:
    """Query by example: a library clip against the rest of the library."""
    record = index.bundle.clip(clip_id)
    start = time.perf_counter()
    motion = load_clip_motion(record.source_path)
    read_ms = (time.perf_counter() - start) * 1e3
    return run_search(
        index=index,
        motion=motion,
        k=k,
        method=method,
        filters=filters,
        exclude=[clip_id],
        query={"id": clip_id, "name": public_path(record.source_path, roots=roots)},
        read_ms=read_ms,
        roots=roots,
        body=body,
        subsequence=subsequence,
    )


def load_clip_motion(source_path: str) -> NormalisedMotion:
    path = Path(source_path)
    if not path.is_file():
        raise NotFoundError(f"the clip's source file {path.name} is no longer on the server")
    return load_clip(path).motion
