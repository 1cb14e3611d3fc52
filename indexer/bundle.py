"""Index bundles: one directory with a clip catalog, a FAISS index, per-clip arrays and a model.

Layout of a bundle directory ``DIR``::

    manifest.json                format, version, parameters, counts, sha256 and size of each file
    catalog.sqlite               the clip catalog (:mod:`indexer.catalog`)
    vectors.faiss                the first stage, one float32 vector per clip: IndexIDMap2 over
                                 IndexFlat (L2 or L1), or IndexIVFFlat above a library size
                                 (manifest ``index.first_stage``, :mod:`indexer.ann`)
    ids.npy                      int64 clip ids, ascending: row ``i`` of every array is ``ids[i]``
    arrays/NAME.bin              a ragged per-clip array: the rows of all clips, raw, C order
    arrays/NAME.offsets.npy      int64, ``n + 1`` row offsets of each clip into ``NAME.bin``
    model/...                    the caller's learned model files (checksummed, not interpreted)

``NAME`` is ``sequence`` for the per-frame feature sequences used for re-ranking, and
``extra.<extra>.<part>`` for the parts of a named extra (e.g. a sparse descriptor's keys and
values). The manifest records each array's dtype, trailing shape and row count, so
``np.memmap(path, dtype, shape=(rows, *tail))`` reads a ``.bin`` file without this module.

The manifest's ``index`` entry names the vector index: ``factory`` (``"IDMap2,Flat"`` or
``"IVF<nlist>,Flat"``), ``metric``, ``dim`` and ``first_stage`` — ``{"kind": "flat"}`` or the
IVF setting it was built with (``kind`` ``"ivf-flat"``, ``nlist``, ``nprobe``, ``trained_on``,
``train_size``, ``seed``), which is what it searches with. A manifest without ``first_stage``
(bundles written before it existed) is flat. The writer picks the kind at each commit from its
:class:`indexer.ann.AnnPolicy` (flat up to 50,000 clips by default); an IVF index holds the clip
ids itself (no ``IndexIDMap2``) and stores the full vectors, so nothing is quantized.

Guarantees
----------
* **A half-written bundle is never at DIR.** A writer builds the new version in a sibling
  ``DIR.tmp-<random>`` (same filesystem), fsyncs every file and directory, writes
  ``manifest.json`` last, then moves it into place.
* **Atomic replacement.** On Linux an existing ``DIR`` is replaced by one
  ``renameat2(RENAME_EXCHANGE)`` call: at every instant, and after a crash at any point, ``DIR``
  names either the complete old bundle or the complete new one (the parent directory is fsynced
  right after, so once :meth:`BundleWriter.commit` returns the new one is durable). The old
  version, now at ``DIR.tmp-<random>``, is deleted afterwards. Where the exchange is unsupported,
  two renames are used (``DIR`` → ``DIR.old-<random>``, then ``DIR.tmp-<random>`` → ``DIR``):
  ``DIR`` is missing for the microseconds between them, and :meth:`IndexBundle.open` waits and
  retries while a ``DIR.old-*`` sibling exists; after a crash between the two renames the next
  writer puts the old version back.
* **Readers take no lock and see one version.** :meth:`IndexBundle.open` opens the directory
  once, opens every file relative to it before reading any, loads the catalog and the FAISS
  index into memory and memory-maps the arrays. It never looks at a path again, so a reader
  keeps working on the version it opened after a swap and after that version's files are
  deleted (POSIX keeps open and mapped files alive). If the version it pinned disappears while
  it is opening, it starts over on the new one.
* **Refusal of damage.** ``open`` checks the manifest's format and version, the presence, size
  and sha256 of every listed file, and that the catalog, ``ids.npy``, the FAISS index and every
  array agree on the clips; any problem raises :class:`CorruptBundleError` naming the file.
* **Writers are serialised.** :meth:`IndexBundle.create` and :meth:`IndexBundle.update` hold an
  exclusive ``flock`` on ``DIR.lock`` until commit or abort (the kernel drops it if the process
  dies); ``update`` reads the current version only after taking it, so no update is lost. A
  writer removes the leftovers of crashed writers (``DIR.tmp-*``, ``DIR.old-*``); readers ignore
  them.
* **Ids are never reused** at one path: the manifest keeps the next id, and a rebuild with
  ``create`` over an existing bundle continues from it.
* Committed files are never modified, which is what makes hard-linking unchanged array data
  into the next version safe. Not covered: network filesystems whose ``flock`` or rename
  semantics differ, a ``DIR`` that is itself a symbolic link (the link would be replaced by
  the directory), and writing into a committed bundle by hand.

Subsequence search (:mod:`indexer.subsequence`) may keep its windowing beside these files,
outside the manifest: ``subsequence.json`` + ``subsequence.npz``, written after a commit by
``mocap index build --subsequence`` (atomic replace). They record the checksums of ``ids.npy``
and ``arrays/sequence.bin`` they were computed from and are ignored when those differ; the next
writer's swap leaves them behind with the old version. This module never reads them.
"""

from __future__ import annotations

import copy
import ctypes
import dataclasses
import errno
import fcntl
import glob
import hashlib
import importlib.metadata
import io
import json
import math
import mmap
import os
import platform
import re
import secrets
import shutil
import sys
import time
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path, PurePosixPath
from types import TracebackType
from typing import Any, Literal, Self

import faiss
import numpy as np
import sqlalchemy
from numpy.typing import ArrayLike, NDArray

from indexer import ann
from indexer.ann import DEFAULT_POLICY, AnnPolicy, IvfSetting
from indexer.catalog import Catalog, ClipFilter, ClipRecord
from indexer.errors import (
    BundleError,
    BundleLockedError,
    CatalogFormatError,
    ClipNotFoundError,
    CorruptBundleError,
    DuplicateClipError,
)
from mocap_common.threads import single_thread_faiss

FORMAT_NAME = "mocap-index"
FORMAT_VERSION = 1
MANIFEST = "manifest.json"
CATALOG = "catalog.sqlite"
VECTORS = "vectors.faiss"
IDS = "ids.npy"
ARRAYS_DIR = "arrays"
MODEL_DIR = "model"
SEQUENCE = "sequence"
METRICS: dict[str, int] = {"l2": faiss.METRIC_L2, "l1": faiss.METRIC_L1}
"""Supported metrics; ``"l2"`` distances are squared (FAISS's convention)."""

Metric = Literal["l2", "l1"]
IdArray = NDArray[np.int64]
Float32Array = NDArray[np.float32]
FileEntry = dict[str, Any]

_CHUNK = 64 << 20
_CATALOG_BATCH = 4096
_OPEN_ATTEMPTS = 30  # with growing pauses: about 0.5 s in all
_HEX_DIGEST = re.compile(r"[0-9a-f]{64}")
_LOCK_POLL_S = 0.05
_RENAME_EXCHANGE = 2


class _SwappedError(Exception):
    """The version being opened was replaced under the reader; open again."""


# ------------------------------------------------------------------------------- file helpers


def hash_file(path: str | Path) -> str:
    """The SHA-256 of a file's bytes, as the catalog's ``content_hash`` expects it."""
    with Path(path).open("rb") as fh:
        return hashlib.file_digest(fh, "sha256").hexdigest()


