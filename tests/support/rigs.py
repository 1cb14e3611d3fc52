"""A point skeleton that tests edit as other exporters would: rename, insert, remove joints."""

from __future__ import annotations

import numpy as np

from motion.clip import PointMotion


class Rig:
    """A point skeleton being edited: names, parents, positions (frames) and rest pose."""

    def __init__(self, points: PointMotion) -> None:
        assert points.parents is not None
        self.names = list(points.names)
        self.parents = list(points.parents)
        self.frames = [points.positions[:, i] for i in range(len(self.names))]
        rest = points.meta["rest"]
        assert isinstance(rest, np.ndarray)
        self.rest = [rest[i] for i in range(len(self.names))]

    def index(self, name: str) -> int:
        return self.names.index(name)

    def add(self, name: str, parent: int, frames: np.ndarray, rest: np.ndarray) -> int:
        self.names.append(name)
        self.parents.append(parent)
        self.frames.append(frames)
        self.rest.append(rest)
        return len(self.names) - 1

    def insert_between(self, child: int, name: str, t: float) -> None:
        parent = self.parents[child]
        new = self.add(
            name,
            parent,
            (1 - t) * self.frames[parent] + t * self.frames[child],
            (1 - t) * self.rest[parent] + t * self.rest[child],
        )
        self.parents[child] = new

    def remove(self, victim: int) -> None:
        for i, p in enumerate(self.parents):
            if p == victim:
                self.parents[i] = self.parents[victim]
        keep = [i for i in range(len(self.names)) if i != victim]
        remap = {old: new for new, old in enumerate(keep)}
        self.parents = [remap.get(self.parents[i], -1) for i in keep]
        self.names = [self.names[i] for i in keep]
        self.frames = [self.frames[i] for i in keep]
        self.rest = [self.rest[i] for i in keep]

    def points(self, fps: float) -> PointMotion:
        return PointMotion(
            names=self.names,
            positions=np.stack(self.frames, axis=1),
            fps=fps,
            parents=self.parents,
            meta={"rest": np.stack(self.rest)},
        )
