"""SE(2) on poses (x m, y m, theta rad), unvalidated: the one place these formulas live.

Every function takes one pose (3,) or an array of poses (N, 3) (rows broadcast). The
public forms with argument checks are :func:`lidarmap.core.se2.compose` and ``inverse``;
the mapper, the loop closure, the readers and the evaluation call these directly on poses
they made themselves.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["between", "chain", "compose", "pose_of", "wrap_angle"]


_PI, _TWO_PI = math.pi, 2.0 * math.pi


def _wrap(a: float) -> float:
    """wrap_angle of one float, in plain Python: the same operations, the same result as
    NumPy's (Python's float % is NumPy's float mod), without building arrays."""
    r = (a + _PI) % _TWO_PI - _PI
    return _PI if r == -_PI else r


def _one(p):
    """A single pose's three coordinates as floats, or None for anything else (arrays of
    poses take the NumPy path)."""
    if type(p) is np.ndarray:
        return p.tolist() if p.shape == (3,) else None
    if type(p) in (tuple, list) and len(p) == 3:
        return [float(v) for v in p]
    return None


def wrap_angle(angle):
    """Wrap an angle or an array of angles (rad) to (-pi, pi]."""
    if isinstance(angle, float):  # np.float64 too
        return _wrap(float(angle))
    a = np.asarray(angle, dtype=np.float64)
    r = np.mod(a + np.pi, 2.0 * np.pi) - np.pi  # [-pi, pi)
    r = np.where(r == -np.pi, np.pi, r)
    return float(r) if r.ndim == 0 else r


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a * b row by row: pose b, expressed in frame a, taken to a's parent frame."""
    pa, pb = _one(a), _one(b)
    if pa is not None and pb is not None:  # one pose each: the same arithmetic on floats
        (ax, ay, at), (bx, by, bt) = pa, pb
        c, s = math.cos(at), math.sin(at)
        return np.array([ax + c * bx - s * by, ay + s * bx + c * by, _wrap(at + bt)])
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    return np.stack(
        [
            a[..., 0] + c * b[..., 0] - s * b[..., 1],
            a[..., 1] + s * b[..., 0] + c * b[..., 1],
            wrap_angle(a[..., 2] + b[..., 2]),
        ],
        axis=-1,
    )


def between(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """inv(a) * b row by row: pose b expressed in the frame of pose a."""
    pa, pb = _one(a), _one(b)
    if pa is not None and pb is not None:  # one pose each: the same arithmetic on floats
        (ax, ay, at), (bx, by, bt) = pa, pb
        c, s = math.cos(at), math.sin(at)
        dx, dy = bx - ax, by - ay
        return np.array([c * dx + s * dy, -s * dx + c * dy, _wrap(bt - at)])
    a = np.asarray(a, dtype=np.float64)
    b = np.asarray(b, dtype=np.float64)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    return np.stack([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[..., 2] - a[..., 2])], axis=-1)


def pose_of(T) -> np.ndarray:
    """(x, y, theta) of a 3x3 homogeneous matrix (theta = atan2(T10, T00), eq. 27)."""
    return np.array([T[0, 2], T[1, 2], np.arctan2(T[1, 0], T[0, 0])])


def chain(start, increments) -> np.ndarray:
    """Poses p_0 = start, p_k = p_{k-1} * increments[k-1]: (K+1, 3) from K robot-frame steps.

    An increment (d, 0, dtheta) is the discrete unicycle of thesis eq. 6: move d along the
    previous heading, then turn by dtheta.
    """
    start = np.asarray(start, dtype=np.float64)
    inc = np.asarray(increments, dtype=np.float64).reshape(-1, 3)
    theta = start[2] + np.concatenate([[0.0], np.cumsum(inc[:, 2])])
    c, s = np.cos(theta[:-1]), np.sin(theta[:-1])
    x = start[0] + np.concatenate([[0.0], np.cumsum(c * inc[:, 0] - s * inc[:, 1])])
    y = start[1] + np.concatenate([[0.0], np.cumsum(s * inc[:, 0] + c * inc[:, 1])])
    return np.column_stack([x, y, wrap_angle(theta)])