class _HashingWriter:
    """A new file (never an existing one: it may be a hard link) written, hashed and sized."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._fh = path.open("xb")
        self._sha = hashlib.sha256()
        self.size = 0
        self._entry: FileEntry | None = None

    def write(self, data: bytes | memoryview | NDArray[Any]) -> None:
        view = (data.data if isinstance(data, np.ndarray) else memoryview(data)).cast("B")
        for start in range(0, len(view), _CHUNK):
            chunk = view[start : start + _CHUNK]
            self._sha.update(chunk)
            self._fh.write(chunk)
        self.size += len(view)

    def close(self, *, sync: bool = True) -> FileEntry:
        if self._entry is None:
            self._fh.flush()
            if sync:
                os.fsync(self._fh.fileno())
            self._fh.close()
            self._entry = {"sha256": self._sha.hexdigest(), "bytes": self.size}
        return self._entry


def _write_file(path: Path, data: bytes | NDArray[Any]) -> FileEntry:
    out = _HashingWriter(path)
    out.write(data)
    return out.close()


def _npy_bytes(array: NDArray[Any]) -> bytes:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array), allow_pickle=False)
    return buf.getvalue()


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY | os.O_DIRECTORY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _read_fd(fd: int, size: int) -> bytes:
    chunks = []
    done = 0
    while done < size:
        chunk = os.pread(fd, min(_CHUNK, size - done), done)
        if not chunk:
            break
        chunks.append(chunk)
        done += len(chunk)
    return b"".join(chunks)


def _sha256_fd(fd: int) -> str:
    with os.fdopen(os.dup(fd), "rb") as fh:
        fh.seek(0)
        return hashlib.file_digest(fh, "sha256").hexdigest()


def _now() -> str:
    return datetime.now(UTC).isoformat(timespec="seconds")


def _software() -> dict[str, str]:
    try:
        own = importlib.metadata.version("mocap-service")
    except importlib.metadata.PackageNotFoundError:
        own = "unknown"
    return {
        "mocap-service": own,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "faiss": faiss.__version__,
        "sqlalchemy": sqlalchemy.__version__,
    }


def _siblings(final: Path, kind: str) -> list[Path]:
    return sorted(final.parent.glob(f"{glob.escape(final.name)}.{kind}-*"))


# ------------------------------------------------------------------------- locking and swapping


class _Lock:
    """An exclusive ``flock`` on ``DIR.lock``; the file stays, only the lock comes and goes."""

    def __init__(self, final: Path, timeout: float) -> None:
        self.path = final.with_name(f"{final.name}.lock")
        self._fd: int | None = os.open(self.path, os.O_RDWR | os.O_CREAT, 0o644)
        deadline = time.monotonic() + timeout
        while True:
            try:
                fcntl.flock(self._fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
                break
            except BlockingIOError:
                if time.monotonic() >= deadline:
                    holder = self._holder()
                    self.release()
                    raise BundleLockedError(self.path, timeout=timeout, holder=holder) from None
                time.sleep(_LOCK_POLL_S)
        os.ftruncate(self._fd, 0)
        os.pwrite(self._fd, f"{os.getpid()}\n".encode(), 0)

    def _holder(self) -> int | None:
        try:
            return int(self.path.read_text().strip())
        except (OSError, ValueError):
            return None

    def release(self) -> None:
        if self._fd is not None:
            os.close(self._fd)  # closing the descriptor drops the flock
            self._fd = None


def _exchange(a: Path, b: Path) -> bool:
    """Swap two paths in one system call; ``False`` where the system cannot."""
    if not sys.platform.startswith("linux"):
        return False
    libc = ctypes.CDLL(None, use_errno=True)
    renameat2 = getattr(libc, "renameat2", None)
    if renameat2 is None:
        return False
    at_fdcwd = -100
    if renameat2(at_fdcwd, os.fsencode(a), at_fdcwd, os.fsencode(b), _RENAME_EXCHANGE) == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(a))


def _swap_into_place(tmp: Path, final: Path) -> Path | None:
    """Put the complete bundle ``tmp`` at ``final``; return where the old version now is."""
    if not final.exists():
        os.rename(tmp, final)
        old = None
    elif _exchange(tmp, final):
        old = tmp
    else:
        old = final.with_name(f"{final.name}.old-{secrets.token_hex(6)}")
        os.rename(final, old)
        os.rename(tmp, final)
    _fsync_dir(final.parent)
    return old


def _remove_tree(path: Path) -> None:
    shutil.rmtree(path, ignore_errors=True)


def _recover(final: Path) -> None:
    """Under the lock: undo a two-step swap cut in half, delete crashed writers' leftovers."""
    olds = [p for p in _siblings(final, "old") if (p / MANIFEST).is_file()]
    if not final.exists() and olds:
        newest = max(olds, key=lambda p: p.stat().st_mtime)
        os.rename(newest, final)
        _fsync_dir(final.parent)
    for leftover in [*_siblings(final, "tmp"), *_siblings(final, "old")]:
        _remove_tree(leftover)


# ---------------------------------------------------------------------------- ragged arrays


@dataclass(frozen=True)
class _ArraySpec:
    """The element type and trailing shape of one ragged array; rows are ``(n_i, *tail)``."""

    dtype: np.dtype[Any]
    tail: tuple[int, ...]

    @property
    def row_bytes(self) -> int:
        return self.dtype.itemsize * math.prod(self.tail)

    def to_json(self, rows: int) -> dict[str, Any]:
        return {"dtype": self.dtype.str, "tail": list(self.tail), "rows": rows}

    @classmethod
    def from_json(cls, data: Mapping[str, Any]) -> _ArraySpec:
        return cls(np.dtype(data["dtype"]), tuple(int(t) for t in data["tail"]))

    def coerce(self, value: ArrayLike, what: str) -> NDArray[Any]:
        arr = np.asarray(value)
        if arr.shape[1:] != self.tail:
            raise ValueError(f"{what}: rows of shape {arr.shape[1:]}, the bundle has {self.tail}")
        if not np.can_cast(arr.dtype, self.dtype, casting="same_kind"):
            raise ValueError(f"{what}: dtype {arr.dtype} does not fit the bundle's {self.dtype}")
        return np.ascontiguousarray(arr, dtype=self.dtype)


@dataclass
class _Ragged:
    """Per-clip variable-length rows over one flat array (usually a read-only memory map)."""

    spec: _ArraySpec
    data: NDArray[Any]
    offsets: IdArray

    @classmethod
    def empty(cls, spec: _ArraySpec, n_clips: int) -> _Ragged:
        return cls(spec, np.empty((0, *spec.tail), spec.dtype), np.zeros(n_clips + 1, np.int64))

    @classmethod
    def mapped(cls, spec: _ArraySpec, fd: int, offsets: IdArray) -> _Ragged:
        rows = int(offsets[-1])
        if rows == 0:
            return cls(spec, np.empty((0, *spec.tail), spec.dtype), offsets)
        buf = mmap.mmap(fd, 0, access=mmap.ACCESS_READ)
        if hasattr(mmap, "MADV_RANDOM"):
            buf.madvise(mmap.MADV_RANDOM)  # clips are read one by one: readahead only wastes IO
        data: NDArray[Any] = np.ndarray((rows, *spec.tail), dtype=spec.dtype, buffer=buf)
        return cls(spec, data, offsets)

    def row(self, i: int) -> NDArray[Any]:
        return self.data[self.offsets[i] : self.offsets[i + 1]]

    def lengths(self) -> IdArray:
        return np.diff(self.offsets)


