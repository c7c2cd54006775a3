"""2D Iterative Closest Point (thesis 5.2, eq. 27/28) on a nanoflann kd-tree.

Convention as Open3D's ``registration_icp(source, target)``: the result maps *source*
points into the *target*'s frame, so when the source is the newer scan the thesis's
accumulation ``T_acc = T_acc @ result.matrix`` (eq. 28) gives the newer scan's pose.
``fitness`` and ``rmse`` are defined as Open3D defines them.
"""

from __future__ import annotations

import inspect
import math
from dataclasses import dataclass, field

import numpy as np

from .. import _core
from ..errors import ArgumentError
from ._validate import INT32_MAX, as_matrix, as_points, integer, positive
from .se2 import matrix_to_pose, pose_to_matrix

__all__ = ["IcpMatcher", "IcpResult", "KERNELS", "METHODS", "icp"]

# The names the C++ core parses (parse_icp_method, parse_robust_kernel); lidarmap.config
# validates against these, and a test checks that the core accepts each of them.
METHODS = ("point_to_point", "point_to_line")
KERNELS = ("none", "huber", "cauchy", "tukey")
_NORMAL_NEIGHBORS = 10  # the default neighbourhood of the local lines, points


@dataclass(frozen=True)
class IcpResult:
    """The outcome of one alignment.

    Attributes
    ----------
    matrix : (3, 3) homogeneous transform mapping source points into the target frame.
    converged : True when fitness and RMSE stopped changing (by less than ``tolerance``)
        before ``max_iterations``; False for an empty scan or no correspondence.
    iterations : number of updates made.
    fitness : fraction of source points with a target point within ``max_distance``.
    rmse : root mean square distance of those correspondences, m.
    correspondences : their number.
    covariance : (3, 3) estimated covariance of (x, y, theta), m^2 and rad^2, usable as
        the EKF's R; a large diagonal (1e6) where the geometry does not constrain it.
    """

    matrix: np.ndarray
    converged: bool
    iterations: int
    fitness: float
    rmse: float
    correspondences: int
    covariance: np.ndarray = field(repr=False)

    @classmethod
    def _from_core(cls, d: dict) -> "IcpResult":
        # The core's dict holds exactly the fields: fill them without the frozen
        # dataclass's per-field __init__ (a tenth of a small alignment's time).
        r = object.__new__(cls)
        r.__dict__.update(d)
        return r

    @property
    def pose(self) -> np.ndarray:
        """(x m, y m, theta rad) of ``matrix``."""
        return matrix_to_pose(self.matrix)

    @property
    def matrix4(self) -> np.ndarray:
        """The 4x4 form of ``matrix`` (z = 0), as Open3D returns it."""
        T = np.eye(4)
        T[:2, :2] = self.matrix[:2, :2]
        T[:2, 3] = self.matrix[:2, 2]
        return T


_IDENTITY = np.eye(3)
_IDENTITY.flags.writeable = False


def _init_matrix(init) -> np.ndarray:
    if init is None:
        return _IDENTITY
    M = np.asarray(init, dtype=np.float64)
    if M.shape == (3,):
        return pose_to_matrix(M)
    if M.shape == (4, 4):
        M = np.array([[M[0, 0], M[0, 1], M[0, 3]], [M[1, 0], M[1, 1], M[1, 3]], [0.0, 0.0, 1.0]])
    return as_matrix(M, "init", (3, 3))


def _options(
    max_distance, max_iterations, tolerance, step_tolerance, method, kernel, kernel_scale, trim_fraction, coarse_stride
) -> tuple:
    """The alignment options checked, in the order the core takes them."""
    if not (
        type(max_distance) is float
        and 0.0 < max_distance < math.inf
        and type(kernel_scale) is float
        and 0.0 < kernel_scale < math.inf
        and type(max_iterations) is int
        and 0 <= max_iterations <= INT32_MAX
        and type(coarse_stride) is int
        and 0 <= coarse_stride <= INT32_MAX
        and type(tolerance) is float
        and tolerance >= 0.0
        and type(step_tolerance) is float
        and step_tolerance >= 0.0
        and type(trim_fraction) is float
        and 0.0 < trim_fraction <= 1.0
        and method in METHODS
        and kernel in KERNELS
    ):  # anything but the plain types takes the checks that name the argument
        if method not in METHODS:
            raise ArgumentError(f"method must be one of {METHODS}, got {method!r}")
        if kernel not in KERNELS:
            raise ArgumentError(f"kernel must be one of {KERNELS}, got {kernel!r}")
        positive(max_distance, "max_distance", "m")
        positive(kernel_scale, "kernel_scale", "m")
        max_iterations = integer(max_iterations, "max_iterations", 0, INT32_MAX)
        if not (0.0 < trim_fraction <= 1.0):
            raise ArgumentError(f"trim_fraction must be in (0, 1], got {trim_fraction}")
        if not (tolerance >= 0.0):
            raise ArgumentError(f"tolerance must be >= 0, got {tolerance}")
        if not (step_tolerance >= 0.0):
            raise ArgumentError(f"step_tolerance must be >= 0, got {step_tolerance}")
        coarse_stride = integer(coarse_stride, "coarse_stride", 0, INT32_MAX)
    return (
        float(max_distance),
        int(max_iterations),
        float(tolerance),
        float(step_tolerance),
        method,
        kernel,
        float(kernel_scale),
        float(trim_fraction),
        int(coarse_stride),
    )


