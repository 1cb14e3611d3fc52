"""“More like this”: search, keep the best results of one skeleton, train a ``synthesis`` job.

Shared by ``POST /v1/search/variants`` (:mod:`service.routers.search_variants`), ``mocap
variants`` (which trains and samples in-process instead of submitting a job) and the tests.

1. The query (an upload, Kinect frames or a library clip) is searched for ``candidates``
   results (default ``4 k``, at most :data:`MAX_CANDIDATES`), on the part of the body that
   ``body`` names (the whole body by default). A library clip is its own best result (distance
   0), so it is trained on too. Subsequence search is refused
   (:class:`SubsequenceVariantsError`): the job trains on whole clips.
2. The results are read, best first, and grouped by skeleton with the synthesis's own test
   (:func:`worker.synthesis.representation.check_training_clips`, pairwise against each group's
   first, best-ranked clip: same joints, hierarchy, channels and frame time, bones within 5 %).
   A result that is not a BVH file, is missing, unreadable or too short to train on is passed
   over with its reason.
3. One group is chosen: ``largest`` (default; ties go to the group holding the better-ranked
   clip) or ``best`` (the group of the best usable result). Its first ``k`` clips, best first,
   are the examples; training compares every example with the first, which is the group's own
   reference, so the job cannot fail with ``SkeletonMismatch``.
4. Fewer than two examples: :class:`~service.errors.TooFewExamplesError` (422).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, model_validator
from pydantic.json_schema import SkipJsonSchema
from sqlalchemy.engine import Engine

from indexer.body import Body, parse_body
from indexer.catalog import ClipFilter
from indexer.errors import ClipNotFoundError
from indexer.library_index import Hit, LibraryIndex
from indexer.methods import Method
from motion.clip import BvhClip
from motion.errors import MotionError
from motion.formats.bvh import read_bvh
from motion.limits import MAX_FPS, MIN_FPS
from motion.normalise import NormalisedMotion
from schemas.api import BodyIn, ClipFilterIn
from schemas.kinect import KinectFrame
from service import search as search_service
from service.errors import (
    InvalidRequestError,
    SubsequenceVariantsError,
    TooFewExamplesError,
)
from service.paths import public_path
from worker.jobs import JobInfo, submit_job
from worker.jobs.enqueue import Enqueuer
from worker.synthesis.errors import SkeletonMismatchError
from worker.synthesis.representation import MIN_FRAMES, check_training_clips

DEFAULT_K = 10
MIN_K = 2
"""Synthesis needs two examples at least."""
MAX_K = 50
MAX_CANDIDATES = 100
"""Results read and grouped by skeleton (each one's BVH is read; a group's first is kept)."""
MIN_EXAMPLES = 2


SkeletonGroup = Literal["largest", "best"]
"""Which skeleton's clips are trained on."""


SUBSEQUENCE_REFUSED = (
    "more like this trains a synthesis job on whole library clips, and a subsequence hit is a "
    "stretch of one: subsequence search is not taken here. Search with POST "
    "/v1/search?subsequence=true, cut the stretches you want into BVH files and submit them to "
    "POST /v1/jobs/synthesis as uploads"
)


