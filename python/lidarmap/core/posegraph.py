"""SE(2) pose graph: loop closing over a trajectory of poses (x m, y m, theta rad).

Nodes are poses in the world; an edge ``(i, j, z, information)`` measures ``z``, the pose of
node j in the frame of node i (``z = inverse(x_i) * x_j``), with ``information`` the inverse
of its covariance (1/m^2 for x and y, 1/rad^2 for theta, symmetric positive definite). The
error of an edge is ``e = t2v(Z^-1 X_i^-1 X_j)`` (angle wrapped) and the optimiser minimises
``sum rho(e^T information e)`` over the free nodes by Levenberg-Marquardt with analytic
Jacobians and a sparse Cholesky factorisation (C++ core). Node 0 is fixed by default.

Robust kernels (per edge, for loop closures that may be wrong), with ``s`` the edge's chi2
and ``k = kernel_scale`` a whitened error (dimensionless, in standard deviations):

- ``"huber"``: ``rho = s`` up to ``k^2``, then ``2 k sqrt(s) - k^2`` (bounded pull);
- ``"cauchy"``: ``rho = k^2 log(1 + s / k^2)`` (the pull of a far edge fades as 1/s);
- ``"dcs"``: dynamic covariance scaling (Agarwal et al., ICRA 2013) with ``Phi = k^2``: the
  edge's information is scaled by ``min(1, 2 Phi / (Phi + s))^2`` (fades as 1/s^2).

A small ``k`` from a poor initial guess can leave DCS and Cauchy with almost no pull,
since at first every loop closure looks wrong: from an odometry chain that drifted 0.6 m,
against loop closures of 2 mm sigma, ``k = 10`` rejects closures that are 2 m off and ends
at the solution without them, while DCS with ``k = 1`` barely moves. After optimising, the
edges with a large ``edge_chi2`` are the rejected ones.
"""

from __future__ import annotations

import numbers
from dataclasses import dataclass
from typing import Any

import numpy as np

from .. import _core
from ..errors import ArgumentError, ArgumentTypeError
from ._validate import INT32_MAX, as_covariance, as_pose, as_poses, as_vector, integer, positive, real

__all__ = ["PoseGraph", "PoseGraphResult", "KERNELS"]

KERNELS = ("none", "huber", "cauchy", "dcs")


@dataclass(frozen=True)
class PoseGraphResult:
    """Outcome of :meth:`PoseGraph.optimize`.

    iterations : linearisations done.
    initial_chi2, final_chi2 : sum of ``e^T information e`` over the edges, before and after.
    initial_cost, final_cost : the minimised ``sum rho(chi2)`` (equal to chi2 without kernels).
    converged : the cost changed by less than ``tolerance`` (relative) or could not be
        lowered further; False if ``max_iterations`` ran out first.
    cost_history : cost at the start and after each iteration (never increases).
    edge_chi2 : (M,) chi2 of each edge at the end, in the order the edges were added.
    """

    iterations: int
    initial_chi2: float
    final_chi2: float
    initial_cost: float
    final_cost: float
    converged: bool
    cost_history: np.ndarray
    edge_chi2: np.ndarray


def _index(value: Any, name: str, n: int) -> int:
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, numbers.Integral):
        raise ArgumentTypeError(f"{name} must be an integer node index, got {type(value).__name__}")
    v = int(value)
    if not 0 <= v < n:
        raise ArgumentError(f"{name} = {v} is not a node (the graph has {n} nodes)")
    return v


def _indices(value: Any, name: str, n: int) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype == bool or not np.issubdtype(arr.dtype, np.integer):
        raise ArgumentTypeError(f"{name} must hold integer node indices, got dtype {arr.dtype}")
    if arr.ndim != 1:
        raise ArgumentError(f"{name} must be one-dimensional, got shape {arr.shape}")
    bad = (arr < 0) | (arr >= n)
    if bad.any():
        raise ArgumentError(f"{name}[{int(np.argmax(bad))}] = {arr[bad][0]} is not a node (the graph has {n} nodes)")
    return np.ascontiguousarray(arr, dtype=np.int64)


