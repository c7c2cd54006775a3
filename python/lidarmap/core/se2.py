"""SE(2): poses (x m, y m, theta rad), their 3x3 matrices, and scan geometry.

Thesis eq. 2/3: a point p_R in the robot frame maps to p_I = R(theta) p_R + t.
"""

from __future__ import annotations

import math

import numpy as np

from .. import _core

# The unvalidated forms under the names the mapper and the loop closure import (they call
# them many times per scan on poses they made themselves); the formulas live in _poses.
from ._poses import between as _between
from ._poses import compose as _compose
from ._poses import pose_of as _pose_of
from ._poses import wrap_angle
from ._validate import as_matrix, as_points, as_pose, as_vector

_wrap = wrap_angle  # the scalar form's earlier private name

__all__ = [
    "compose",
    "inverse",
    "matrix_to_pose",
    "polar_to_cartesian",
    "voxel_downsample",
    "pose_to_matrix",
    "transform_points",
    "wrap_angle",
]


def pose_to_matrix(pose) -> np.ndarray:
    """Pose (x, y, theta) to the 3x3 homogeneous matrix [[R, t], [0, 0, 1]]."""
    if type(pose) is np.ndarray and pose.dtype == np.float64 and pose.shape == (3,):
        x, y, th = pose.tolist()  # the mapper's poses: no conversion needed, finiteness checked here
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(th)):
            as_pose(pose, "pose")  # raises, with the message
    else:
        x, y, th = as_pose(pose, "pose").tolist()
    c, s = math.cos(th), math.sin(th)
    return np.array([[c, -s, x], [s, c, y], [0.0, 0.0, 1.0]])


def matrix_to_pose(T) -> np.ndarray:
    """3x3 homogeneous matrix (or Open3D-style 4x4) to (x, y, theta), theta = atan2(T10, T00) (eq. 27)."""
    M = np.asarray(T, dtype=np.float64)
    if M.shape == (4, 4):
        return np.array([M[0, 3], M[1, 3], np.arctan2(M[1, 0], M[0, 0])])
    return _pose_of(as_matrix(M, "T", (3, 3)))


def compose(a, b) -> np.ndarray:
    """a * b: the pose b, expressed in frame a, taken to a's parent frame."""
    return _compose(as_pose(a, "a"), as_pose(b, "b"))


def inverse(pose) -> np.ndarray:
    """The inverse pose: compose(pose, inverse(pose)) == (0, 0, 0)."""
    return _between(as_pose(pose, "pose"), np.zeros(3))


def transform_points(pose_or_matrix, points) -> np.ndarray:
    """Points (N, 2) in metres from the frame of a pose (x, y, theta) or 3x3 matrix into its parent frame."""
    T = np.asarray(pose_or_matrix, dtype=np.float64)
    T = pose_to_matrix(T) if T.shape == (3,) else as_matrix(T, "pose_or_matrix", (3, 3))
    return _core.transform_points(T, as_points(points, "points"))


def polar_to_cartesian(
    ranges, angles, *, min_range: float = 0.0, max_range: float = np.inf, return_index: bool = False
):
    """Polar readings to sensor-frame points (eq. 26): x = r cos(phi), y = r sin(phi).

    Parameters
    ----------
    ranges : (N,) array, m. Zero (no return), NaN, inf and readings outside
        [min_range, max_range] are dropped.
    angles : (N,) array, rad.
    return_index : also return the indices of the kept readings.
    """
    r = as_vector(ranges, "ranges")
    a = as_vector(angles, "angles")
    if r.shape != a.shape:
        raise ValueError(f"ranges and angles must have the same length, got {r.shape[0]} and {a.shape[0]}")
    if not (min_range >= 0.0) or not (max_range > min_range):
        raise ValueError(f"need 0 <= min_range < max_range, got min_range={min_range}, max_range={max_range}")
    pts, kept = _core.polar_to_cartesian(r, a, float(min_range), float(max_range))
    return (pts, kept.astype(np.intp)) if return_index else pts


def voxel_downsample(points, size: float) -> np.ndarray:
    """One point per square voxel of side ``size`` m: the first of each voxel (cell
    (floor(x / size), floor(y / size))), in input order. ``points``: (N, 2) m, finite."""
    s = float(size)
    if not (s > 0.0) or not np.isfinite(s):
        raise ValueError(f"size must be a positive, finite voxel side (m), got {size}")
    return _core.voxel_downsample(as_points(points, "points"), s)