class IcpMatcher:
    """A target scan indexed once so that several sources can be aligned against it: the
    search grid for the first ``max_distance`` asked for (a nanoflann kd-tree for wider
    gates) and, on first point-to-line use, the local lines. Thread-safe; the GIL is
    released.

    Parameters
    ----------
    target : (N, 2) points in metres.
    normal_neighbors : neighbours used to estimate each target normal (point-to-line).
    """

    def __init__(self, target, *, normal_neighbors: int = _NORMAL_NEIGHBORS):
        nn = integer(normal_neighbors, "normal_neighbors", 2, 1 << 16)
        self._target = as_points(target, "target", check_finite=False)  # the core checks
        self._m = _core.IcpMatcher(self._target, nn)

    @property
    def target(self) -> np.ndarray:
        return self._target

    @property
    def normals(self) -> np.ndarray:
        """Unit normals of the target points, (N, 2)."""
        return self._m.normals

    def align(self, source, *, init=None, **options) -> IcpResult:
        """Align ``source`` (N, 2, m) to the target. ``options`` are :func:`icp`'s keyword
        arguments (max_distance, max_iterations, method, kernel, ...), with its defaults."""
        src = as_points(source, "source", check_finite=False)  # the core checks
        if not options.keys() <= _DEFAULTS.keys():
            raise TypeError(f"align() got unexpected keyword argument(s) {sorted(options.keys() - _DEFAULTS.keys())}")
        return IcpResult._from_core(self._m.align(src, _init_matrix(init), *_options(**{**_DEFAULTS, **options})))


def icp(
    source,
    target,
    *,
    init=None,
    max_distance: float = 0.04,
    max_iterations: int = 500,
    tolerance: float = 1e-6,
    step_tolerance: float = 1e-5,
    method: str = "point_to_point",
    kernel: str = "none",
    kernel_scale: float = 0.01,
    trim_fraction: float = 1.0,
    coarse_stride: int = 8,
) -> IcpResult:
    """Align ``source`` to ``target`` (both (N, 2) arrays in metres).

    Parameters
    ----------
    init : initial guess: None (identity), a pose (x, y, theta), a 3x3 or a 4x4 matrix.
    max_distance : correspondence gate, m (the thesis: 0.04).
    max_iterations : at most this many updates (the thesis: 500).
    tolerance : stop when fitness and RMSE (m) change by less than this (Open3D's
        relative_fitness and relative_rmse).
    step_tolerance : point-to-line also stops when an update moves less than this (m and
        rad), as Gauss-Newton ICPs do; point-to-point keeps Open3D's criterion alone.
    method : "point_to_point" (closed-form 2D Kabsch, as Open3D) or "point_to_line"
        (Gauss-Newton on distances to the target's local lines; far fewer iterations).
    kernel : robust kernel on the residuals, "none", "huber", "cauchy" or "tukey", with
        scale ``kernel_scale`` in m.
    trim_fraction : keep only this fraction of the closest correspondences per update.
    coarse_stride : point-to-line only: its first steps (at most three, until one moves
        the scan less than 5 % of ``max_distance``) use every ``coarse_stride``-th source
        point when the source has at least ``50 * coarse_stride`` points, and the full
        source refines from there; 0 or 1 turns this off.

    Returns
    -------
    IcpResult, whose ``matrix`` maps source points into the target frame. An empty
    source or target gives ``converged=False`` and the initial guess.
    """
    tgt = as_points(target, "target", check_finite=False)  # the core checks
    src = as_points(source, "source", check_finite=False)
    opts = _options(
        max_distance,
        max_iterations,
        tolerance,
        step_tolerance,
        method,
        kernel,
        kernel_scale,
        trim_fraction,
        coarse_stride,
    )
    return IcpResult._from_core(_core.IcpMatcher(tgt, _NORMAL_NEIGHBORS).align(src, _init_matrix(init), *opts))


# The alignment options' defaults, written once in icp()'s signature; IcpMatcher.align uses them.
_DEFAULTS = {
    k: p.default for k, p in inspect.signature(icp).parameters.items() if p.kind is p.KEYWORD_ONLY and k != "init"
}
