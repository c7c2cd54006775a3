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
and not with time: a robot standing still adds nothing once its cells are known. A robot
that comes back again and again adds keyframes on every visit, though; with ``keep_visits``
the store keeps the scans and views of a place's first visits only (the localisation on
revisit of lifelong mapping). A keyframe is a revisit when the kept keyframes within
``revisit_distance`` m and ``revisit_angle`` rad of it, the last ``separation`` keyframes
not counted (the current visit), are of ``keep_visits`` earlier visits -- a visit: kept
keyframes there whose indices follow each other, at most ``VISIT_GAP`` apart -- or are
``PLACE_KEYFRAMES`` times ``keep_visits`` in number (a robot that turns on the spot makes
a keyframe every ``keyframe_angle``). The heading does not count for a sensor that sees
all around: when most kept scans have returns in ``WIDE_SECTORS`` of 12 sectors of 30
degrees (an X4 does), keyframes see the same place whichever way they face.
A revisit keeps its node (its revolution and pose: the trajectory and the pose graph stay
whole) with an empty scan, and its revolutions add no views: the map of the place is drawn
from the earlier visits' views, and its loop edges come from the keyframes kept.
The map
rebuilt from the views casts each cell's rays -- as many as revolutions hit it, so walls
keep their weight in the log-odds sum -- from the view's origin, which lies within
``view_distance`` of where each of its revolutions really was.
"""

from __future__ import annotations

import math
from typing import Dict, Iterator, List, Optional, Tuple

import numpy as np

from .. import _core
from ..core.se2 import _between, _compose, pose_to_matrix

__all__ = ["KeyframeScans", "PLACE_KEYFRAMES", "VISIT_GAP", "WIDE_SECTORS", "sees_all_around"]

VISIT_GAP = 3  # keyframes near a place at most this many indices apart are one visit
WIDE_SECTORS = 11  # a scan with returns in this many of 12 sectors of 30 degrees sees all around
PLACE_KEYFRAMES = 2  # a place holds at most this many times keep_visits kept keyframes
_NO_SCAN = np.empty((0, 2))  # every revisit's scan: one shared, read-only empty array
_NO_SCAN.flags.writeable = False


def sees_all_around(pts: np.ndarray) -> bool:
    """Whether a scan (N, 2; sensor frame) has returns in ``WIDE_SECTORS`` of 12 sectors."""
    if len(pts) < WIDE_SECTORS:
        return False
    sector = np.floor((np.arctan2(pts[:, 1], pts[:, 0]) + math.pi) / (math.pi / 6.0)).astype(np.int64)
    return int(np.unique(np.clip(sector, 0, 11)).size) >= WIDE_SECTORS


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

    def __init__(
        self,
        resolution: float,
        view_distance: float,
        *,
        keep_visits: int = 0,
        revisit_distance: float = 0.5,
        revisit_angle: float = 0.2,
        separation: int = 30,
    ):
        if not (resolution > 0 and view_distance > 0):
            raise ValueError(f"resolution and view_distance must be > 0 (m), got {resolution}, {view_distance}")
        if not (revisit_distance > 0 and revisit_angle > 0 and int(keep_visits) >= 0 and int(separation) >= 1):
            raise ValueError(
                "revisit_distance and revisit_angle must be > 0, keep_visits >= 0 and separation >= 1, got "
                f"{revisit_distance}, {revisit_angle}, {keep_visits}, {separation}"
            )
        self.resolution = float(resolution)
        self.view_distance = float(view_distance)
        self.keep_visits = int(keep_visits)
        self.revisit_distance = float(revisit_distance)
        self.revisit_angle = float(revisit_angle)
        self.separation = int(separation)
        self.revolutions: List[int] = []  # keyframe -> index of its revolution in the trajectory
        self.scans: List[np.ndarray] = []  # keyframe -> its own points, sensor frame (empty: a revisit)
        self._poses: List[np.ndarray] = []  # keyframe -> pose (map frame) when it was made
        self._views: List[Optional[List[_View]]] = []  # keyframe -> its views (None: a revisit's, not kept)
        self._before: List[Tuple[int, np.ndarray]] = []  # (revolution, points) before the first keyframe
        self._cells: Dict[Tuple[int, int], List[int]] = {}  # kept keyframes by revisit_distance cell
        self._wide = 0  # kept keyframes whose scans see all around
        self.revisits = 0  # keyframes whose scan and views were not kept

    def __len__(self) -> int:
        return len(self.revolutions)

    def add_keyframe(self, revolution: int, pose: np.ndarray, pts: np.ndarray, keep: Optional[bool] = None) -> bool:
        """Revolution ``revolution`` at ``pose`` (map frame) became a keyframe with scan ``pts``.

        ``keep``: keep its scan and views; None: unless it revisits a place that holds
        ``keep_visits`` earlier visits (:meth:`covered`). Returns whether they are kept."""
        pose = np.asarray(pose, dtype=np.float64).copy()
        if keep is None:
            keep = not self.covered(pose)
        k = len(self.revolutions)
        self.revolutions.append(int(revolution))
        self._poses.append(pose)
        if keep:
            if self.keep_visits > 0:
                self._wide += int(sees_all_around(pts))
            self.scans.append(np.ascontiguousarray(pts, dtype=np.float64))
            self._views.append([])
            self._cells.setdefault(self._cell(pose), []).append(k)
        else:
            self.scans.append(_NO_SCAN)
            self._views.append(None)
            self.revisits += 1
        return bool(keep)

    def _cell(self, pose: np.ndarray) -> Tuple[int, int]:
        return (int(math.floor(pose[0] / self.revisit_distance)), int(math.floor(pose[1] / self.revisit_distance)))

    def covered(self, pose: np.ndarray) -> bool:
        """Whether the place of ``pose`` holds the kept keyframes of ``keep_visits`` earlier
        visits, or ``PLACE_KEYFRAMES * keep_visits`` of them (the module's text; False when
        ``keep_visits`` is 0)."""
        if self.keep_visits <= 0:
            return False
        newest = len(self.revolutions) - self.separation  # the current visit's keyframes do not count
        around = 2 * self._wide > len(self.revolutions) - self.revisits  # most kept scans see all around
        ci, cj = self._cell(pose)
        near = []
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                for j in self._cells.get((ci + di, cj + dj), ()):
                    if j > newest:
                        continue
                    q = self._poses[j]
                    if math.hypot(q[0] - pose[0], q[1] - pose[1]) <= self.revisit_distance and (
                        around or abs(math.remainder(q[2] - pose[2], 2.0 * math.pi)) <= self.revisit_angle
                    ):
                        near.append(j)
        if len(near) < self.keep_visits:
            return False
        near.sort()
        visits = 1 + sum(1 for a, b in zip(near, near[1:]) if b - a > VISIT_GAP)
        return visits >= self.keep_visits or len(near) >= PLACE_KEYFRAMES * self.keep_visits

    def add_revolution(self, revolution: int, pose: np.ndarray, pts: np.ndarray) -> None:
        """A revolution's points ``pts`` (sensor frame) seen from ``pose`` (map frame), into the
        latest keyframe's views."""
        if not len(pts):
            return
        pts = np.ascontiguousarray(pts, dtype=np.float64)
        if not self._poses:
            self._before.append((int(revolution), pts.astype(np.float32)))
            return
        views = self._views[-1]
        if views is None:
            return  # a revisit: its place is drawn from the earlier visits' views
        rel = _between(self._poses[-1], pose)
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
            for view in views or ():
                yield _compose(keyframe_poses[k], view.origin), view.rays(self.resolution)

    def before_first(self) -> Iterator[Tuple[int, np.ndarray]]:
        """(revolution index, points in the sensor frame) of revolutions before the first keyframe."""
        for r, pts in self._before:
            yield r, pts.astype(np.float64)

    def compact(self) -> None:
        """Merge every view's pending points now (they are merged in batches as they come)."""
        for views in self._views:
            for view in views or ():
                view.compact(self.resolution)

    @property
    def nbytes(self) -> int:
        """Bytes held (points and poses)."""
        n = sum(s.nbytes for s in self.scans) + sum(p.nbytes for p in self._poses)
        n += sum(v.nbytes for views in self._views for v in views or ())
        return n + sum(p.nbytes for _, p in self._before)

    @property
    def view_count(self) -> int:
        """Views held, over all keyframes."""
        return sum(len(v) for v in self._views if v)

    def view_counts(self) -> List[int]:
        """Views held by each keyframe, in the order :meth:`views` yields them."""
        return [len(v) if v else 0 for v in self._views]