class _Spill:
    """New rows of one array, appended to a file (and hashed) as clips arrive."""

    def __init__(self, path: Path, n_before: int) -> None:
        self.path = path
        self.lengths: list[int] = [0] * n_before
        self._out = _HashingWriter(path)

    def append(self, rows: NDArray[Any] | None) -> None:
        if rows is None or len(rows) == 0:
            self.lengths.append(0)
            return
        self._out.write(rows)
        self.lengths.append(len(rows))

    @property
    def nbytes(self) -> int:
        return self._out.size

    def finish(self, *, sync: bool) -> FileEntry:
        return self._out.close(sync=sync)


def _runs(mask: NDArray[np.bool_]) -> list[tuple[int, int]]:
    """``[start, stop)`` of each run of ``True``."""
    edges = np.flatnonzero(np.diff(np.concatenate(([0], mask.astype(np.int8), [0]))))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2], strict=True)]


def _offsets_of(lengths: ArrayLike) -> IdArray:
    return np.concatenate(([0], np.cumsum(lengths, dtype=np.int64))).astype(np.int64)


@dataclass(frozen=True)
class _Rows:
    """Rows of one array in a raw file (``None``: all empty), and which of them to keep."""

    path: Path | None
    offsets: IdArray
    keep: NDArray[np.bool_]


def _write_kept(target: Path, row_bytes: int, sources: Sequence[_Rows]) -> FileEntry:
    """Write the kept rows of each source, in order, into a new file.

    Reads go through a bounded buffer rather than a memory map, so copying a large array
    does not pull it into the process's resident set.
    """
    out = _HashingWriter(target)
    # Sized to what is copied: zeroing a 64 MiB buffer per array cost most of a small commit.
    total = sum(
        int(source.offsets[stop] - source.offsets[start]) * row_bytes
        for source in sources
        if source.path is not None
        for start, stop in _runs(source.keep)
    )
    buf = memoryview(bytearray(max(1, min(_CHUNK, total))))
    for source in sources:
        if source.path is None:
            continue
        with source.path.open("rb", buffering=0) as fh:
            for start, stop in _runs(source.keep):
                begin, end = source.offsets[start] * row_bytes, source.offsets[stop] * row_bytes
                fh.seek(begin)
                while begin < end:
                    n = fh.readinto(buf[: min(len(buf), end - begin)])
                    if not n:
                        raise BundleError("shorter than its offsets say", path=source.path)
                    out.write(buf[:n])
                    begin += n
    return out.close()


def _array_file(name: str) -> str:
    return f"{ARRAYS_DIR}/{name}.bin"


def _offsets_file(name: str) -> str:
    return f"{ARRAYS_DIR}/{name}.offsets.npy"


def _extra_array(extra: str, part: int) -> str:
    return f"extra.{extra}.{part}"


def _check_name(name: str) -> str:
    if not name or not all(c.isascii() and (c.isalnum() or c in "_-") for c in name):
        raise ValueError(f"extra name {name!r}: use letters, digits, '_' and '-' only")
    return name


# -------------------------------------------------------------------------------- the reader


