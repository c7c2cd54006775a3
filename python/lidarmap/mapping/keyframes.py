"""What the mapper keeps of a run to rebuild the map after loop closure: keyframes' scans.

A loop closure moves the keyframes, so the map must be drawn again. Keeping every
revolution for that makes a long run's memory grow with time (an X4 turns seven times a
second). :class:`KeyframeScans` keeps instead, per keyframe,

- its own scan (N, 2; sensor frame, m), which the loop search matches, and
- *views*: every revolution seen while it was the latest keyframe, merged. A view starts
  at a revolution's pose (its origin, in the keyframe's frame); the revolutions that follow
  within ``view_distance`` m of that origin add their points to it, one point per map cell
  (``resolution``) with the number of revolutions that hit the cell, in the origin's frame.
  When the robot moves on, a new view starts.

So the memory grows with the keyframes -- with the distance driven and the area seen --
and not with time: a robot standing still adds nothing once its cells are known. The map
rebuilt from the views casts each cell's rays -- as many as revolutions hit it, so walls
keep their weight in the log-odds sum -- from the view's origin, which lies within
``view_distance`` of where each of its revolutions really was.
"""

from __future__ import annotations

import math
from typing import Iterator, List, Tuple

import numpy as np

from .. import _core
from ..core.se2 import _between, _compose, pose_to_matrix

__all__ = ["KeyframeScans"]


class _View:
    """Revolutions merged from one origin: one point per cell (float32, in the origin's frame)
    and how many revolutions hit that cell (uint8, at most 255)."""

    __slots__ = ("origin", "points", "hits", "_pending", "_pending_n")

    def __init__(self, origin: np.ndarray):
        self.origin = origin  # (x, y, theta) in the keyframe's frame
        self.points = np.empty((0, 2), dtype=np.float32)
        self.hits = np.empty(0, dtype=np.uint8)
        self._pending: List[np.ndarray] = []
        self._pending_n = 0

    def add(self, pts: np.ndarray, resolution: float) -> None:
        self._pending.append(pts)
        self._pending_n += len(pts)
        if self._pending_n > max(len(self.points), 512):  # compact now and then, not per revolution
            self.compact(resolution)

    def compact(self, resolution: float) -> None:
        """Merge the pending points: one per cell (the first seen), hits summed."""
        if not self._pending:
            return
        pts = np.concatenate([self.points.astype(np.float64), *self._pending])
        weight = np.concatenate([self.hits.astype(np.int64), np.ones(self._pending_n, dtype=np.int64)])
        cells = np.floor(pts / resolution).astype(np.int64)
        # One int64 key a cell, ordered as the (row, column) pairs are (|cells| < 2^29: the
        # grid refused anything farther before): np.unique on keys, not on rows (several times faster).
        keys = (cells[:, 0] << 32) + (cells[:, 1] + (1 << 31))
        _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        self.points = pts[first].astype(np.float32)
        self.hits = np.minimum(np.bincount(inverse.ravel(), weights=weight), 255).astype(np.uint8)
        self._pending, self._pending_n = [], 0

    def rays(self, resolution: float) -> np.ndarray:
        """The view's points, each repeated as often as revolutions hit its cell (N, 2) float64."""
        self.compact(resolution)
        return np.repeat(self.points.astype(np.float64), self.hits, axis=0)

    @property
    def nbytes(self) -> int:
        return self.points.nbytes + self.hits.nbytes + sum(p.nbytes for p in self._pending) + self.origin.nbytes


class KeyframeScans:
    """Keyframes' scans and merged views (see the module's text).

    resolution : m, one point per cell of this size in a view (the map's resolution).
    view_distance : m, a revolution farther than this from its view's origin starts a new view.
    """

    def __init__(self, resolution: float, view_distance: float):
        if not (resolution > 0 and view_distance > 0):
            raise ValueError(f"resolution and view_distance must be > 0 (m), got {resolution}, {view_distance}")
        self.resolution = float(resolution)
        self.view_distance = float(view_distance)
        self.revolutions: List[int] = []  # keyframe -> index of its revolution in the trajectory
        self.scans: List[np.ndarray] = []  # keyframe -> its own points, sensor frame
        self._poses: List[np.ndarray] = []  # keyframe -> pose (map frame) when it was made
        self._views: List[List[_View]] = []  # keyframe -> its views
        self._before: List[Tuple[int, np.ndarray]] = []  # (revolution, points) before the first keyframe

    def __len__(self) -> int:
        return len(self.revolutions)

    def add_keyframe(self, revolution: int, pose: np.ndarray, pts: np.ndarray) -> None:
        """Revolution ``revolution`` at ``pose`` (map frame) became a keyframe with scan ``pts``."""
        self.revolutions.append(int(revolution))
        self.scans.append(np.ascontiguousarray(pts, dtype=np.float64))
        self._poses.append(np.asarray(pose, dtype=np.float64).copy())
        self._views.append([])

    def add_revolution(self, revolution: int, pose: np.ndarray, pts: np.ndarray) -> None:
        """A revolution's points ``pts`` (sensor frame) seen from ``pose`` (map frame), into the
        latest keyframe's views."""
        if not len(pts):
            return
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        if not self._poses:
            self._before.append((int(revolution), pts.astype(np.float32)))
            return
        rel = _between(self._poses[-1], pose)
        views = self._views[-1]
        if views:
            d = _between(views[-1].origin, rel)
            if math.hypot(d[0], d[1]) <= self.view_distance:
                views[-1].add(_core.transform_points(pose_to_matrix(d), pts), self.resolution)
                return
        view = _View(rel)
        view.add(pts, self.resolution)
        views.append(view)

    def views(self, keyframe_poses: np.ndarray) -> Iterator[Tuple[np.ndarray, np.ndarray]]:
        """(sensor pose in the map frame, points (M, 2) in the sensor frame) of every view, the
        keyframes placed at ``keyframe_poses`` (K, 3)."""
        for k, views in enumerate(self._views):
            for view in views:
                yield _compose(keyframe_poses[k], view.origin), view.rays(self.resolution)

    def before_first(self) -> Iterator[Tuple[int, np.ndarray]]:
        """(revolution index, points in the sensor frame) of revolutions before the first keyframe."""
        for r, pts in self._before:
            yield r, pts.astype(np.float64)

    def compact(self) -> None:
        """Merge every view's pending points now (they are merged in batches as they come)."""
        for views in self._views:
            for view in views:
                view.compact(self.resolution)

    @property
    def nbytes(self) -> int:
        """Bytes held (points and poses)."""
        n = sum(s.nbytes for s in self.scans) + sum(p.nbytes for p in self._poses)
        n += sum(v.nbytes for views in self._views for v in views)
        return n + sum(p.nbytes for _, p in self._before)

    @property
    def view_count(self) -> int:
        """Views held, over all keyframes."""
        return sum(len(v) for v in self._views)