def _informations(value: Any, name: str, m: int) -> np.ndarray:
    """(M, 3, 3) symmetric positive definite matrices, or (M, 3) diagonals, as (M, 9) rows."""
    arr = np.asarray(value)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ArgumentTypeError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    arr = arr.astype(np.float64)
    if arr.shape == (m, 3):
        arr = arr[:, :, None] * np.eye(3)
    if arr.shape != (m, 3, 3):
        raise ArgumentError(f"{name} must have shape ({m}, 3, 3) or ({m}, 3) (diagonals), got shape {arr.shape}")
    finite = np.isfinite(arr).all(axis=(1, 2))
    if not finite.all():
        raise ArgumentError(f"{name}[{int(np.argmin(finite))}] must be finite (no NaN or inf)")
    scale = np.maximum(1.0, np.abs(arr).max(axis=(1, 2), initial=0.0))
    sym = np.abs(arr - arr.transpose(0, 2, 1)).max(axis=(1, 2), initial=0.0) <= 1e-9 * scale
    if not sym.all():
        raise ArgumentError(f"{name}[{int(np.argmin(sym))}] must be symmetric")
    if m:
        pd = np.linalg.eigvalsh(arr).min(axis=1) > 0.0
        if not pd.all():
            raise ArgumentError(f"{name}[{int(np.argmin(pd))}] must be positive definite (1/m^2, 1/rad^2 > 0)")
    return np.ascontiguousarray(arr.reshape(m, 9))


def _kernel(kernel: Any, kernel_scale: Any) -> tuple[str, float]:
    if kernel not in KERNELS:
        raise ArgumentError(f"kernel must be one of {KERNELS}, got {kernel!r}")
    return kernel, positive(kernel_scale, "kernel_scale", "standard deviations")


