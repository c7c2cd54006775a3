"""The whole pipeline against the thesis's own method on a public log, back to back, same run.

    python bench/bench_thesis_method.py [--log PATH] [--relations PATH] [--repeats N]

The thesis's method: each scan aligned to the previous one with Open3D's point-to-point
``registration_icp`` (the thesis's call: 0.04 m gate, identity start, 500 iterations, z = 0),
the transforms accumulated (T_acc = T_acc T, eq. 28) and fed to the EKF as a pose
observation after the log's odometry increment predicted it (the "thesis" preset's P0, Q
and R); no map. lidarmap: ``lidarmap.pipeline.replay`` with the default preset -- scan to
map matching with recovery, the growable grid, loop closure. Both start from the parsed
log (reading it is timed apart); each is run ``--repeats`` times, interleaved, and the
fastest run counts (the machine is shared: the fastest is the least disturbed). Prints
each one's processing time, real-time factor (log duration / processing time), CPU time,
the ratio of the real-time factors and, with a relations file, both relation errors.

Default log: MIT CSAIL under $LIDARMAP_DATA (``mit-csail/mit-csail.clf.gz``). Needs the
``bench`` extra (open3d-cpu). Open3D runs with one OpenMP thread (``OMP_NUM_THREADS=1``),
as lidarmap does.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

os.environ.setdefault("OMP_NUM_THREADS", "1")  # one core for both, before Open3D loads its OpenMP runtime

from lidarmap import EKF, MapperConfig
from lidarmap.core.se2 import _between, _compose, _pose_of  # noqa: E402
from lidarmap.io import read_log  # noqa: E402
from lidarmap.io.clock import scan_clock  # noqa: E402
from lidarmap.mapping.mapper import Mapper  # noqa: E402
from lidarmap.mapping.pipeline import adapt_to_sensor  # noqa: E402


def thesis_method(log, times: np.ndarray) -> np.ndarray:
    """The thesis's method over the log; returns the corrected trajectory (N, 4) [t, x, y, theta]."""
    import open3d as o3d

    o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
    reg = o3d.pipelines.registration
    est, crit = reg.TransformationEstimationPointToPoint(), reg.ICPConvergenceCriteria(max_iteration=500)
    e = MapperConfig.preset("thesis").ekf
    sensor = log.sensor
    start = np.asarray(log.odometry[0] if log.odometry is not None else (0.0, 0.0, 0.0), dtype=np.float64)
    ekf = EKF(start, P0=e.P0, Q=e.Q, R=e.R)
    R = np.diag(e.R)
    t_acc, prev, prev_odo, out = np.eye(3), None, None, []
    for k in range(len(log)):
        s = log[k]
        r, a = np.asarray(s.ranges), np.asarray(s.angles)
        ok = np.isfinite(r) & (r > sensor.min_range) & (r < sensor.max_range)
        cloud = o3d.geometry.PointCloud()
        cloud.points = o3d.utility.Vector3dVector(
            np.c_[r[ok] * np.cos(a[ok]), r[ok] * np.sin(a[ok]), np.zeros(ok.sum())]
        )
        if prev_odo is not None and s.odometry is not None:
            ekf.predict_odometry(_between(prev_odo, s.odometry), max(times[k] - times[k - 1], 0.0))
        prev_odo = s.odometry
        if prev is not None:
            T = np.asarray(reg.registration_icp(cloud, prev, 0.04, np.eye(4), est, crit).transformation)
            t_acc = t_acc @ np.array([[T[0, 0], T[0, 1], T[0, 3]], [T[1, 0], T[1, 1], T[1, 3]], [0.0, 0.0, 1.0]])
            ekf.update(_compose(start, _pose_of(t_acc)), R)
        prev = cloud
        out.append([times[k], *ekf.x])
    return np.array(out)


def lidarmap_pipeline(log, times: np.ndarray) -> Mapper:
    """lidarmap.pipeline.replay's loop over the parsed log (default preset, loop closure)."""
    cfg = adapt_to_sensor(MapperConfig.preset("default"), log.sensor)
    start = (
        log.reference_poses[0]
        if log.reference_poses is not None
        else (log.odometry[0] if log.odometry is not None else (0.0, 0.0, 0.0))
    )
    m = Mapper(cfg, start=tuple(start))
    for k in range(len(log)):
        s = log[k]
        m.add_scan(float(times[k]), s.ranges, s.angles, odometry=s.odometry)
    m.close_loops()
    return m


def timed(fn, *args):
    w, c = time.perf_counter(), time.process_time()
    out = fn(*args)
    return out, time.perf_counter() - w, time.process_time() - c


def main() -> int:
    data = Path(os.environ.get("LIDARMAP_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--log", default=str(data / "mit-csail" / "mit-csail.clf.gz"))
    ap.add_argument("--relations", default=str(data / "mit-csail" / "mit-csail.relations"))
    ap.add_argument("--repeats", type=int, default=2)
    args = ap.parse_args()
    t0 = time.perf_counter()
    log = read_log(args.log)
    read_s = time.perf_counter() - t0
    times = scan_clock(log.times).times
    duration = float(times[-1] - times[0])
    best = {"thesis": (math.inf, 0.0, None), "lidarmap": (math.inf, 0.0, None)}
    for _ in range(args.repeats):
        for name, fn in (("thesis", thesis_method), ("lidarmap", lidarmap_pipeline)):
            out, wall, cpu = timed(fn, log, times)
            if wall < best[name][0]:
                best[name] = (wall, cpu, out)
    print(
        f"{Path(args.log).name}: {len(log)} scans, {duration:.1f} s of data (read in {read_s:.2f} s); "
        f"fastest of {args.repeats}, load average {os.getloadavg()[0]:.1f}\n"
    )
    print("| method | processing s | CPU s | real-time factor |\n| --- | --- | --- | --- |")
    labels = {
        "thesis": "thesis's method (Open3D scan to scan + EKF, no map)",
        "lidarmap": "lidarmap replay (scan to map, grid, loop closure)",
    }
    for name in ("thesis", "lidarmap"):
        wall, cpu, _ = best[name]
        print(f"| {labels[name]} | {wall:.2f} | {cpu:.2f} | {duration / wall:.0f}x |")
    print(f"\nlidarmap / thesis real-time factor: {best['thesis'][0] / best['lidarmap'][0]:.2f}x")
    if args.relations and Path(args.relations).is_file():
        from lidarmap.evaluation import read_relations, relation_error

        rel = read_relations(args.relations)
        m = best["lidarmap"][2]
        print(
            f"relation error: thesis's method {relation_error(best['thesis'][2], rel).translation_mean_m:.3f} m, "
            f"lidarmap loop-closed {relation_error(m.optimized, rel).translation_mean_m:.4f} m"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