class IndexBundle:
    """A verified, read-only bundle; see the module docstring for what ``open`` guarantees.

    Use :meth:`open` to read, :meth:`create` and :meth:`update` to write. An open bundle holds
    its catalog and vectors in memory and its arrays memory-mapped; it is safe to query from
    several threads.
    """

    def __init__(
        self,
        path: Path,
        manifest: dict[str, Any],
        catalog: Catalog,
        index: Any,
        ids: IdArray,
        arrays: dict[str, _Ragged],
        model: dict[str, bytes],
    ) -> None:
        self.path = path
        self._manifest = manifest
        self._catalog = catalog
        self._index = index
        self._ids = ids
        self._ids.flags.writeable = False
        self._arrays = arrays
        self._model = model
        self._setting = ann.setting_of(manifest["index"])

    # --- writing entry points

    @classmethod
    def create(
        cls,
        path: str | Path,
        *,
        method: Mapping[str, Any],
        metric: Metric,
        dim: int,
        lock_timeout: float = 10.0,
        first_stage: AnnPolicy = DEFAULT_POLICY,
    ) -> BundleWriter:
        """Start building a new bundle at ``path`` (replacing any bundle there on commit).

        Parameters
        ----------
        path : str or Path
            The bundle directory; it must not exist, be empty, or hold a bundle.
        method : mapping
            The retrieval method's parameters (JSON-serialisable), recorded in the manifest.
        metric : {"l2", "l1"}
        dim : int
            Length of each clip's vector.
        lock_timeout : float
            Seconds to wait for another writer.
        first_stage : AnnPolicy
            Which vector index the committed bundle gets for its size (:mod:`indexer.ann`).

        Returns
        -------
        BundleWriter

        Raises
        ------
        BundleLockedError
        BundleError
            When ``path`` holds something other than a bundle.
        """
        if metric not in METRICS:
            raise ValueError(f"metric {metric!r}: choose one of {sorted(METRICS)}")
        if dim <= 0:
            raise ValueError(f"dim must be positive, got {dim}")
        method = _json_copy(method, "method")
        final = Path(path).absolute()
        final.parent.mkdir(parents=True, exist_ok=True)
        lock = _Lock(final, lock_timeout)
        try:
            _recover(final)
            next_id = _replaceable_next_id(final)
            index = ann.flat_index(dim, METRICS[metric])
            header = {"created": _now(), "method": method, "metric": metric, "dim": dim}
            return BundleWriter(
                final, lock, header, index=index, next_id=next_id, policy=first_stage
            )
        except BaseException:
            lock.release()
            raise

    @classmethod
    def update(
        cls,
        path: str | Path,
        *,
        method: Mapping[str, Any] | None = None,
        lock_timeout: float = 10.0,
        verify: bool = True,
        first_stage: AnnPolicy = DEFAULT_POLICY,
    ) -> BundleWriter:
        """Start changing an existing bundle: add and remove clips, keep the dictionary.

        Parameters
        ----------
        path : str or Path
        method : mapping, optional
            New method parameters for the manifest; the current ones when omitted.
        lock_timeout : float
        verify : bool
            Verify the current version's checksums before building on it.
        first_stage : AnnPolicy
            Which vector index the next version gets for its size: an index the policy keeps
            is added to, otherwise it is rebuilt from all vectors (:meth:`AnnPolicy.keeps`).

        Returns
        -------
        BundleWriter

        Raises
        ------
        BundleLockedError
        CorruptBundleError
        """
        final = Path(path).absolute()
        if not final.parent.is_dir():
            raise BundleError("no index bundle here", path=final)
        lock = _Lock(final, lock_timeout)
        try:
            _recover(final)
            base = cls.open(final, verify=verify)
            header = {
                "created": base.manifest["created"],
                "method": base.method if method is None else _json_copy(method, "method"),
                "metric": base.metric,
                "dim": base.dim,
            }
            return BundleWriter(
                final,
                lock,
                header,
                index=faiss.clone_index(base._index),
                next_id=int(base._manifest["next_id"]),
                base=base,
                policy=first_stage,
            )
        except BaseException:
            lock.release()
            raise

    # --- opening

    @classmethod
    def open(cls, path: str | Path, *, verify: bool = True) -> IndexBundle:
        """Open and check a bundle.

        Parameters
        ----------
        path : str or Path
        verify : bool
            Check every file's sha256. Sizes, counts and structure are always checked; turn
            this off only for a bundle this process has just verified or written.

        Returns
        -------
        IndexBundle

        Raises
        ------
        CorruptBundleError
            Naming the file that is missing, truncated, altered or inconsistent.
        BundleError
            When there is no bundle at ``path``.
        """
        root = Path(path).absolute()
        for attempt in range(_OPEN_ATTEMPTS):
            try:
                return _Loader(root, verify=verify).load()
            except _SwappedError:
                time.sleep(0.001 * (attempt + 1))
        olds = _siblings(root, "old")
        if olds:
            raise BundleError(
                f"missing: a swap was interrupted; {olds[-1].name} holds the previous version "
                "and the next writer (update or create) puts it back",
                path=root,
            )
        raise BundleError("the bundle kept being replaced while it was opened", path=root)

    # --- metadata

    @property
    def manifest(self) -> dict[str, Any]:
        """A copy of the manifest."""
        return copy.deepcopy(self._manifest)

    @property
    def method(self) -> dict[str, Any]:
        method: dict[str, Any] = copy.deepcopy(self._manifest["method"])
        return method

    @property
    def metric(self) -> Metric:
        metric: Metric = self._manifest["index"]["metric"]
        return metric

    @property
    def dim(self) -> int:
        return int(self._manifest["index"]["dim"])

    @property
    def first_stage(self) -> dict[str, Any]:
        """The vector index's kind and parameters (the manifest's ``index.first_stage``)."""
        return self._setting.to_json() if self._setting is not None else {"kind": "flat"}

    @property
    def ids(self) -> IdArray:
        """All clip ids, ascending (read-only)."""
        return self._ids

    @property
    def extra_names(self) -> list[str]:
        return sorted(self._manifest["extras"])

    @property
    def has_sequences(self) -> bool:
        return SEQUENCE in self._arrays

    def __len__(self) -> int:
        return len(self._ids)

    def __contains__(self, clip_id: object) -> bool:
        return isinstance(clip_id, int | np.integer) and self._row_or_none(int(clip_id)) is not None

    def __repr__(self) -> str:
        return f"IndexBundle({str(self.path)!r}, clips={len(self)}, metric={self.metric!r})"

    def _row_or_none(self, clip_id: int) -> int | None:
        i = int(np.searchsorted(self._ids, clip_id))
        return i if i < len(self._ids) and self._ids[i] == clip_id else None

    def _row(self, clip_id: int) -> int:
        row = self._row_or_none(int(clip_id))
        if row is None:
            raise ClipNotFoundError(int(clip_id), bundle=self.path)
        return row

    def _check_ids(self, wanted: IdArray) -> None:
        if len(wanted) and not len(self._ids):
            raise ClipNotFoundError(int(wanted[0]), bundle=self.path)
        rows = np.minimum(np.searchsorted(self._ids, wanted), len(self._ids) - 1)
        bad = self._ids[rows] != wanted
        if bad.any():
            raise ClipNotFoundError(int(wanted[bad][0]), bundle=self.path)

    # --- catalog

    def clip(self, clip_id: int) -> ClipRecord:
        """The catalog record of one clip; :class:`ClipNotFoundError` when absent."""
        record = self._catalog.get(clip_id)
        if record is None:
            raise ClipNotFoundError(int(clip_id), bundle=self.path)
        return record

    def records(self, ids: Iterable[int]) -> list[ClipRecord]:
        """The records of ``ids`` in the given order (e.g. to decorate search hits)."""
        wanted = [int(i) for i in ids]
        found = self._catalog.get_many(wanted)
        for clip_id in wanted:
            if clip_id not in found:
                raise ClipNotFoundError(clip_id, bundle=self.path)
        return [found[i] for i in wanted]

    def clips(
        self,
        *,
        label: str | None = None,
        tags: str | Sequence[str] | None = None,
        source_contains: str | None = None,
        min_duration: float | None = None,
        max_duration: float | None = None,
        limit: int | None = None,
        offset: int = 0,
    ) -> list[ClipRecord]:
        """Clips meeting every given criterion (see :class:`ClipFilter`), in id order."""
        filters = ClipFilter(
            label=label,
            tags=_tag_tuple(tags) if tags is not None else None,
            source_contains=source_contains,
            min_duration=min_duration,
            max_duration=max_duration,
        )
        return self._catalog.find(filters, limit=limit, offset=offset)

    def ids_matching(self, filters: ClipFilter | None = None) -> IdArray:
        """Ids of the clips meeting ``filters`` (all clips when omitted), ascending."""
        return self._catalog.ids(filters)

    # --- vectors

    def vector_search(
        self,
        query_vec: ArrayLike,
        k: int,
        *,
        allowed_ids: ArrayLike | None = None,
        exact: bool = False,
        nprobe: int | None = None,
    ) -> tuple[IdArray, Float32Array]:
        """The ``k`` nearest clips by the bundle's metric (approximate above the IVF threshold).

        Parameters
        ----------
        query_vec : array_like, shape (dim,) or (n_queries, dim)
        k : int
        allowed_ids : array_like of int, optional
            Search only these clips (a FAISS ``IDSelector``; unknown ids are ignored). In an IVF
            bundle, up to 20,000 allowed clips are compared exactly.
        exact : bool
            Scan every inverted list of an IVF bundle (the flat answer; a reference for
            benchmarks). A flat bundle is always exact.
        nprobe : int, optional
            Lists scanned in an IVF bundle instead of the manifest's ``nprobe`` (a benchmark's
            sweep); ignored by a flat bundle.

        Returns
        -------
        ids : ndarray of int64
        distances : ndarray of float32
            Ascending (squared for ``"l2"``). For a 1-D query, 1-D arrays of the hits found
            (at most ``k``); for a 2-D query, shape ``(n_queries, k)`` padded with id ``-1`` and
            distance ``inf``.
        """
        queries = np.ascontiguousarray(query_vec, dtype=np.float32)
        single = queries.ndim == 1
        queries = queries.reshape(1, -1) if single else queries
        if queries.ndim != 2 or queries.shape[1] != self.dim:
            raise ValueError(
                f"query of shape {np.shape(query_vec)}, the bundle's dim is {self.dim}"
            )
        allowed = None
        if allowed_ids is not None:
            allowed = np.intersect1d(np.asarray(allowed_ids, dtype=np.int64), self._ids)
            if len(allowed) == 0:
                k = 0
        if k <= 0 or len(self) == 0:
            ids = np.full((len(queries), max(k, 0)), -1, np.int64)
            dist = np.full(ids.shape, np.inf, np.float32)
        else:
            setting = self._setting
            if setting is not None and nprobe is not None:
                setting = dataclasses.replace(setting, nprobe=max(1, min(nprobe, setting.nlist)))
            dist, ids = ann.search(self._index, setting, queries, k, allowed=allowed, exact=exact)
            dist[ids < 0] = np.inf
        if single:
            hits = ids[0] >= 0
            return ids[0][hits], dist[0][hits]
        return ids, dist

    def vectors(self, ids: ArrayLike) -> Float32Array:
        """The stored vectors of ``ids``, shape ``(len(ids), dim)``."""
        wanted = np.asarray(ids, dtype=np.int64).reshape(-1)
        if len(wanted) == 0:
            return np.empty((0, self.dim), np.float32)
        self._check_ids(wanted)
        out: Float32Array = self._index.reconstruct_batch(wanted)
        return out

    # --- arrays

    def sequence(self, clip_id: int) -> Float32Array:
        """The clip's per-frame sequence, ``(n_frames, d)``: a read-only view of the mapped file."""
        if SEQUENCE not in self._arrays:
            raise KeyError(f"{self.path}: this bundle stores no sequences")
        out: Float32Array = self._arrays[SEQUENCE].row(self._row(clip_id))
        return out

    def packed_sequences(self) -> tuple[Float32Array, IdArray]:
        """Every clip's sequence in one read-only ``(total_frames, d)`` array, and the row offsets.

        Clip at position ``i`` of :attr:`ids` spans rows ``offsets[i]:offsets[i + 1]``: no copy,
        so a ranking can read the candidates straight from the mapped file.
        """
        if SEQUENCE not in self._arrays:
            raise KeyError(f"{self.path}: this bundle stores no sequences")
        ragged = self._arrays[SEQUENCE]
        data: Float32Array = ragged.data
        return data, ragged.offsets

    def extra(self, name: str, clip_id: int) -> tuple[NDArray[Any], ...]:
        """The parts of the clip's extra ``name`` (read-only views; empty if never given)."""
        parts = self._manifest["extras"].get(name)
        if parts is None:
            raise KeyError(f"{self.path}: no extra {name!r} (has {self.extra_names})")
        row = self._row(clip_id)
        return tuple(self._arrays[_extra_array(name, j)].row(row) for j in range(parts))

    # --- model files

    @property
    def model_files(self) -> list[str]:
        """Names of the model files, relative to ``model/``."""
        return sorted(self._model)

    def model_bytes(self, name: str) -> bytes:
        """A model file's content as verified at open (consistent with this version)."""
        try:
            return self._model[name]
        except KeyError:
            raise KeyError(
                f"{self.path}: no model file {name!r} (has {self.model_files})"
            ) from None

    def model_path(self, name: str) -> Path:
        """Where a model file is on disk; a later commit may replace it (prefer model_bytes)."""
        if name not in self._model:
            raise KeyError(f"{self.path}: no model file {name!r} (has {self.model_files})")
        return self.path / MODEL_DIR / name

    def close(self) -> None:
        """Release the catalog; arrays are unmapped when their last view is garbage."""
        self._catalog.close()
        self._arrays = {}

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _json_copy(value: Mapping[str, Any], what: str) -> dict[str, Any]:
    try:
        copied: dict[str, Any] = json.loads(json.dumps(dict(value)))
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{what} must be JSON-serialisable: {exc}") from exc
    return copied