class VariantsOptions(BaseModel):
    """The search and synthesis settings of a “more like this” request."""

    model_config = ConfigDict(extra="forbid", strict=True)

    k: Annotated[int, Field(ge=MIN_K, le=MAX_K, description="Most examples to train on")] = (
        DEFAULT_K
    )
    candidates: Annotated[
        int | None,
        Field(
            ge=MIN_K,
            le=MAX_CANDIDATES,
            description="Search results grouped by skeleton (default 4 k, at most 100; ≥ k)",
        ),
    ] = None
    method: Method | None = Field(None, description="Ranking method")
    group: SkeletonGroup = Field(
        "largest",
        description=(
            "`largest`: the skeleton most candidates share (ties: the better-ranked); "
            "`best`: the best usable result's skeleton"
        ),
    )
    variants: Annotated[int, Field(ge=1, le=200, description="Variants to write")] = 5
    seconds: Annotated[float, Field(gt=0.0, le=120.0, description="Length of each variant")] = 5.0
    seed: Annotated[int, Field(ge=0, le=2**32 - 1)] = 0
    loop: bool = Field(False, description="Each variant's end joins its start (cyclic motions)")
    body: BodyIn | None = Field(
        None,
        description=(
            "Search on this part of the body only (docs/retrieval.md, partial-body search): a "
            "part's name (whole, upper, lower, arms, legs, left-arm, right-arm, left-leg, "
            "right-leg), `Joint=weight` pairs such as `HandRight=1,ElbowRight=0.5`, or an "
            "object of joint weights in [0, 1]. It chooses the examples; the job trains on "
            "their whole bodies. A bad value is a 422 (`UnknownBodyPart`, `UnknownJoint`, "
            "`BodyWeight`, `EmptyBody`, `BodyMethod`)."
        ),
        examples=["right-arm", {"HandRight": 1.0, "ElbowRight": 0.5}],
    )
    subsequence: bool = Field(
        False,
        description=(
            "Not taken here: `true` is a 422 `SubsequenceVariants` (the job trains on whole "
            "clips, a subsequence hit is a stretch of one)"
        ),
    )

    def check(self) -> Body:
        """Refuse what cannot be done before any query is read; the body part to search on.

        Raises
        ------
        InvalidRequestError
            ``candidates`` below ``k``.
        SubsequenceVariantsError
            ``subsequence`` asked for.
        BodyError
            A ``body`` that names no part (:func:`indexer.body.parse_body`).
        """
        self.pool()
        if self.subsequence:
            raise SubsequenceVariantsError(SUBSEQUENCE_REFUSED)
        return parse_body(self.body)

    def pool(self) -> int:
        """The number of search results to group (``candidates``, default ``4 k``)."""
        if self.candidates is None:
            return min(MAX_CANDIDATES, 4 * self.k)
        if self.candidates < self.k:
            raise InvalidRequestError(
                f"candidates ({self.candidates}) must be at least k ({self.k})"
            )
        return self.candidates


class VariantsRequest(VariantsOptions):
    """A “more like this” request as JSON: a library clip (``clip_id``) or Kinect ``frames``."""

    model_config = ConfigDict(
        extra="forbid",
        strict=True,
        json_schema_extra={
            # exactly one query (what the validator below checks)
            "oneOf": [{"required": ["clip_id"]}, {"required": ["frames"]}],
            "examples": [
                {"clip_id": 49, "k": 10, "variants": 5, "seconds": 5.0, "seed": 0},
                {
                    "fps": 30.0,
                    "k": 6,
                    "frames": [
                        {"timestamp": t, "joints": [[0.0, 1.0, 2.5]] * 20, "tracking": None}
                        for t in (0.0, 1 / 30)
                    ],
                },
            ],
        },
    )

    # Not nullable in the schema: a query is given (one of the two) or left out.
    clip_id: Annotated[int, Field(ge=0, le=2**62)] | SkipJsonSchema[None] = Field(
        None, description="A library clip as the query"
    )
    frames: Annotated[list[KinectFrame], Field(min_length=2)] | SkipJsonSchema[None] = Field(
        None, description="Kinect frames as the query, in time order"
    )
    fps: Annotated[float | None, Field(ge=MIN_FPS, le=MAX_FPS)] = None
    filters: ClipFilterIn | None = None

    @model_validator(mode="after")
    def _one_query(self) -> VariantsRequest:
        given = [name for name in ("clip_id", "frames") if name in self.model_fields_set]
        if len(given) != 1:
            raise ValueError("give exactly one query: 'clip_id' or 'frames'")
        if getattr(self, given[0]) is None:
            raise ValueError(f"'{given[0]}' must not be null")
        return self


class VariantExample(BaseModel):
    id: int
    rank: int = Field(description="Rank among the search results (1: the closest)")
    score: float = Field(description="Distance to the query (lower is closer)")
    label: str | None
    source_path: str


class PassedOver(BaseModel):
    id: int
    rank: int
    score: float
    reason: str


