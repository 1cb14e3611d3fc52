"""The index bundle the server searches, reloadable without dropping requests.

Each request borrows the current :class:`~indexer.library_index.LibraryIndex` for its whole
duration. A reload opens the new bundle first, then swaps it in; the old one is closed when the
last request that borrowed it gives it back, so no request ever sees a closed or half-loaded index.
"""

from __future__ import annotations

import os
import threading
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

from indexer.library_index import LibraryIndex
from service.errors import NotReadyError


@dataclass
class _Loaded:
    index: LibraryIndex
    generation: int
    users: int = 0
    retired: bool = False


class IndexHolder:
    """Holds the loaded index and swaps in a new one on :meth:`reload`.

    Parameters
    ----------
    index_dir : Path
        The bundle directory.
    """

    def __init__(self, index_dir: Path) -> None:
        self.index_dir = index_dir
        self._lock = threading.Lock()
        self._reload_lock = threading.Lock()
        self._current: _Loaded | None = None
        self._generation = 0
        self.last_error: str | None = None
        self._loaded_signature: tuple[int, int] | None = None

    @property
    def loaded(self) -> bool:
        return self._current is not None

    @property
    def generation(self) -> int:
        return self._generation

    def _signature(self) -> tuple[int, int] | None:
        """Identity of the bundle on disk: a swap replaces the directory, so its inode changes."""
        try:
            st = os.stat(self.index_dir)
            manifest = os.stat(self.index_dir / "manifest.json")
        except OSError:
            return None
        return st.st_ino, manifest.st_mtime_ns

    def changed_on_disk(self) -> bool:
        """Whether the bundle on disk is not the one loaded (or one appeared)."""
        signature = self._signature()
        return signature is not None and signature != self._loaded_signature

    def reload(self) -> int:
        """Open the bundle again and swap it in; returns the new generation."""
        with self._reload_lock:
            signature = self._signature()
            try:
                fresh = LibraryIndex(self.index_dir)
            except Exception as exc:
                self.last_error = str(exc)
                raise
            self.last_error = None
            self._loaded_signature = signature
            close_now = False
            with self._lock:
                self._generation += 1
                old, self._current = self._current, _Loaded(fresh, self._generation)
                if old is not None:
                    old.retired = True
                    close_now = old.users == 0
            if old is not None and close_now:
                old.index.close()
            return self._generation

    def try_load(self) -> bool:
        """Load the bundle if it exists; a server may start before its first index is built."""
        try:
            self.reload()
        except Exception:
            return False
        return True

    @contextmanager
    def use(self) -> Iterator[LibraryIndex]:
        """Borrow the current index for the duration of a ``with`` block."""
        with self._lock:
            loaded = self._current
            if loaded is None:
                # The reason names server paths: it is in the log (app start, reloads), not here.
                reason = "it could not be opened" if self.last_error else "no bundle yet"
                raise NotReadyError(f"the index is not loaded: {reason}")
            loaded.users += 1
        try:
            yield loaded.index
        finally:
            with self._lock:
                loaded.users -= 1
                close = loaded.retired and loaded.users == 0
            if close:
                loaded.index.close()

    def close(self) -> None:
        with self._lock:
            loaded, self._current = self._current, None
        if loaded is not None:
            loaded.retired = True
            if loaded.users == 0:
                loaded.index.close()