def _tag_tuple(tags: str | Sequence[str] | None) -> tuple[str, ...]:
    if tags is None:
        return ()
    items = (tags,) if isinstance(tags, str) else tuple(tags)
    if not all(isinstance(t, str) and t for t in items):
        raise ValueError(f"tags must be non-empty strings, got {items!r}")
    return tuple(dict.fromkeys(items))


def _replaceable_next_id(final: Path) -> int:
    """Where ids go on when ``create`` replaces what is at ``final`` (1 for a fresh path).

    Raises :class:`BundleError` when ``final`` holds something that is not a bundle.
    """
    if not final.exists():
        return 1
    if not final.is_dir():
        raise BundleError("exists and is not a directory", path=final)
    manifest_path = final / MANIFEST
    if not manifest_path.is_file():
        if any(final.iterdir()):
            raise BundleError("is a non-empty directory that is not an index bundle", path=final)
        return 1
    try:
        return max(1, int(json.loads(manifest_path.read_text())["next_id"]))
    except (OSError, ValueError, KeyError, TypeError):
        return 1  # a damaged bundle being rebuilt: its ids were never served from this manifest


# ------------------------------------------------------------------------------- the loader


class _Loader:
    """One attempt at opening a bundle, pinned to one directory version."""

    def __init__(self, root: Path, *, verify: bool) -> None:
        self.root = root
        self.verify = verify
        self.dir_fd = -1

    def corrupt(self, file: str, reason: str) -> CorruptBundleError:
        return CorruptBundleError(reason, bundle=self.root, file=file)

    def swapped(self) -> bool:
        pinned = os.fstat(self.dir_fd)
        try:
            current = os.stat(self.root)
        except FileNotFoundError:
            return True
        return (pinned.st_dev, pinned.st_ino) != (current.st_dev, current.st_ino)

    def open_file(self, name: str) -> int:
        try:
            return os.open(name, os.O_RDONLY, dir_fd=self.dir_fd)
        except FileNotFoundError:
            if self.swapped():
                raise _SwappedError from None
            raise self.corrupt(name, "missing (incomplete or damaged bundle)") from None
        except OSError as exc:
            raise self.corrupt(name, f"cannot be read ({exc.strerror})") from None

    def load(self) -> IndexBundle:
        try:
            self.dir_fd = os.open(self.root, os.O_RDONLY | os.O_DIRECTORY)
        except FileNotFoundError:
            if _siblings(self.root, "old"):
                raise _SwappedError from None  # between the two renames of a fallback swap
            raise BundleError("no index bundle here", path=self.root) from None
        except NotADirectoryError:
            raise BundleError("not a directory, so not an index bundle", path=self.root) from None
        fds: dict[str, int] = {}
        try:
            manifest_fd = self.open_file(MANIFEST)
            fds[MANIFEST] = manifest_fd
            manifest = self.parse_manifest(_read_fd(manifest_fd, os.fstat(manifest_fd).st_size))
            for name in manifest["files"]:
                fds[name] = self.open_file(name)
            return self.build(manifest, fds)
        finally:
            for fd in fds.values():
                os.close(fd)
            os.close(self.dir_fd)

    def parse_manifest(self, raw: bytes) -> dict[str, Any]:
        try:
            manifest = json.loads(raw)
        except ValueError as exc:
            raise self.corrupt(MANIFEST, f"not valid JSON ({exc})") from None
        try:
            _check_manifest(manifest)
        except (KeyError, TypeError, ValueError) as exc:
            reason = exc.args[0] if isinstance(exc, ValueError) else f"missing or bad entry {exc}"
            raise self.corrupt(MANIFEST, str(reason)) from None
        return dict(manifest)

    def build(self, manifest: dict[str, Any], fds: Mapping[str, int]) -> IndexBundle:
        files: dict[str, FileEntry] = manifest["files"]
        for name, entry in files.items():
            size = os.fstat(fds[name]).st_size
            if size != entry["bytes"]:
                raise self.corrupt(
                    name, f"is {size} bytes, the manifest records {entry['bytes']} (truncated?)"
                )
        mapped = {_array_file(name) for name in manifest["arrays"]}
        small = {n: _read_fd(fds[n], files[n]["bytes"]) for n in files if n not in mapped}
        if self.verify:
            for name, entry in files.items():
                found = (
                    _sha256_fd(fds[name])
                    if name in mapped
                    else hashlib.sha256(small[name]).hexdigest()
                )
                if found != entry["sha256"]:
                    raise self.corrupt(
                        name, "sha256 differs from the manifest (altered or damaged)"
                    )
        n = int(manifest["counts"]["clips"])
        ids = self.load_ids(small[IDS], n, int(manifest["next_id"]))
        catalog = self.load_catalog(small[CATALOG], ids)
        try:
            index = self.load_index(small[VECTORS], manifest, ids)
            arrays = {
                name: self.load_array(name, spec, fds, small, n)
                for name, spec in manifest["arrays"].items()
            }
        except BaseException:
            catalog.close()
            raise
        model = {
            name.removeprefix(f"{MODEL_DIR}/"): small[name]
            for name in files
            if name.startswith(f"{MODEL_DIR}/")
        }
        return IndexBundle(self.root, manifest, catalog, index, ids, arrays, model)

    def load_ids(self, raw: bytes, n: int, next_id: int) -> IdArray:
        try:
            ids = np.load(io.BytesIO(raw), allow_pickle=False)
        except ValueError as exc:
            raise self.corrupt(IDS, f"not a .npy array ({exc})") from None
        if ids.dtype != np.int64 or ids.ndim != 1:
            raise self.corrupt(IDS, f"expected a 1-D int64 array, got {ids.dtype} {ids.shape}")
        if len(ids) != n:
            raise self.corrupt(IDS, f"holds {len(ids)} ids, the manifest counts {n} clips")
        if n and (np.any(np.diff(ids) <= 0) or ids[0] < 1 or ids[-1] >= next_id):
            raise self.corrupt(IDS, "ids are not ascending, unique and below next_id")
        out: IdArray = ids
        return out

    def load_catalog(self, raw: bytes, ids: IdArray) -> Catalog:
        try:
            catalog = Catalog(raw, read_only=True)
        except CatalogFormatError as exc:
            raise self.corrupt(CATALOG, str(exc)) from None
        rows = catalog.count()
        if rows != len(ids):
            catalog.close()
            raise self.corrupt(CATALOG, f"has {rows} clips, the manifest counts {len(ids)}")
        if not np.array_equal(catalog.ids(), ids):
            catalog.close()
            raise self.corrupt(CATALOG, f"its clip ids differ from those of {IDS}")
        return catalog

    def load_index(self, raw: bytes, manifest: Mapping[str, Any], ids: IdArray) -> Any:
        single_thread_faiss()
        try:
            index: Any = faiss.deserialize_index(np.frombuffer(raw, dtype=np.uint8))
        except RuntimeError as exc:
            raise self.corrupt(VECTORS, f"not a FAISS index ({str(exc).splitlines()[0]})") from None
        spec = manifest["index"]
        setting = ann.setting_of(spec)
        if setting is None and not isinstance(index, faiss.IndexIDMap2):
            raise self.corrupt(VECTORS, f"expected an IndexIDMap2, found {type(index).__name__}")
        if setting is not None:
            if not ann.is_ivf(index):
                raise self.corrupt(
                    VECTORS, f"expected an IndexIVFFlat, found {type(index).__name__}"
                )
            if index.nlist != setting.nlist or index.direct_map.type != ann.HASHTABLE:
                raise self.corrupt(VECTORS, f"its lists differ from the manifest's {spec}")
        if index.d != spec["dim"] or index.metric_type != METRICS[spec["metric"]]:
            raise self.corrupt(VECTORS, f"dim/metric differ from the manifest's {spec}")
        if index.ntotal != len(ids):
            raise self.corrupt(VECTORS, f"holds {index.ntotal} vectors for {len(ids)} clips")
        held = ann.stored_ids(index) if setting is not None else faiss.vector_to_array(index.id_map)
        if not np.array_equal(held, ids):
            raise self.corrupt(VECTORS, f"its ids differ from those of {IDS}")
        return index

    def load_array(
        self,
        name: str,
        spec_json: Mapping[str, Any],
        fds: Mapping[str, int],
        small: Mapping[str, bytes],
        n: int,
    ) -> _Ragged:
        spec = _ArraySpec.from_json(spec_json)
        rows = int(spec_json["rows"])
        offsets_name, data_name = _offsets_file(name), _array_file(name)
        try:
            offsets = np.load(io.BytesIO(small[offsets_name]), allow_pickle=False)
        except ValueError as exc:
            raise self.corrupt(offsets_name, f"not a .npy array ({exc})") from None
        if offsets.dtype != np.int64 or offsets.shape != (n + 1,):
            raise self.corrupt(offsets_name, f"expected int64 of shape ({n + 1},)")
        if offsets[0] != 0 or offsets[-1] != rows or np.any(np.diff(offsets) < 0):
            raise self.corrupt(offsets_name, f"offsets do not run from 0 up to {rows} rows")
        if os.fstat(fds[data_name]).st_size != rows * spec.row_bytes:
            raise self.corrupt(data_name, f"size is not {rows} rows of {spec.row_bytes} bytes")
        return _Ragged.mapped(spec, fds[data_name], offsets)