class SkeletonGroupOut(BaseModel):
    reference: int = Field(description="The group's best-ranked clip, its skeleton's reference")
    clips: list[int] = Field(description="The candidates on that skeleton, best first")
    chosen: bool


class VariantsSubmitted(BaseModel):
    """The job that trains on the chosen results, and how they were chosen."""

    job: JobInfo
    created: bool = Field(description="False when the Idempotency-Key named an existing job")
    status_url: str = Field(description="Poll it until `status` is terminal")
    result_url: str = Field(description="The variants (a zip, or `?file=NAME`) once succeeded")
    query: dict[str, Any]
    method: str
    k: int
    candidates: int = Field(description="Search results grouped by skeleton")
    group: SkeletonGroup
    examples: list[VariantExample] = Field(description="The job's `clip_ids`, best first")
    passed_over: list[PassedOver] = Field(description="Candidates not trained on, and why")
    skeletons: list[SkeletonGroupOut]
    parameters: dict[str, Any] = Field(description="The `synthesis` job's parameters")
    timings_ms: dict[str, float]


@dataclass
class _Group:
    reference: BvhClip
    name: str
    members: list[int] = field(default_factory=list)
    """Indices into the hits."""


@dataclass(frozen=True)
class Selection:
    """The examples chosen from ranked hits (indices into them) and what was passed over."""

    hits: list[Hit]
    examples: list[int]
    passed_over: list[tuple[int, str]]
    groups: list[tuple[int, list[int]]]
    """(reference hit index, member hit indices) per skeleton group, the chosen one first."""


Reader = Callable[[Path], BvhClip]


def _size_then_rank(g: _Group) -> tuple[int, int]:
    """The larger group first; of two as large, the one whose first clip ranks better."""
    return len(g.members), -g.members[0]


def select_examples(
    *,
    hits: Sequence[Hit],
    k: int,
    group: SkeletonGroup = "largest",
    read: Reader = read_bvh,
    roots: Sequence[Path] = (),
) -> Selection:
    """The best ``k`` hits that share one skeleton (see the module's docstring).

    Raises
    ------
    TooFewExamplesError
        Fewer than two hits share the chosen skeleton.
    """
    groups: list[_Group] = []
    passed: dict[int, str] = {}
    for i, hit in enumerate(hits):
        if group == "best" and groups and len(groups[0].members) >= k:
            break  # the best hit's group is full: the rest need not be read
        path = Path(hit.source_path)
        name = public_path(hit.source_path, roots=roots)
        if path.suffix.lower() != ".bvh":
            passed[i] = "not a BVH file (synthesis trains on BVH clips)"
            continue
        if not path.is_file():
            passed[i] = "its source file is no longer on the server"
            continue
        try:
            clip = read(path)
        except MotionError as exc:
            passed[i] = f"unreadable: {exc.kind}: {exc}"
            continue
        except OSError as exc:
            passed[i] = f"unreadable: {exc.strerror or type(exc).__name__}"
            continue
        if clip.n_frames < MIN_FRAMES:
            passed[i] = f"{clip.n_frames} frames; a training clip needs at least {MIN_FRAMES}"
            continue
        for g in groups:
            try:
                check_training_clips([g.reference, clip], [g.name, name])
            except SkeletonMismatchError:
                continue
            g.members.append(i)
            break
        else:
            groups.append(_Group(reference=clip, name=name, members=[i]))
    if not groups:
        reason = "the search returned no clips" if not hits else "none of them is usable"
        raise TooFewExamplesError(
            f"{reason} (of {len(hits)} candidates); synthesis needs {MIN_EXAMPLES} clips of one "
            "skeleton: loosen the filters or add BVH clips"
        )
    chosen = groups[0] if group == "best" else max(groups, key=_size_then_rank)
    largest = max(groups, key=_size_then_rank)
    if len(chosen.members) < MIN_EXAMPLES and len(largest.members) >= MIN_EXAMPLES:
        raise TooFewExamplesError(
            f"the best usable result, clip {hits[chosen.members[0]].id}, is the only one of its "
            f"skeleton among the {len(hits)} closest clips; group 'largest' would take the "
            f"{len(largest.members)} on clip {hits[largest.members[0]].id}'s skeleton"
        )
    if len(chosen.members) < MIN_EXAMPLES:
        raise TooFewExamplesError(
            f"no two of the {len(hits)} closest clips share a skeleton "
            f"({sum(len(g.members) for g in groups)} usable BVH clips on {len(groups)} "
            f"skeletons); synthesis needs {MIN_EXAMPLES} clips of one skeleton: raise "
            f"'candidates' (at most {MAX_CANDIDATES}), loosen the filters or add clips of one "
            "performer"
        )
    examples = chosen.members[:k]
    for i in chosen.members[k:]:
        passed[i] = f"beyond k = {k} on the chosen skeleton"
    for g in groups:
        if g is not chosen:
            for i in g.members:
                passed[i] = (
                    f"another skeleton (that of clip {hits[g.members[0]].id}, "
                    f"{len(g.members)} candidate(s)); the chosen one is clip "
                    f"{hits[chosen.members[0]].id}'s"
                )
    ordered = [chosen, *(g for g in groups if g is not chosen)]
    return Selection(
        hits=list(hits),
        examples=examples,
        passed_over=sorted(passed.items()),
        groups=[(g.members[0], list(g.members)) for g in ordered],
    )


