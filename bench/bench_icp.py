"""ICP benchmark: lidarmap against Open3D's registration_icp as the thesis called it.

Same synthetic scans for every method (about 600 points over 360 degrees, 1 m range,
10 mm range noise, 200 consecutive pairs 5-30 mm and 0.5-5 degrees apart). Open3D runs
with one OpenMP thread, max correspondence 40 mm, 500 iterations, identity start, as in
the thesis. Methods are interleaved pair by pair so that machine load affects all alike.
lidarmap's time includes indexing the target (search grid, local lines) and the Python
wrapper; Open3D's excludes building its point clouds. Machine load moves both: compare the
ratio within one run, and run it more than once.

    python bench/bench_icp.py [--pairs 200] [--repeat 3]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")  # before Open3D loads its OpenMP runtime

import numpy as np

import lidarmap
from lidarmap.synthetic import scan_sequence


def _open3d():
    try:
        import open3d as o3d
    except Exception as exc:  # noqa: BLE001 - any import failure means "not available"
        print(f"open3d not importable ({exc}); install it with `pip install open3d-cpu`", file=sys.stderr)
        return None
    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    return o3d


def _errors(pose, truth):
    return float(np.hypot(pose[0] - truth[0], pose[1] - truth[1])), float(abs(lidarmap.wrap_angle(pose[2] - truth[2])))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", type=int, default=200)
    ap.add_argument("--repeat", type=int, default=3, help="time each alignment this many times, keep the fastest")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)

    scans, motions = scan_sequence(args.pairs, n=600, noise=0.01, seed=args.seed)
    o3d = _open3d()
    methods = {
        "lidarmap point-to-point": lambda k: lidarmap.icp(scans[k + 1], scans[k], method="point_to_point"),
        "lidarmap point-to-line": lambda k: lidarmap.icp(scans[k + 1], scans[k], method="point_to_line"),
    }
    if o3d is not None:
        reg = o3d.pipelines.registration
        clouds = []
        for s in scans:
            c = o3d.geometry.PointCloud()
            c.points = o3d.utility.Vector3dVector(np.c_[s, np.zeros(len(s))])  # z = 0, as the thesis did
            clouds.append(c)
        est = reg.TransformationEstimationPointToPoint()
        crit = reg.ICPConvergenceCriteria(max_iteration=500)

        def open3d_icp(k):
            r = reg.registration_icp(clouds[k + 1], clouds[k], 0.04, np.eye(4), est, crit)
            T = np.asarray(r.transformation)
            return np.array([T[0, 3], T[1, 3], np.arctan2(T[1, 0], T[0, 0])])

        methods["Open3D registration_icp (thesis)"] = open3d_icp

    times = {m: [] for m in methods}
    errs = {m: [] for m in methods}
    iters = {m: [] for m in methods}
    for k in range(args.pairs):
        for name, fn in methods.items():
            best = np.inf
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                out = fn(k)
                best = min(best, time.perf_counter() - t0)
            times[name].append(best * 1e3)
            pose = out if isinstance(out, np.ndarray) else out.pose
            errs[name].append(_errors(pose, motions[k]))
            if not isinstance(out, np.ndarray):
                iters[name].append(out.iterations)

    base = "Open3D registration_icp (thesis)"
    base_med = np.median(times[base]) if base in times else None
    print(f"ICP on {args.pairs} synthetic pairs ({np.mean([len(s) for s in scans]):.0f} points, 10 mm noise)\n")
    print(
        "| method | median ms | p90 ms | speed-up vs Open3D | iterations (median) | trans. error median / p90 mm | rot. error median / p90 deg |"
    )
    print("| --- | ---: | ---: | ---: | ---: | ---: | ---: |")
    for name in methods:
        t = np.array(times[name])
        e = np.array(errs[name])
        med = np.median(t)
        ratio = f"{base_med / med:.1f}x" if base_med else "n/a"
        it = f"{np.median(iters[name]):.0f}" if iters[name] else "-"
        print(
            f"| {name} | {med:.3f} | {np.percentile(t, 90):.3f} | {ratio} | {it} | "
            f"{np.median(e[:, 0]) * 1e3:.2f} / {np.percentile(e[:, 0], 90) * 1e3:.2f} | "
            f"{np.degrees(np.median(e[:, 1])):.3f} / {np.degrees(np.percentile(e[:, 1], 90)):.3f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