def _check_manifest(manifest: Any) -> None:
    """Raise ``ValueError`` (with the reason), ``KeyError`` or ``TypeError`` on a bad manifest."""
    if not isinstance(manifest, dict) or manifest.get("format") != FORMAT_NAME:
        found = manifest.get("format") if isinstance(manifest, dict) else type(manifest).__name__
        raise ValueError(f"not a {FORMAT_NAME} manifest (format {found!r})")
    if manifest.get("version") != FORMAT_VERSION:
        raise ValueError(
            f"unsupported bundle version {manifest.get('version')!r} "
            f"(this software reads version {FORMAT_VERSION})"
        )
    if manifest["index"]["metric"] not in METRICS or int(manifest["index"]["dim"]) <= 0:
        raise ValueError(f"bad index entry {manifest['index']!r}")
    ann.setting_of(manifest["index"])  # FirstStageError is a ValueError
    for key in ("counts", "files", "arrays", "extras", "method"):
        if not isinstance(manifest[key], dict):
            raise ValueError(f"entry {key!r} is not an object")
    for count in (manifest["counts"]["clips"], manifest["next_id"]):
        if not isinstance(count, int) or count < 0:
            raise ValueError("counts.clips and next_id must be non-negative integers")
    files = manifest["files"]
    for name, entry in files.items():
        pure = PurePosixPath(name)
        if pure.is_absolute() or ".." in pure.parts or name == MANIFEST:
            raise ValueError(f"unsafe file name {name!r}")
        if not isinstance(entry["sha256"], str) or not isinstance(entry["bytes"], int):
            raise ValueError(f"bad entry for {name!r}")
    required = [CATALOG, VECTORS, IDS]
    for array in manifest["arrays"]:
        _ArraySpec.from_json(manifest["arrays"][array])
        required += [_array_file(array), _offsets_file(array)]
    for extra, parts in manifest["extras"].items():
        required += [_array_file(_extra_array(extra, j)) for j in range(int(parts))]
    for name in required:
        if name not in files:
            raise ValueError(f"does not list {name}")


# ------------------------------------------------------------------------------- the writer


@dataclass
class _Pending:
    """What a writer has accepted but not yet committed."""

    ids: list[int] = field(default_factory=list)
    vectors: list[Float32Array] = field(default_factory=list)
    records: list[ClipRecord] = field(default_factory=list)
    removed: set[int] = field(default_factory=set)