class PoseGraph:
    """An SE(2) pose graph; see the module docstring for the model and the kernels.

    Example
    -------
    >>> g = PoseGraph()
    >>> a, b = g.add_node((0, 0, 0)), g.add_node((1.1, 0, 0))
    >>> g.add_edge(a, b, (1.0, 0.0, 0.0), information=(1e4, 1e4, 1e3))
    0
    >>> g.optimize().converged
    True
    """

    def __init__(self) -> None:
        self._g = _core.PoseGraph()

    # -- nodes -------------------------------------------------------------------------
    def add_node(self, pose) -> int:
        """Add a node at its initial guess (x m, y m, theta rad); returns its index."""
        return int(self._g.add_node(as_pose(pose, "pose")))

    def add_nodes(self, poses) -> np.ndarray:
        """Add one node per row of ``poses`` (N, 3) (m, m, rad); returns their indices."""
        arr = as_poses(poses, "poses")
        first = int(self._g.add_nodes(arr))
        return np.arange(first, first + len(arr))

    def fix(self, i: int, fixed: bool = True) -> None:
        """Hold node ``i`` at its pose during optimisation (``fixed=False`` releases it).
        Each group of nodes linked by edges needs at least one fixed node."""
        self._g.fix(_index(i, "i", self.num_nodes), bool(fixed))

    def is_fixed(self, i: int) -> bool:
        return bool(self._g.is_fixed(_index(i, "i", self.num_nodes)))

    def set_pose(self, i: int, pose) -> None:
        """Move node ``i`` to ``pose`` (x m, y m, theta rad), e.g. a new initial guess."""
        self._g.set_pose(_index(i, "i", self.num_nodes), as_pose(pose, "pose"))

    def pose(self, i: int) -> np.ndarray:
        """Pose of node ``i`` (x m, y m, theta rad), a copy."""
        return np.array(self._g.pose(_index(i, "i", self.num_nodes)))

    @property
    def poses(self) -> np.ndarray:
        """(N, 3) poses of all nodes (x m, y m, theta rad in (-pi, pi]), a copy."""
        return np.asarray(self._g.poses)

    @property
    def num_nodes(self) -> int:
        return int(self._g.num_nodes)

    @property
    def num_edges(self) -> int:
        return int(self._g.num_edges)

    # -- edges -------------------------------------------------------------------------
    def add_edge(self, i: int, j: int, z, information, *, kernel: str = "none", kernel_scale: float = 1.0) -> int:
        """Add a measurement ``z`` (x m, y m, theta rad) of node j's pose in node i's frame.

        ``information``: the inverse covariance of ``z``, a (3,) diagonal or a (3, 3)
        symmetric positive definite matrix (1/m^2, 1/rad^2). ``kernel`` and
        ``kernel_scale`` (standard deviations): see the module docstring. Returns the
        edge's index (its position in :attr:`PoseGraphResult.edge_chi2`).
        """
        n = self.num_nodes
        ii, jj = _index(i, "i", n), _index(j, "j", n)
        if ii == jj:
            raise ArgumentError(f"i and j must be different nodes, got {ii} twice")
        k, s = _kernel(kernel, kernel_scale)
        return int(self._g.add_edge(ii, jj, as_pose(z, "z"), as_covariance(information, "information"), k, s))

    def add_edges(self, i, j, z, information, *, kernel: str = "none", kernel_scale: float = 1.0) -> np.ndarray:
        """Add M edges at once: ``i``, ``j`` (M,) node indices, ``z`` (M, 3) (m, m, rad),
        ``information`` (M, 3, 3) or (M, 3) diagonals (1/m^2, 1/rad^2), one kernel for all.
        Same as M calls of :meth:`add_edge`; nothing is added if any row is bad. Returns
        the edges' indices."""
        n = self.num_nodes
        ii, jj = _indices(i, "i", n), _indices(j, "j", n)
        zz = as_poses(z, "z")
        if not len(ii) == len(jj) == len(zz):
            raise ValueError(f"i, j and z must have the same length, got {len(ii)}, {len(jj)} and {len(zz)}")
        same = ii == jj
        if same.any():
            raise ArgumentError(
                f"i and j must be different nodes, got {ii[same][0]} twice at row {int(np.argmax(same))}"
            )
        info = _informations(information, "information", len(ii))
        k, s = _kernel(kernel, kernel_scale)
        first = int(self._g.add_edges(ii, jj, zz, info, k, s))
        return np.arange(first, first + len(ii))

    # -- optimisation ------------------------------------------------------------------
    def chi2(self) -> float:
        """Sum of ``e^T information e`` over the edges at the current poses (no kernel)."""
        return float(self._g.chi2())

    def optimize(
        self, max_iterations: int = 20, tolerance: float = 1e-9, lambda_initial: float = 1e-7
    ) -> PoseGraphResult:
        """Levenberg-Marquardt over the free nodes; the poses are updated in place.

        max_iterations : linearisations at most (>= 0).
        tolerance : stop when an iteration lowers the cost by less than this fraction of it.
        lambda_initial : initial damping, relative to the largest diagonal entry of H.

        The C++ core runs without the GIL. The graph serialises its calls: another thread's
        add_node or add_edge waits until the optimisation is over. ``converged`` is False
        whenever the chi2 is not finite; an edge whose chi2 is already infinite at the
        current poses (poses, z or information too large) raises NumericalError.
        """
        its = integer(max_iterations, "max_iterations", 0, INT32_MAX)
        tol = real(tolerance, "tolerance", minimum=0.0)
        lam = positive(lambda_initial, "lambda_initial")
        r = self._g.optimize(its, tol, lam)
        return PoseGraphResult(
            iterations=int(r["iterations"]),
            initial_chi2=float(r["initial_chi2"]),
            final_chi2=float(r["final_chi2"]),
            initial_cost=float(r["initial_cost"]),
            final_cost=float(r["final_cost"]),
            converged=bool(r["converged"]),
            cost_history=as_vector(r["cost_history"], "cost_history"),
            edge_chi2=as_vector(r["edge_chi2"], "edge_chi2"),
        )
