"""Global relocalisation in a saved map: the virtual office, a second run joined anywhere.

The map: office-loop of seed 0 mapped with the default preset (as ``lidarmap demo
--scenario office-loop --seed 0`` does), loop-closed, saved as a session. The joins: the
same scenario simulated with seed 1 (other sensor noise, other odometry errors), cut into
``--joins`` windows of ``--window`` s starting at random times (a seeded RNG); each window's
revolutions, encoders and gyro go to a fresh ``Localizer(session)`` with no start.

The map's frame is the frame the first run's mapper started in; the mapper was given the
scenario's start pose, so it is the world's frame up to the first run's drift and its loop
closure. The truth of the second run is put into the map's frame by the SE(2) motion that
best fits the saved (loop-closed) keyframe positions to the first run's true positions at the
same times (``lidarmap.accuracy.metrics.align_se2``): the frame the map was drawn in as well
as one rigid motion can say. What is left -- the map's own local error -- is reported per
join as ``map cm``: how far the map the localiser tracks against is off where the robot is
at 3 s (its points within 6 m aligned by ICP to the world's true walls; see map_offset).

For each join: whether it was found and when (s of data after the join), the position (cm)
and heading (deg) error at 3 s and the worst over the rest of the window, and then a
summary: how many stay within 5 cm and 1 deg from 3 s on (the issue's target: 19 of 20, in 3
s of data), and the real-time factors -- s of data per CPU s -- of the tracking part and of
the global search part (the revolutions before the filter restarts in the map, the global
searches included). CPU time (time.process_time), the machine being shared.

Run: python bench/relocalise.py [--joins 20] [--window 8] [--seed 7] [--map DIR]
"""

from __future__ import annotations

import argparse
import math
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from lidarmap.accuracy.metrics import align_se2, lookup_poses
from lidarmap.core.se2 import compose, inverse, wrap_angle
from lidarmap.core.icp import IcpMatcher
from lidarmap.mapping.localize import Localizer
from lidarmap.mapping.pipeline import feed_recording, run_scenario
from lidarmap.mapping.session import SESSION_FILE, open_session, save_session
from lidarmap.sim import load_scenario

SCENARIO = "office-loop"
POS_TOL = 0.05  # m
ANG_TOL = math.radians(1.0)  # rad
AT = 3.0  # s of data after the join at which the error is judged


class _TimedLocalizer(Localizer):
    """A Localizer that books the CPU time of each revolution to the search (not located
    yet when it started) or to the tracking."""

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.cpu_search = 0.0
        self.cpu_tracking = 0.0
        self.t_located = None  # s, the revolution's time at which it located itself

    def _revolution(self, rev) -> int:
        was = self.located
        c0 = time.process_time()
        n = super()._revolution(rev)
        dt = time.process_time() - c0
        if was:
            self.cpu_tracking += dt
        else:
            self.cpu_search += dt
            if self.located:
                self.t_located = float(rev.t[-1])
        return n


def build_map(out: Path) -> Path:
    """Map office-loop of seed 0 with the default preset and save the session in ``out``."""
    run = run_scenario(SCENARIO, seed=0)
    save_session(run.mapper, out)
    np.save(out / "truth_seed0.npy", run.groundtruth)
    return out


def map_to_world(session: Path) -> np.ndarray:
    """The SE(2) motion (x m, y m, phi rad) that takes the map's frame to the world's: the
    best fit of the saved keyframe positions to the true positions at their times."""
    _, _, d, _ = open_session(session)
    truth = np.load(session / "truth_seed0.npy")
    kf = d["keyframe_revolutions"].astype(np.intp)
    t = d["corrected"][kf, 0]
    true, ok = lookup_poses(truth, t, max_dt=0.05, interpolate=True)
    est = d["keyframe_poses"][ok]
    return align_se2(est[:, :2], true[ok, :2])


def wall_points(world, step: float = 0.005) -> np.ndarray:
    """The world's true walls sampled every ``step`` m, (N, 2)."""
    out = []
    for x0, y0, x1, y1 in world.segments:
        s = np.linspace(0.0, 1.0, max(int(math.hypot(x1 - x0, y1 - y0) / step), 1) + 1)
        out.append(np.column_stack([x0 + s * (x1 - x0), y0 + s * (y1 - y0)]))
    return np.concatenate(out)


def map_offset(points: np.ndarray, map_to_world: np.ndarray, walls: IcpMatcher, pose) -> float:
    """How far (m) the map the localiser tracks against is off at ``pose`` (map frame): the
    map's points within the LiDAR's reach (6 m), put in the world's frame, aligned to the
    true walls by ICP; the distance that alignment moves the robot's position. A localiser
    that fits this map perfectly is off by about this much."""
    near = points[np.hypot(*(points - np.asarray(pose)[:2]).T) < 6.0]
    if len(near) < 10:
        return math.nan
    world = np.asarray([compose(map_to_world, (x, y, 0.0))[:2] for x, y in near])
    r = walls.align(
        world, max_distance=0.1, max_iterations=50, method="point_to_line", kernel="cauchy", kernel_scale=0.03
    )
    p = compose(map_to_world, pose)
    q = compose(r.pose, p)
    return float(math.hypot(q[0] - p[0], q[1] - p[1]))