class BundleWriter:
    """Builds the next version of a bundle in a temporary sibling directory.

    Obtained from :meth:`IndexBundle.create` or :meth:`IndexBundle.update`; holds the bundle's
    lock until :meth:`commit` or :meth:`abort`. As a context manager it aborts when the block
    raises and commits when it ends normally (unless already committed or aborted).

    Attributes
    ----------
    path : Path
        The bundle directory being written.
    tmp_path : Path
        The temporary directory holding the next version.
    """

    def __init__(
        self,
        final: Path,
        lock: _Lock,
        header: dict[str, Any],
        *,
        index: Any,
        next_id: int,
        base: IndexBundle | None = None,
        policy: AnnPolicy = DEFAULT_POLICY,
    ) -> None:
        self.path = final
        self._policy = policy
        self._setting: IvfSetting | None = base._setting if base is not None else None
        self._lock = lock
        self._header = header
        self._index = index
        self._next_id = next_id
        self._base = base
        self._state: Literal["open", "committed", "aborted"] = "open"
        self._pending = _Pending()
        self.tmp_path = self._make_tmp()
        (self.tmp_path / ARRAYS_DIR).mkdir()
        (self.tmp_path / ".spill").mkdir()
        self._specs: dict[str, _ArraySpec] = {}
        self._extras: dict[str, int] = {}
        self._spills: dict[str, _Spill] = {}
        if base is None:
            self._catalog = Catalog()
            self._hashes: dict[str, int] = {}
            (self.tmp_path / MODEL_DIR).mkdir()
        else:
            self._catalog = Catalog(base._catalog.to_bytes())
            self._hashes = self._catalog.hashes()
            self._specs = {name: arr.spec for name, arr in base._arrays.items()}
            self._extras = {k: int(v) for k, v in base._manifest["extras"].items()}
            self._copy_model(base)

    def _make_tmp(self) -> Path:
        while True:
            tmp = self.path.with_name(f"{self.path.name}.tmp-{secrets.token_hex(6)}")
            try:
                tmp.mkdir()
                return tmp
            except FileExistsError:
                continue

    def _copy_model(self, base: IndexBundle) -> None:
        model_dir = self.tmp_path / MODEL_DIR
        model_dir.mkdir()
        for name in base.model_files:
            target = model_dir / name
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(base.model_bytes(name))

    @property
    def model_dir(self) -> Path:
        """Where to save the model files of the next version (copies of the current ones)."""
        return self.tmp_path / MODEL_DIR

    @property
    def method(self) -> dict[str, Any]:
        method: dict[str, Any] = copy.deepcopy(self._header["method"])
        return method

    def __len__(self) -> int:
        """Clips in the next version, as it stands."""
        base = len(self._base) if self._base is not None else 0
        return base + len(self._pending.ids) - len(self._pending.removed)

    def _check_open(self) -> None:
        if self._state != "open":
            raise BundleError(f"this writer is already {self._state}", path=self.path)

    # --- adding and removing

    def add(
        self,
        *,
        source_path: str | Path,
        content_hash: str,
        skeleton: str,
        fps: float,
        frames: int,
        vector: ArrayLike,
        label: str | None = None,
        tags: str | Sequence[str] | None = None,
        sequence: ArrayLike | None = None,
        extras: Mapping[str, Sequence[ArrayLike]] | None = None,
    ) -> int:
        """Add one clip; return its new id.

        Parameters
        ----------
        source_path : str or Path
        content_hash : str
            SHA-256 (hex) of the source file's bytes, e.g. from :func:`hash_file`.
        skeleton : str
            Name of the mapping table the clip was read with.
        fps : float
        frames : int
        vector : array_like, shape (dim,)
        label : str, optional
        tags : str or sequence of str, optional
        sequence : array_like, shape (n_frames, d), optional
            Per-frame features for re-ranking; every clip's ``d`` must agree.
        extras : mapping of str to sequence of array_like, optional
            Named per-clip arrays, each a fixed number of parts (e.g. ``{"stpm": (keys,
            values)}``); each part's dtype and trailing shape must agree across clips.

        Returns
        -------
        int

        Raises
        ------
        DuplicateClipError
            When a clip with this content hash is already there.
        ValueError
            On malformed values (nothing is added then).
        """
        self._check_open()
        digest = _check_hash(content_hash)
        source = str(source_path)
        if digest in self._hashes:
            raise DuplicateClipError(digest, existing_id=self._hashes[digest], source_path=source)
        vec = np.asarray(vector, dtype=np.float32).reshape(-1)
        if vec.shape != (self._header["dim"],) or not np.all(np.isfinite(vec)):
            raise ValueError(f"{source}: vector must be {self._header['dim']} finite numbers")
        if not (math.isfinite(fps) and fps > 0) or int(frames) < 0:
            raise ValueError(f"{source}: fps must be positive and frames non-negative")
        rows = self._clip_arrays(source, sequence, extras)
        for extra, parts in (extras or {}).items():
            self._extras[extra] = len(parts)
        clip_id = self._next_id
        self._next_id += 1
        record = ClipRecord(
            id=clip_id,
            source_path=source,
            content_hash=digest,
            label=label,
            tags=_tag_tuple(tags),
            skeleton=skeleton,
            fps=float(fps),
            frames=int(frames),
            duration_s=int(frames) / float(fps),
            added=datetime.now(UTC),
        )
        self._append_rows(rows)
        self._pending.ids.append(clip_id)
        self._pending.vectors.append(vec)
        self._pending.records.append(record)
        self._hashes[digest] = clip_id
        if len(self._pending.records) >= _CATALOG_BATCH:
            self._flush_records()
        return clip_id

    def _clip_arrays(
        self,
        source: str,
        sequence: ArrayLike | None,
        extras: Mapping[str, Sequence[ArrayLike]] | None,
    ) -> dict[str, NDArray[Any]]:
        """Validate a clip's arrays against the bundle's specs (new names get new specs)."""
        given: dict[str, ArrayLike] = {}
        if sequence is not None:
            seq = np.asarray(sequence, dtype=np.float32)
            if seq.ndim != 2:
                raise ValueError(f"{source}: sequence must be (n_frames, d), got {seq.shape}")
            given[SEQUENCE] = seq
        for extra, parts in (extras or {}).items():
            _check_name(extra)
            if isinstance(parts, np.ndarray) or not isinstance(parts, Sequence):
                raise ValueError(f"{source}: extra {extra!r} must be a tuple of arrays")
            known = self._extras.get(extra, len(parts))
            if len(parts) != known:
                raise ValueError(f"{source}: extra {extra!r} has {len(parts)} parts, not {known}")
            for j, part in enumerate(parts):
                given[_extra_array(extra, j)] = part
        rows: dict[str, NDArray[Any]] = {}
        for name, value in given.items():
            arr = np.asarray(value)
            if arr.ndim == 0:
                raise ValueError(f"{source}: {name} must be an array with a row axis")
            spec = self._specs.get(name) or _ArraySpec(arr.dtype, arr.shape[1:])
            rows[name] = spec.coerce(arr, f"{source}: {name}")
        return rows

    def _append_rows(self, rows: Mapping[str, NDArray[Any]]) -> None:
        n_before = len(self._pending.ids)
        for name, arr in rows.items():
            if name not in self._spills:
                self._specs.setdefault(name, _ArraySpec(arr.dtype, arr.shape[1:]))
                self._spills[name] = _Spill(self.tmp_path / ".spill" / f"{name}.bin", n_before)
        for name, spill in self._spills.items():
            spill.append(rows.get(name))

    def _flush_records(self) -> None:
        self._catalog.insert(self._pending.records)
        self._pending.records.clear()

    def remove(self, ids: Iterable[int]) -> None:
        """Remove clips (by id) from the next version; their ids are not given out again.

        Raises
        ------
        ClipNotFoundError
            For an id that is not in the bundle (nothing is removed then).
        """
        self._check_open()
        self._flush_records()
        chosen = list(dict.fromkeys(int(i) for i in ids))
        records = self._catalog.get_many(chosen)
        for clip_id in chosen:
            if clip_id not in records:
                raise ClipNotFoundError(clip_id, bundle=self.path)
        self._catalog.delete(chosen)
        for clip_id in chosen:
            self._pending.removed.add(clip_id)
            del self._hashes[records[clip_id].content_hash]

    # --- finishing

    def commit(self) -> Path:
        """Write the next version, swap it into place atomically and release the lock.

        Returns
        -------
        Path
            The bundle directory.
        """
        self._check_open()
        try:
            self._write_version()
            old = _swap_into_place(self.tmp_path, self.path)
        except BaseException:
            self.abort()
            raise
        self._state = "committed"
        try:
            if old is not None:
                _remove_tree(old)
        finally:
            self._close()
        return self.path

    def abort(self) -> None:
        """Drop the next version (the current bundle stays as it was) and release the lock."""
        if self._state != "open":
            return
        self._state = "aborted"
        for spill in self._spills.values():
            spill.finish(sync=False)
        _remove_tree(self.tmp_path)
        self._close()

    def _close(self) -> None:
        self._catalog.close()
        if self._base is not None:
            self._base.close()
            self._base = None
        self._lock.release()

    def __enter__(self) -> Self:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc_type is not None:
            self.abort()
        elif self._state == "open":
            self.commit()

    def _write_version(self) -> None:
        tmp = self.tmp_path
        base_ids = self._base.ids if self._base is not None else np.empty(0, np.int64)
        new_ids = np.asarray(self._pending.ids, dtype=np.int64)
        removed = np.fromiter(self._pending.removed, dtype=np.int64)
        keep_base = ~np.isin(base_ids, removed)
        keep_new = ~np.isin(new_ids, removed)
        ids = np.concatenate((base_ids[keep_base], new_ids[keep_new]))

        files: dict[str, FileEntry] = {}
        arrays: dict[str, Any] = {}
        for name in sorted(self._specs):
            entries, rows = self._write_array(name, keep_base, keep_new)
            files.update(entries)
            arrays[name] = self._specs[name].to_json(rows)
        _remove_tree(tmp / ".spill")

        self._flush_records()
        if len(removed):
            self._catalog.vacuum()
        if self._catalog.count() != len(ids):
            raise BundleError("catalog and ids disagree while committing", path=tmp)
        files[CATALOG] = _write_file(tmp / CATALOG, self._catalog.to_bytes())
        files[VECTORS] = _write_file(tmp / VECTORS, self._final_index(ids, new_ids, removed))
        files[IDS] = _write_file(tmp / IDS, _npy_bytes(ids))
        files.update(self._model_entries())

        manifest = {
            "format": FORMAT_NAME,
            "version": FORMAT_VERSION,
            "created": self._header["created"],
            "updated": _now(),
            "method": self._header["method"],
            "index": {
                "factory": f"IVF{self._setting.nlist},Flat" if self._setting else "IDMap2,Flat",
                "metric": self._header["metric"],
                "dim": self._header["dim"],
                "first_stage": self._setting.to_json() if self._setting else {"kind": "flat"},
            },
            "counts": {"clips": len(ids)},
            "next_id": self._next_id,
            "arrays": arrays,
            "extras": dict(sorted(self._extras.items())),
            "files": dict(sorted(files.items())),
            "software": _software(),
        }
        _write_file(tmp / MANIFEST, json.dumps(manifest, indent=2).encode())
        for directory in {tmp / n.rsplit("/", 1)[0] for n in files if "/" in n} | {tmp}:
            _fsync_dir(directory)

    def _final_index(self, ids: IdArray, new_ids: IdArray, removed: IdArray) -> NDArray[np.uint8]:
        """The next version's vector index: the current one changed, or a new one of the kind
        the policy wants for ``len(ids)`` clips (:mod:`indexer.ann`)."""
        if self._policy.keeps(self._setting, len(ids)):
            if len(new_ids):
                ann.add_vectors(self._index, np.stack(self._pending.vectors), new_ids)
            if len(removed):
                self._index.remove_ids(
                    faiss.IDSelectorArray(removed)  # what a hash-table direct map takes
                    if ann.is_ivf(self._index)
                    else faiss.IDSelectorBatch(removed)
                )
        else:
            setting = self._policy.setting(len(ids))
            keep_new = ~np.isin(new_ids, removed)
            n_base = len(ids) - int(keep_new.sum())  # ``ids``: kept base ids, then kept new ids
            vectors = np.empty((len(ids), self._header["dim"]), np.float32)
            vectors[:n_base] = ann.reconstruct(self._index, ids[:n_base])
            if n_base < len(ids):
                vectors[n_base:] = np.stack(self._pending.vectors)[keep_new]
            metric = METRICS[self._header["metric"]]
            if setting is None:
                self._index = ann.flat_index(self._header["dim"], metric)
                ann.add_vectors(self._index, vectors, ids)
            else:
                self._index = ann.build_ivf(vectors, ids, metric, setting)
            self._setting = setting
        out: NDArray[np.uint8] = faiss.serialize_index(self._index)
        return out

    def _write_array(
        self, name: str, keep_base: NDArray[np.bool_], keep_new: NDArray[np.bool_]
    ) -> tuple[dict[str, FileEntry], int]:
        """Write ``arrays/NAME.bin`` (hard link, rename or copy) and its offsets."""
        spec = self._specs[name]
        base_arrays = self._base._arrays if self._base is not None else {}
        base = base_arrays.get(name) or _Ragged.empty(spec, len(keep_base))
        spill = self._spills.get(name)
        new_lengths = np.asarray(spill.lengths if spill else np.zeros(len(keep_new)), np.int64)
        offsets = _offsets_of(np.concatenate((base.lengths()[keep_base], new_lengths[keep_new])))
        data_name = _array_file(name)
        target = self.tmp_path / data_name
        unchanged = name in base_arrays and bool(keep_base.all()) and not (spill and spill.nbytes)
        only_new = len(base.data) == 0 and bool(keep_new.all()) and spill is not None
        if spill is not None:
            spill.finish(sync=only_new and not unchanged)
        if unchanged and self._base is not None:
            os.link(self.path / data_name, target)  # safe: committed files never change
            entry = dict(self._base._manifest["files"][data_name])
        elif only_new and spill is not None:
            entry = spill.finish(sync=True)
            os.rename(spill.path, target)
        else:
            sources = [
                _Rows(
                    self.path / data_name if name in base_arrays else None, base.offsets, keep_base
                ),
                _Rows(spill.path if spill else None, _offsets_of(new_lengths), keep_new),
            ]
            entry = _write_kept(target, spec.row_bytes, sources)
        offsets_entry = _write_file(self.tmp_path / _offsets_file(name), _npy_bytes(offsets))
        return {data_name: entry, _offsets_file(name): offsets_entry}, int(offsets[-1])

    def _model_entries(self) -> dict[str, FileEntry]:
        entries: dict[str, FileEntry] = {}
        model_dir = self.tmp_path / MODEL_DIR
        for path in sorted(model_dir.rglob("*")):
            if path.is_symlink() or not (path.is_file() or path.is_dir()):
                raise BundleError("model files must be regular files", path=path)
            if path.is_file():
                with path.open("rb") as fh:
                    os.fsync(fh.fileno())
                    digest = hashlib.file_digest(fh, "sha256").hexdigest()
                name = f"{MODEL_DIR}/{path.relative_to(model_dir).as_posix()}"
                entries[name] = {"sha256": digest, "bytes": path.stat().st_size}
        return entries


def _check_hash(content_hash: str) -> str:
    digest = str(content_hash).strip().lower()
    if not _HEX_DIGEST.fullmatch(digest):
        raise ValueError(f"content_hash must be a sha256 hex digest, got {content_hash!r}")
    return digest
