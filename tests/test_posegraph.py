"""The pose graph from Python: a square driven three times against its ground truth, robust
kernels against wrong loop closures, SciPy's least squares as an independent reference,
batch edges against one-by-one edges, and bad input."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import least_squares

import lidarmap
from lidarmap import PoseGraph

SIGMA_ODO = np.array([0.005, 0.005, 0.01])  # m, m, rad per odometry edge
SIGMA_LOOP = np.array([0.002, 0.002, 0.001])  # m, m, rad per loop closure


def wrap(a):
    return (np.asarray(a) + np.pi) % (2 * np.pi) - np.pi


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """inverse(a) * b for rows of poses."""
    a, b = np.atleast_2d(a), np.atleast_2d(b)
    d = b[:, :2] - a[:, :2]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], wrap(b[:, 2] - a[:, 2])])


def square_truth(n: int = 200, laps: int = 3, side: float = 4.0) -> np.ndarray:
    """A side x side m square driven `laps` times counter-clockwise, n equally spaced poses."""
    s = (np.arange(n) * laps * 4 * side / n) % (4 * side)
    edge = np.minimum((s // side).astype(int), 3)
    heading = edge * np.pi / 2
    corners = np.array([[0, 0], [side, 0], [side, side], [0, side]], dtype=float)
    along = (s - edge * side)[:, None] * np.column_stack([np.cos(heading), np.sin(heading)])
    return np.column_stack([corners[edge] + along, wrap(heading)])


def square_edges(truth: np.ndarray, rng: np.random.Generator, wrong_fraction: float = 0.0):
    """Odometry edges (k, k+1) and loop closures from each pose to every pose of an earlier
    lap within 0.13 m on the same side, noisy with the sigmas above; `wrong_fraction` of the
    loop closures are displaced by 2 m. Returns (i, j, z, sigmas, is_loop, is_wrong)."""
    n = len(truth)
    k = np.arange(n - 1)
    d = np.linalg.norm(truth[:, None, :2] - truth[None, :, :2], axis=2)
    same = np.abs(wrap(truth[:, None, 2] - truth[None, :, 2])) < 0.1
    later = np.arange(n)[None, :] > np.arange(n)[:, None] + 30
    li, lj = np.nonzero((d < 0.13) & same & later)
    i = np.concatenate([k, li])
    j = np.concatenate([k + 1, lj])
    is_loop = np.arange(len(i)) >= len(k)
    sig = np.where(is_loop[:, None], SIGMA_LOOP, SIGMA_ODO)
    z = relative(truth[i], truth[j]) + rng.normal(size=(len(i), 3)) * sig
    draw, angle = rng.uniform(size=len(i)), rng.uniform(0, 2 * np.pi, size=len(i))
    is_wrong = is_loop & (draw < wrong_fraction)
    z[is_wrong, :2] += 2.0 * np.column_stack([np.cos(angle), np.sin(angle)])[is_wrong]
    return i, j, z, sig, is_loop, is_wrong


def odometry_chain(truth0, z_odo) -> np.ndarray:
    poses = [np.asarray(truth0, float)]
    for z in z_odo:
        poses.append(lidarmap.compose(poses[-1], z))
    return np.array(poses)


def build(truth, edges, *, keep=None, loop_kernel="none", loop_scale=1.0) -> PoseGraph:
    i, j, z, sig, is_loop, _ = edges
    keep = np.ones(len(i), bool) if keep is None else keep
    g = PoseGraph()
    g.add_nodes(odometry_chain(truth[0], z[~is_loop]))
    odo, loop = ~is_loop & keep, is_loop & keep
    g.add_edges(i[odo], j[odo], z[odo], 1.0 / sig[odo] ** 2)
    g.add_edges(i[loop], j[loop], z[loop], 1.0 / sig[loop] ** 2, kernel=loop_kernel, kernel_scale=loop_scale)
    return g


def max_error(poses, reference) -> float:
    return float(np.linalg.norm(poses[:, :2] - reference[:, :2], axis=1).max())


@pytest.fixture(scope="module")
def truth():
    return square_truth()


def test_square_driven_three_times_is_recovered(truth):
    edges = square_edges(truth, np.random.default_rng(7))
    g = build(truth, edges)
    assert g.num_nodes == 200 and g.num_edges > 300
    odometry_error = max_error(g.poses, truth)
    r = g.optimize()
    assert odometry_error > 0.5
    assert max_error(g.poses, truth) < 0.05  # the loop closures' own noise over levers of up to 5.7 m
    assert r.converged
    assert np.all(np.diff(r.cost_history) <= 0.0)
    assert r.final_chi2 == pytest.approx(r.edge_chi2.sum(), rel=1e-9) == pytest.approx(g.chi2(), rel=1e-9)
    # At the optimum the chi2 follows a chi2 law of 3 (edges - free nodes) degrees of freedom.
    dof = 3 * (g.num_edges - (g.num_nodes - 1))
    assert r.final_chi2 / dof == pytest.approx(1.0, abs=0.25)
    np.testing.assert_array_equal(g.pose(0), truth[0])  # node 0 is fixed by default


def test_robust_kernel_ends_where_the_wrong_closures_are_left_out(truth):
    edges = square_edges(truth, np.random.default_rng(7), wrong_fraction=0.1)
    is_wrong = edges[5]
    assert is_wrong.sum() >= 8
    reference = build(truth, edges, keep=~is_wrong)
    reference.optimize()
    plain = build(truth, edges)
    plain.optimize()
    assert max_error(plain.poses, truth) > 0.5
    robust = build(truth, edges, loop_kernel="dcs", loop_scale=10.0)
    r = robust.optimize()
    assert r.converged and np.all(np.diff(r.cost_history) <= 0.0)
    assert max_error(robust.poses, reference.poses) < 5e-4
    assert max_error(robust.poses, truth) < 0.05
    # The wrong closures end with a large chi2, the right ones do not.
    loop_chi2 = r.edge_chi2[edges[4]]
    assert loop_chi2[is_wrong[edges[4]]].min() > 1e4
    assert loop_chi2[~is_wrong[edges[4]]].max() < 30.0


def test_equals_scipy_least_squares_on_a_small_loop():
    truth = square_truth(n=40, laps=1, side=2.0)
    rng = np.random.default_rng(8)
    n = len(truth)
    i = np.r_[np.arange(n - 1), n - 1, 10]
    j = np.r_[np.arange(1, n), 0, 30]
    info = np.diag(1.0 / np.array([0.01, 0.02, 0.01]) ** 2)
    info[0, 1] = info[1, 0] = 2000.0  # correlated x, y: a full information matrix
    z = relative(truth[i], truth[j]) + rng.normal(size=(len(i), 3)) * [0.01, 0.02, 0.01]
    g = PoseGraph()
    g.add_nodes(truth + rng.normal(size=truth.shape) * [0.05, 0.05, 0.02] * (np.arange(n) > 0)[:, None])
    g.add_edges(i, j, z, np.broadcast_to(info, (len(i), 3, 3)))
    x0 = g.poses
    r = g.optimize(tolerance=1e-15, max_iterations=50)
    assert r.converged

    L = np.linalg.cholesky(info).T  # e^T info e = |L e|^2

    def residuals(free):
        x = np.vstack([x0[:1], free.reshape(-1, 3)])
        e = relative(z, relative(x[i], x[j]))  # t2v(Z^-1 X_i^-1 X_j)
        return (e @ L.T).ravel()

    ref = least_squares(residuals, x0[1:].ravel(), method="lm", xtol=1e-15, ftol=1e-15, gtol=1e-15)
    ours = g.poses[1:]
    theirs = ref.x.reshape(-1, 3)
    np.testing.assert_allclose(ours[:, :2], theirs[:, :2], atol=1e-7)
    np.testing.assert_allclose(wrap(ours[:, 2] - theirs[:, 2]), 0.0, atol=1e-7)
    assert r.final_chi2 == pytest.approx(2 * ref.cost, rel=1e-8)


def test_batch_edges_equal_one_by_one(truth):
    i, j, z, sig, is_loop, _ = square_edges(truth[:80], np.random.default_rng(1))
    a, b = PoseGraph(), PoseGraph()
    start = odometry_chain(truth[0], z[~is_loop])
    assert list(a.add_nodes(start)) == list(range(len(start)))
    for p in start:
        b.add_node(p)
    info = np.stack([np.diag(1.0 / s**2) for s in sig])
    ids = a.add_edges(i, j, z, info, kernel="huber", kernel_scale=2.0)
    ids_b = [
        b.add_edge(int(p), int(q), zz, inf, kernel="huber", kernel_scale=2.0) for p, q, zz, inf in zip(i, j, z, info)
    ]
    assert list(ids) == ids_b
    ra, rb = a.optimize(), b.optimize()
    np.testing.assert_array_equal(a.poses, b.poses)
    np.testing.assert_array_equal(ra.cost_history, rb.cost_history)
    np.testing.assert_array_equal(ra.edge_chi2, rb.edge_chi2)


def test_fix_and_set_pose():
    g = PoseGraph()
    g.add_nodes([(0, 0, 0), (1, 0, 0), (2, 0, 0)])
    g.add_edges([0, 1], [1, 2], [(1, 0, 0), (1, 0, 0)], [(1, 1, 1), (1, 1, 1)])
    g.fix(0, False)
    g.fix(2)
    g.set_pose(2, (5.0, 1.0, 0.5))
    g.optimize()
    np.testing.assert_array_equal(g.pose(2), (5.0, 1.0, 0.5))
    np.testing.assert_allclose(g.pose(0), lidarmap.compose((5.0, 1.0, 0.5), (-2.0, 0.0, 0.0)), atol=1e-9)
    assert not g.is_fixed(0) and g.is_fixed(2)


def test_bad_input_names_the_argument():
    g = PoseGraph()
    with pytest.raises(ValueError, match="pose"):
        g.add_node((0.0, np.nan, 0.0))
    with pytest.raises(ValueError, match="pose"):
        g.add_node((0.0, 0.0))
    with pytest.raises(ValueError, match="poses"):
        g.add_nodes(np.zeros((3, 2)))
    with pytest.raises(TypeError, match="poses"):
        g.add_nodes([["a", "b", "c"]])
    g.add_nodes([(0, 0, 0), (1, 0, 0), (2, 0, 0)])
    eye = np.eye(3)
    with pytest.raises(ValueError, match="j = 3 is not a node"):
        g.add_edge(0, 3, (1, 0, 0), eye)
    with pytest.raises(TypeError, match="i must be an integer"):
        g.add_edge(0.5, 1, (1, 0, 0), eye)
    with pytest.raises(ValueError, match="different nodes"):
        g.add_edge(1, 1, (1, 0, 0), eye)
    with pytest.raises(ValueError, match="z must be finite"):
        g.add_edge(0, 1, (1, np.inf, 0), eye)
    with pytest.raises(ValueError, match="information must be symmetric"):
        g.add_edge(0, 1, (1, 0, 0), [[1, 0.5, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="information must be positive definite"):
        g.add_edge(0, 1, (1, 0, 0), (1, 0, 1))
    with pytest.raises(ValueError, match="kernel must be one of"):
        g.add_edge(0, 1, (1, 0, 0), eye, kernel="tukey")
    with pytest.raises(ValueError, match="kernel_scale"):
        g.add_edge(0, 1, (1, 0, 0), eye, kernel="huber", kernel_scale=0.0)
    # Batches: the row is named, and nothing is added.
    z = np.zeros((2, 3))
    with pytest.raises(ValueError, match=r"information\[1\] must be positive definite"):
        g.add_edges([0, 1], [1, 2], z, [eye, -eye])
    with pytest.raises(ValueError, match=r"information\[0\] must be finite"):
        g.add_edges([0, 1], [1, 2], z, [eye * np.nan, eye])
    with pytest.raises(ValueError, match=r"j\[1\] = 7 is not a node"):
        g.add_edges([0, 1], [1, 7], z, [eye, eye])
    with pytest.raises(TypeError, match="i must hold integer"):
        g.add_edges([0.0, 1.0], [1, 2], z, [eye, eye])
    with pytest.raises(ValueError, match="same length"):
        g.add_edges([0, 1], [1, 2], np.zeros((3, 3)), [eye, eye])
    with pytest.raises(ValueError, match="z must have shape"):
        g.add_edges([0, 1], [1, 2], np.zeros((2, 2)), [eye, eye])
    with pytest.raises(ValueError, match="information must have shape"):
        g.add_edges([0, 1], [1, 2], z, np.ones((2, 2)))
    with pytest.raises(ValueError, match="different nodes"):
        g.add_edges([0, 2], [1, 2], z, [eye, eye])
    assert g.num_edges == 0
    with pytest.raises(ValueError, match="i = 9 is not a node"):
        g.fix(9)
    # Node 2 has no edge to a fixed node: refused rather than a singular solve.
    g.add_edge(0, 1, (1, 0, 0), eye)
    with pytest.raises(ValueError, match="node 2 is not linked by edges to a fixed node"):
        g.optimize()
    g.fix(2)
    with pytest.raises(TypeError, match="max_iterations"):
        g.optimize(max_iterations=2.5)
    with pytest.raises(ValueError, match="max_iterations"):
        g.optimize(max_iterations=-1)
    with pytest.raises(ValueError, match="tolerance"):
        g.optimize(tolerance=-1e-3)
    with pytest.raises(ValueError, match="lambda_initial"):
        g.optimize(lambda_initial=0.0)
    assert g.optimize().converged
