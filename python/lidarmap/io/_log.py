"""The in-memory laser log every reader returns and the mapper consumes (SI units throughout)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Iterator, Sequence

import numpy as np

__all__ = ["LaserLog", "LaserScan", "SensorInfo", "NO_RETURN"]

NO_RETURN = 0.0
"""The range (m) every reader stores for a beam without a return: a no-echo code, a
max-range reading or a sensor error code. ``ranges > 0`` selects the real returns."""


@dataclass(frozen=True)
class SensorInfo:
    """What is known of the range sensor of a log.

    Attributes
    ----------
    name : sensor model, e.g. "SICK LMS (CARMEN FLASER)", "Hokuyo URG-04LX", "YDLIDAR X4".
    fov : field of view, rad (pi for the 180-degree SICK scans, 2 pi for the X4).
    min_range, max_range : measuring limits, m. Readings at or beyond a sensor's
        no-return code were already replaced by NO_RETURN (0.0).
    angle_convention : how the beam angles were made, in words (the angles themselves
        are in each scan; sensor frame, x forward, counter-clockwise positive).
    mount : pose (x m, y m, theta rad) of the sensor in the robot frame; the odometry and
        reference poses of the log are robot poses.
    """

    name: str
    fov: float
    min_range: float
    max_range: float
    angle_convention: str
    mount: tuple[float, float, float] = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class LaserScan:
    """One scan of a LaserLog: ranges (m, NO_RETURN = 0.0) at angles (rad, sensor frame).

    ``odometry`` and ``reference_pose`` are robot poses (x m, y m, theta rad) or None.
    """

    index: int
    time: float
    ranges: np.ndarray
    angles: np.ndarray
    odometry: np.ndarray | None
    reference_pose: np.ndarray | None

    @property
    def valid(self) -> np.ndarray:
        """Boolean mask of the beams that returned (range > 0)."""
        return self.ranges > NO_RETURN

    def points(self, *, min_range: float = 0.0, max_range: float = np.inf) -> np.ndarray:
        """The returns as (K, 2) points in the sensor frame, m (thesis eq. 26)."""
        from ..core.se2 import polar_to_cartesian

        return polar_to_cartesian(self.ranges, self.angles, min_range=min_range, max_range=max_range)


def _as_poses(value, name: str, n: int) -> np.ndarray | None:
    if value is None:
        return None
    arr = np.ascontiguousarray(value, dtype=np.float64)
    if arr.shape != (n, 3):
        raise ValueError(f"{name} must have shape ({n}, 3) (x m, y m, theta rad per scan), got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ValueError(f"{name} must be finite")
    return arr


def _readonly(arr: np.ndarray) -> np.ndarray:
    arr.setflags(write=False)
    return arr


@dataclass
class LaserLog:
    """A recorded run: one entry per laser scan, plus an optional odometry stream.

    Attributes
    ----------
    times : (N,) scan timestamps, s (CARMEN: the ipc_timestamp).
    ranges : N arrays of ranges, m, one per scan; NO_RETURN (0.0) marks beams without a
        return. Counts may differ between scans (X4 data). When every scan has the same
        count the arrays are rows of ``ranges_matrix``.
    angles : N arrays of beam angles, rad, sensor frame (x forward, counter-clockwise),
        one per scan (scans with the same beam layout share one read-only array).
    odometry : (N, 3) robot odometry pose (x m, y m, theta rad) at each scan, or None.
    reference_poses : (N, 3) reference (ground-truth or corrected) robot pose at each
        scan when the file carries one (Intel/ACES corrected logs), else None.
    odometry_stream : (M, 4) [t s, x m, y m, theta rad] of separate odometry messages
        (CARMEN ODOM lines) in file order, or None.
    sensor : SensorInfo.
    source : the file read.
    format : the reader's name, a key of ``lidarmap.io.FORMATS``.
    metadata : reader-specific facts (counts of ignored messages, flagged readings, the
        parameters used).
    """

    times: np.ndarray
    ranges: list
    angles: list
    odometry: np.ndarray | None
    reference_poses: np.ndarray | None
    odometry_stream: np.ndarray | None
    sensor: SensorInfo
    source: str
    format: str
    metadata: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self):
        self.times = np.ascontiguousarray(self.times, dtype=np.float64)
        if self.times.ndim != 1 or self.times.size == 0:
            raise ValueError(f"times must be a non-empty 1-D array of seconds, got shape {self.times.shape}")
        if not np.isfinite(self.times).all():
            raise ValueError("times must be finite")
        n = self.times.size
        if len(self.ranges) != n or len(self.angles) != n:
            raise ValueError(
                f"need one ranges and one angles array per scan: {n} times, "
                f"{len(self.ranges)} ranges, {len(self.angles)} angles"
            )
        self.ranges = [np.asarray(r, dtype=np.float64) for r in self.ranges]
        for i, (r, a) in enumerate(zip(self.ranges, self.angles)):
            if r.ndim != 1 or r.shape != np.shape(a):
                raise ValueError(f"scan {i}: ranges {r.shape} and angles {np.shape(a)} must be 1-D of equal length")
        if len({r.size for r in self.ranges}) == 1 and self._matrix_base() is None:
            self.ranges = list(np.vstack(self.ranges))  # rows of one (N, n) array: ranges_matrix costs nothing
        self.odometry = _as_poses(self.odometry, "odometry", n)
        self.reference_poses = _as_poses(self.reference_poses, "reference_poses", n)
        if self.odometry_stream is not None:
            s = np.ascontiguousarray(self.odometry_stream, dtype=np.float64)
            if s.ndim != 2 or s.shape[1] != 4:
                raise ValueError(f"odometry_stream must have shape (M, 4) [t, x, y, theta], got {s.shape}")
            self.odometry_stream = s

    @classmethod
    def from_matrix(cls, times, ranges: np.ndarray, angles: np.ndarray, **kwargs) -> "LaserLog":
        """Build a log whose scans all share one beam layout: ranges (N, n) m, angles (n,) rad."""
        R = _readonly(np.ascontiguousarray(ranges, dtype=np.float64))
        A = _readonly(np.ascontiguousarray(angles, dtype=np.float64))
        if R.ndim != 2 or A.shape != (R.shape[1],):
            raise ValueError(f"ranges must be (N, n) and angles (n,), got {R.shape} and {A.shape}")
        return cls(times, list(R), [A] * R.shape[0], **kwargs)

    def __len__(self) -> int:
        return int(self.times.size)

    def __getitem__(self, i: int) -> LaserScan:
        n = len(self)
        if not -n <= i < n:
            raise IndexError(f"scan index {i} out of range for a log of {n} scans")
        i %= n
        return LaserScan(
            index=i,
            time=float(self.times[i]),
            ranges=self.ranges[i],
            angles=self.angles[i],
            odometry=None if self.odometry is None else self.odometry[i],
            reference_pose=None if self.reference_poses is None else self.reference_poses[i],
        )

    def __iter__(self) -> Iterator[LaserScan]:
        return (self[i] for i in range(len(self)))

    @property
    def beam_counts(self) -> np.ndarray:
        """(N,) number of beams of each scan."""
        return np.array([r.size for r in self.ranges], dtype=np.intp)

    @property
    def ranges_matrix(self) -> np.ndarray | None:
        """(N, n) ranges, m, when every scan has n beams (the scans' arrays are its rows);
        None for variable counts."""
        return self._matrix_base()

    def _matrix_base(self) -> np.ndarray | None:
        base = self.ranges[0].base
        if base is None or base.shape != (len(self.ranges), self.ranges[0].size):
            return None
        return base if all(r.base is base for r in self.ranges) else None

    def odometry_trajectory(self) -> np.ndarray:
        """(N, 4) [t s, x m, y m, theta rad] of the per-scan odometry (for lidarmap.evaluation)."""
        return _trajectory(self.times, self.odometry, "odometry", self.source)

    def reference_trajectory(self) -> np.ndarray:
        """(N, 4) [t s, x m, y m, theta rad] of the per-scan reference poses."""
        return _trajectory(self.times, self.reference_poses, "reference poses", self.source)

    def __repr__(self) -> str:
        counts = self.beam_counts
        beams = f"{counts[0]} beams" if (counts == counts[0]).all() else f"{counts.min()}-{counts.max()} beams"
        return (
            f"LaserLog({self.format}, {len(self)} scans, {beams}, "
            f"t={self.times[0]:.3f}..{self.times[-1]:.3f} s, odometry={self.odometry is not None}, "
            f"reference={self.reference_poses is not None}, source={self.source!r})"
        )


def _trajectory(times: np.ndarray, poses: np.ndarray | None, what: str, source: str) -> np.ndarray:
    if poses is None:
        raise ValueError(f"{source} carries no {what}")
    return np.column_stack([times, poses])


def shared_angles(angles: Sequence[float]) -> np.ndarray:
    """A read-only float64 copy of one beam layout, to be shared by many scans."""
    return _readonly(np.array(angles, dtype=np.float64))