def run(args) -> int:
    sc = load_scenario(SCENARIO)
    if args.map is None:
        tmp = Path(tempfile.mkdtemp(prefix="relocalise-"))
        session = build_map(tmp)
    else:
        session = Path(args.map)
        if not (session / SESSION_FILE).is_file() or not (session / "truth_seed0.npy").is_file():
            session.mkdir(parents=True, exist_ok=True)
            print(f"mapping {SCENARIO} seed 0 into {session} ...", file=sys.stderr)
            build_map(session)
    A = map_to_world(session)
    W2M = inverse(A)
    walls = IcpMatcher(wall_points(sc.world))

    second = sc.run(seed=1)
    truth = second.truth.trajectory
    truth_m = np.array([[t, *compose(W2M, p)] for t, *p in truth])
    t_first, t_last = second.start_time, second.start_time + second.duration
    rng = np.random.default_rng(args.seed)
    joins = np.sort(rng.uniform(t_first, t_last - args.window, args.joins))

    kwargs = {}
    rows, cpu_s, cpu_t, data_s, data_t, build = [], 0.0, 0.0, 0.0, 0.0, []
    for j, t0 in enumerate(joins):
        c0 = time.process_time()
        loc = _TimedLocalizer(session, **kwargs)
        build.append(time.process_time() - c0)
        feed_recording(loc, second.between(t0, t0 + args.window))
        est = loc.corrected
        true, ok = lookup_poses(truth_m, est[:, 0], max_dt=0.2, interpolate=True)
        err = np.hypot(est[:, 1] - true[:, 0], est[:, 2] - true[:, 1])
        herr = np.abs(wrap_angle(est[:, 3] - true[:, 2]))
        after = ok & (est[:, 0] >= t0 + AT)
        row = {
            "join": j,
            "t0": t0 - t_first,
            "found": loc.located,
            "searches": loc.global_searches,
            "t_found": None if loc.t_located is None else loc.t_located - t0,
            "e3": float(err[after][0]) if after.any() else math.inf,
            "h3": float(herr[after][0]) if after.any() else math.inf,
            "emax": float(err[after].max()) if after.any() else math.inf,
            "hmax": float(herr[after].max()) if after.any() else math.inf,
            "map": map_offset(loc.local_map.points, A, walls, true[after][0]) if after.any() else math.nan,
        }
        # converged: the first time from which every later pose is within the tolerances
        bad = ok & ((err > POS_TOL) | (herr > ANG_TOL) | ~np.isfinite(err))
        located_rows = np.flatnonzero(ok & (est[:, 0] >= (loc.t_located or math.inf)))
        if loc.located and len(located_rows):
            last_bad = np.flatnonzero(bad)
            k = max(last_bad[-1] + 1, located_rows[0]) if len(last_bad) else located_rows[0]
            row["t_conv"] = float(est[k, 0] - t0) if k < len(est) else None
        else:
            row["t_conv"] = None
        row["ok"] = bool(loc.located and row["emax"] <= POS_TOL and row["hmax"] <= ANG_TOL)
        rows.append(row)
        cpu_s += loc.cpu_search
        cpu_t += loc.cpu_tracking
        if loc.t_located is not None:
            data_s += loc.t_located - t0
            data_t += t0 + args.window - loc.t_located
        print(
            f"join {j:2d} at {row['t0']:6.1f} s: {'found' if row['found'] else 'NOT found'} "
            f"{row['e3'] * 100:.1f} cm / {math.degrees(row['h3']):.2f} deg at 3 s",
            file=sys.stderr,
        )

    def f(v, scale=1.0, fmt="{:.1f}"):
        return "-" if v is None or not math.isfinite(v) else fmt.format(v * scale)

    print(f"map: {SCENARIO} seed 0 (default preset), map frame to world: {np.round(A, 4)} (x m, y m, rad)")
    print(f"joins: seed 1, {args.joins} windows of {args.window:g} s (RNG seed {args.seed})\n")
    print(
        "| join | at s | found | searches | found after s | converged after s | cm at 3 s | deg at 3 s | worst cm | worst deg | map cm |"
    )
    print("| ---: | ---: | :---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(
            f"| {r['join']} | {r['t0']:.1f} | {'yes' if r['found'] else 'no'} | {r['searches']} | {f(r['t_found'])} | "
            f"{f(r['t_conv'])} | {f(r['e3'], 100)} | {f(r['h3'], 180 / math.pi, '{:.2f}')} | {f(r['emax'], 100)} | "
            f"{f(r['hmax'], 180 / math.pi, '{:.2f}')} | {f(r['map'], 100)} |"
        )
    e3 = [r["e3"] for r in rows if math.isfinite(r["e3"])]
    found = sum(r["found"] for r in rows)
    n_ok = sum(r["ok"] for r in rows)
    print()
    print(
        f"found: {found} of {len(rows)}; at 3 s median {f(statistics.median(e3) if e3 else math.inf, 100)} cm, worst {f(max(e3) if e3 else math.inf, 100)} cm / {f(max(r['h3'] for r in rows), 180 / math.pi, '{:.2f}')} deg"
    )
    print(f"tracking: {data_t:.1f} s of data in {cpu_t:.2f} CPU s = {data_t / max(cpu_t, 1e-9):.1f}x real time")
    print(f"global search: {data_s:.1f} s of data in {cpu_s:.2f} CPU s = {data_s / max(cpu_s, 1e-9):.1f}x real time")
    print(f"loading the session: median {statistics.median(build):.2f} CPU s")
    print(f"{n_ok} of {len(rows)} within {POS_TOL * 100:.0f} cm and {math.degrees(ANG_TOL):.0f}° after {AT:g} s")
    return 0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--joins", type=int, default=20, help="random join points (default 20)")
    ap.add_argument("--window", type=float, default=8.0, help="s of data after each join (default 8)")
    ap.add_argument("--seed", type=int, default=7, help="seed of the join times' RNG (default 7)")
    ap.add_argument(
        "--map", default=None, help="folder to keep the mapped session in and reuse (default: a temporary one)"
    )
    return run(ap.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