@dataclass(frozen=True)
class Plan:
    """A search and the examples chosen from it: what a “more like this” job trains on."""

    selection: Selection
    query: dict[str, Any]
    method: str
    k: int
    candidates: int
    group: SkeletonGroup
    timings_ms: dict[str, float]

    @property
    def clip_ids(self) -> list[int]:
        return [self.selection.hits[i].id for i in self.selection.examples]

    @property
    def source_paths(self) -> list[Path]:
        """The examples' BVH files (the order training takes them in)."""
        return [Path(self.selection.hits[i].source_path) for i in self.selection.examples]

    def body(self, roots: Sequence[Path] = ()) -> dict[str, Any]:
        """The search side of :class:`VariantsSubmitted`."""
        s = self.selection

        def example(i: int) -> dict[str, Any]:
            hit = s.hits[i]
            return {
                "id": hit.id,
                "rank": i + 1,
                "score": hit.score,
                "label": hit.label,
                "source_path": public_path(hit.source_path, roots=roots),
            }

        return {
            "query": self.query,
            "method": self.method,
            "k": self.k,
            "candidates": self.candidates,
            "group": self.group,
            "examples": [example(i) for i in s.examples],
            "passed_over": [
                {"id": s.hits[i].id, "rank": i + 1, "score": s.hits[i].score, "reason": why}
                for i, why in s.passed_over
            ],
            "skeletons": [
                {
                    "reference": s.hits[ref].id,
                    "clips": [s.hits[i].id for i in members],
                    "chosen": n == 0,
                }
                for n, (ref, members) in enumerate(s.groups)
            ],
            "timings_ms": self.timings_ms,
        }


def plan_variants(
    *,
    index: LibraryIndex,
    motion: NormalisedMotion,
    options: VariantsOptions,
    filters: ClipFilter | None = None,
    query: dict[str, Any],
    read_ms: float = 0.0,
    roots: Sequence[Path] = (),
    read: Reader = read_bvh,
) -> Plan:
    """Search for ``options.pool()`` results (on ``options.body``'s part) and choose the
    examples among them."""
    part = options.check()
    method = search_service.check_method(options.method)
    pool = options.pool()
    hits, timings = index.search(motion, k=pool, method=method, filters=filters, body=part)
    start = time.perf_counter()
    selection = select_examples(hits=hits, k=options.k, group=options.group, read=read, roots=roots)
    group_ms = (time.perf_counter() - start) * 1e3
    shown = {**query, "frames": motion.n_frames, "fps": motion.fps}
    if not part.is_whole:  # as POST /v1/search echoes a part
        shown["body"] = part.as_dict()
    return Plan(
        selection=selection,
        query=shown,
        method=method,
        k=options.k,
        candidates=pool,
        group=options.group,
        timings_ms={
            "read_ms": read_ms,
            **search_service.milliseconds(timings),
            "group_ms": group_ms,
        },
    )


