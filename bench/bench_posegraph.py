"""Pose-graph optimisation: lidarmap's C++ core against a NumPy/SciPy Gauss-Newton, same graph, same run.

The graph: a 4 x 4 m square driven about 12 times, 1000 poses 0.2 m apart, 999 odometry edges
(sigma 5 mm, 5 mm, 0.01 rad) and 2001 loop closures (sigma 2 mm, 2 mm, 1 mrad) drawn among
the pose pairs of different laps within 0.13 m on the same side: 3000 edges, initial guess
the odometry chain. The baseline is the same Gauss-Newton written with NumPy (vectorised
errors and Jacobians, H assembled as a scipy.sparse matrix, solved with
scipy.sparse.linalg.spsolve), iterated until the same relative chi2 change. Prints the
median milliseconds per optimisation (building the graph excluded), the ratio, and how far
apart the two solutions are.

Run: python bench/bench_posegraph.py [--repeats N]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

import lidarmap
from lidarmap.se2 import wrap_angle

N_NODES, N_LOOPS = 1000, 2001
SIGMA_ODO = np.array([0.005, 0.005, 0.01])
SIGMA_LOOP = np.array([0.002, 0.002, 0.001])
TOLERANCE = 1e-9


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """inverse(a) * b for rows of poses."""
    d = b[:, :2] - a[:, :2]
    c, s = np.cos(a[:, 2]), np.sin(a[:, 2])
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1], wrap_angle(b[:, 2] - a[:, 2])])


def make_graph(rng: np.random.Generator):
    """Ground truth, initial guess and edges (i, j, z, information)."""
    side, step = 4.0, 0.2
    s = (np.arange(N_NODES) * step) % (4 * side)
    edge = np.minimum((s // side).astype(int), 3)
    heading = edge * np.pi / 2
    corners = np.array([[0, 0], [side, 0], [side, side], [0, side]], dtype=float)
    truth = np.column_stack(
        [
            corners[edge] + (s - edge * side)[:, None] * np.column_stack([np.cos(heading), np.sin(heading)]),
            wrap_angle(heading),
        ]
    )
    d = np.linalg.norm(truth[:, None, :2] - truth[None, :, :2], axis=2)
    same = np.abs(wrap_angle(truth[:, None, 2] - truth[None, :, 2])) < 0.1
    later = np.arange(N_NODES)[None, :] > np.arange(N_NODES)[:, None] + 30
    li, lj = np.nonzero((d < 0.13) & same & later)
    pick = rng.choice(len(li), N_LOOPS, replace=False)
    k = np.arange(N_NODES - 1)
    i, j = np.r_[k, li[pick]], np.r_[k + 1, lj[pick]]
    sig = np.r_[np.broadcast_to(SIGMA_ODO, (len(k), 3)), np.broadcast_to(SIGMA_LOOP, (N_LOOPS, 3))]
    z = relative(truth[i], truth[j]) + rng.normal(size=(len(i), 3)) * sig
    info = np.zeros((len(i), 3, 3))
    info[:, [0, 1, 2], [0, 1, 2]] = 1.0 / sig**2
    chain = [truth[0]]
    for zz in z[: len(k)]:
        chain.append(lidarmap.compose(chain[-1], zz))
    return truth, np.array(chain), i, j, z, info


def errors_and_jacobians(x, i, j, z):
    """e = t2v(Z^-1 X_i^-1 X_j) and its Jacobians A = de/dx_i, B = de/dx_j, vectorised."""
    ci, si = np.cos(x[i, 2]), np.sin(x[i, 2])
    cz, sz = np.cos(z[:, 2]), np.sin(z[:, 2])
    dt = x[j, :2] - x[i, :2]
    u = np.column_stack([ci * dt[:, 0] + si * dt[:, 1], -si * dt[:, 0] + ci * dt[:, 1]]) - z[:, :2]
    e = np.column_stack(
        [cz * u[:, 0] + sz * u[:, 1], -sz * u[:, 0] + cz * u[:, 1], wrap_angle(x[j, 2] - x[i, 2] - z[:, 2])]
    )
    RzT = np.stack([np.stack([cz, sz], -1), np.stack([-sz, cz], -1)], 1)
    RiT = np.stack([np.stack([ci, si], -1), np.stack([-si, ci], -1)], 1)
    dRiT = np.stack([np.stack([-si, ci], -1), np.stack([-ci, -si], -1)], 1)
    M = RzT @ RiT
    A = np.zeros((len(i), 3, 3))
    B = np.zeros((len(i), 3, 3))
    A[:, :2, :2] = -M
    A[:, :2, 2] = np.einsum("nab,nbc,nc->na", RzT, dRiT, dt)
    A[:, 2, 2] = -1.0
    B[:, :2, :2] = M
    B[:, 2, 2] = 1.0
    return e, A, B


def numpy_gauss_newton(x0, i, j, z, info, max_iterations=20):
    """Gauss-Newton on the free nodes 1..N-1, H and g assembled with scipy.sparse, spsolve."""
    x = x0.copy()
    n = len(x) - 1
    # Block (r, c) entries of every edge's four 3x3 blocks, fixed node 0 dropped.
    vi, vj = i - 1, j - 1
    blocks = [(vi, vi, "AA"), (vi, vj, "AB"), (vj, vi, "BA"), (vj, vj, "BB")]
    rr, cc = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")

    def chi2(x):
        e = errors_and_jacobians(x, i, j, z)[0]
        return float(np.einsum("na,nab,nb->", e, info, e))

    cost = chi2(x)
    for _ in range(max_iterations):
        e, A, B = errors_and_jacobians(x, i, j, z)
        J = {"A": A, "B": B}
        rows, cols, vals = [], [], []
        g = np.zeros(3 * n)
        for name, v in (("A", vi), ("B", vj)):
            gv = np.einsum("nba,nbc,nc->na", J[name], info, e)
            ok = v >= 0
            np.add.at(g, (3 * v[ok, None] + np.arange(3)).ravel(), gv[ok].ravel())
        for a, b, (p, q) in blocks:
            ok = (a >= 0) & (b >= 0)
            Hb = np.einsum("nba,nbc,ncd->nad", J[p], info, J[q])[ok]
            rows.append((3 * a[ok, None, None] + rr).ravel())
            cols.append((3 * b[ok, None, None] + cc).ravel())
            vals.append(Hb.ravel())
        H = sp.coo_matrix(
            (np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n)
        ).tocsc()
        dx = spsolve(H, -g)
        x[1:] += dx.reshape(-1, 3)
        x[1:, 2] = wrap_angle(x[1:, 2])
        new = chi2(x)
        done = (cost - new) < TOLERANCE * cost
        cost = new
        if done:
            break
    return x, cost


def build(chain, i, j, z, info) -> lidarmap.PoseGraph:
    g = lidarmap.PoseGraph()
    g.add_nodes(chain)
    g.add_edges(i, j, z, info)
    return g


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    truth, chain, i, j, z, info = make_graph(np.random.default_rng(0))
    print(
        f"graph: {len(chain)} nodes, {len(i)} edges; odometry-only max position error "
        f"{np.linalg.norm(chain[:, :2] - truth[:, :2], axis=1).max():.3f} m"
    )

    ours, base = [], []
    for _ in range(args.repeats):
        g = build(chain, i, j, z, info)
        t0 = time.perf_counter()
        r = g.optimize(tolerance=TOLERANCE)
        ours.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        xb, chi2_b = numpy_gauss_newton(chain, i, j, z, info)
        base.append(time.perf_counter() - t0)
    t0 = time.perf_counter()
    build(chain, i, j, z, info)
    t_build = time.perf_counter() - t0

    x = g.poses
    mo, mb = statistics.median(ours) * 1e3, statistics.median(base) * 1e3
    print(
        f"lidarmap.PoseGraph.optimize : {mo:8.2f} ms  ({r.iterations} iterations, chi2 {r.initial_chi2:.4g} -> {r.final_chi2:.6g}, "
        f"converged {r.converged})"
    )
    print(f"NumPy/SciPy Gauss-Newton    : {mb:8.2f} ms  (chi2 -> {chi2_b:.6g})")
    print(f"ratio                       : {mb / mo:8.1f} x faster")
    print(f"building the graph (add_nodes + add_edges of arrays): {t_build * 1e3:.2f} ms")
    print(
        f"max position difference between the two solutions: {np.abs(x[:, :2] - xb[:, :2]).max():.2e} m; "
        f"max error to the truth {np.linalg.norm(x[:, :2] - truth[:, :2], axis=1).max():.4f} m"
    )


if __name__ == "__main__":
    main()
