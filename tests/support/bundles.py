"""Deterministic clips for the index bundle tests (also used by the writer subprocesses)."""

from __future__ import annotations

import hashlib
from typing import Any

import numpy as np

DIM = 6
D_SEQ = 3
N_CLIPS = 12
LABELS = ("walk", "run", "jump")


def content_hash(i: int) -> str:
    return hashlib.sha256(f"clip-{i}".encode()).hexdigest()


def clip_kwargs(i: int) -> dict[str, Any]:
    """Deterministic arguments of ``writer.add`` for clip number ``i``."""
    rng = np.random.default_rng(i)
    frames = 30 + 10 * i
    tags = ["mocap"] + (["outdoor"] if i % 2 else []) + (["fast"] if i % 3 == 0 else [])
    return {
        "source_path": f"/library/{LABELS[i % 3]}/take{i:02d}.bvh",
        "content_hash": content_hash(i),
        "label": LABELS[i % 3],
        "tags": tags,
        "skeleton": "cmu",
        "fps": 30.0,
        "frames": frames,
        "vector": rng.standard_normal(DIM).astype(np.float32),
        "sequence": rng.standard_normal((3 + i, D_SEQ)).astype(np.float32),
        "extras": {"stpm": (np.arange(i, dtype=np.int64) * 7, np.full(i, 0.5, np.float32))},
    }