def plan_for_upload(
    *,
    index: LibraryIndex,
    data: bytes,
    filename: str,
    options: VariantsOptions,
    filters: ClipFilter | None,
    limits: Any,
    roots: Sequence[Path] = (),
    skeleton: search_service.NamedBytes | None = None,
) -> Plan:
    """:func:`plan_variants` for an uploaded BVH, TRC, Kinect or AMC (+ ASF) file."""
    start = time.perf_counter()
    motion, asf = search_service.motion_from_upload(
        data, filename=filename, limits=limits, skeleton=skeleton
    )
    query: dict[str, Any] = {"name": filename, "bytes": len(data)}
    if asf is not None:
        query["skeleton"] = asf.file
    return plan_variants(
        index=index,
        motion=motion,
        options=options,
        filters=filters,
        query=query,
        read_ms=(time.perf_counter() - start) * 1e3,
        roots=roots,
    )


def plan_for_frames(
    *,
    index: LibraryIndex,
    records: list[dict[str, Any]],
    fps: float | None,
    options: VariantsOptions,
    filters: ClipFilter | None,
    limits: Any,
    roots: Sequence[Path] = (),
) -> Plan:
    """:func:`plan_variants` for Kinect frame records (the ``schemas/`` wire format)."""
    start = time.perf_counter()
    motion = search_service.motion_from_frames(records, fps=fps, limits=limits, name="body")
    return plan_variants(
        index=index,
        motion=motion,
        options=options,
        filters=filters,
        query={"name": "frames"},
        read_ms=(time.perf_counter() - start) * 1e3,
        roots=roots,
    )


def plan_for_clip(
    *,
    index: LibraryIndex,
    clip_id: int,
    options: VariantsOptions,
    filters: ClipFilter | None,
    roots: Sequence[Path] = (),
) -> Plan:
    """:func:`plan_variants` for a library clip (not excluded: it is its own best result).

    Raises ``ClipNotFound`` (404) for an unknown id.
    """
    try:
        record = index.bundle.clip(clip_id)
    except ClipNotFoundError as exc:
        raise ClipNotFoundError(clip_id) from exc  # without the bundle's path on the server
    start = time.perf_counter()
    motion = search_service.load_clip_motion(record.source_path)
    return plan_variants(
        index=index,
        motion=motion,
        options=options,
        filters=filters,
        query={"id": clip_id, "name": public_path(record.source_path, roots=roots)},
        read_ms=(time.perf_counter() - start) * 1e3,
        roots=roots,
    )


def synthesis_parameters(plan: Plan, options: VariantsOptions) -> dict[str, Any]:
    """The ``synthesis`` job's parameters: the chosen clips and the synthesis settings."""
    parameters: dict[str, Any] = {
        "clip_ids": plan.clip_ids,
        "variants": options.variants,
        "seconds": options.seconds,
        "seed": options.seed,
    }
    if options.loop:  # sent only when asked, so the job's parameters stay as before otherwise
        parameters["loop"] = True
    return parameters


def submit_variants(
    *,
    engine: Engine,
    plan: Plan,
    options: VariantsOptions,
    owner_key_id: str | None = None,
    idempotency_key: str | None = None,
    enqueuer: Enqueuer | None = None,
    roots: Sequence[Path] = (),
    prefix: str = "/v1",
) -> dict[str, Any]:
    """Submit the ``synthesis`` job of ``plan``; the body of :class:`VariantsSubmitted`."""
    parameters = synthesis_parameters(plan, options)
    submission = submit_job(
        engine=engine,
        kind="synthesis",
        parameters=parameters,
        idempotency_key=idempotency_key,
        owner_key_id=owner_key_id,
        enqueuer=enqueuer,
    )
    job = submission.job
    return VariantsSubmitted.model_validate(
        {
            "job": job,
            "created": submission.created,
            "status_url": f"{prefix}/jobs/{job.id}",
            "result_url": f"{prefix}/jobs/{job.id}/result",
            "parameters": job.parameters,
            **plan.body(roots),
        }
    ).model_dump(mode="json")
