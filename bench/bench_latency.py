"""Per-revolution latency of the mapper: p50 / p99 / max milliseconds, for live use.

    python bench/bench_latency.py [--scenario office-loop] [--seed 0] [--log PATH] [--scans N]

Two inputs, each mapped with the default preset, one revolution at a time as a live link
delivers them, every revolution's processing timed (prediction, de-skew, matching against the
local map with recovery, the filter update, the grid insert, keyframes; loop closure runs
after the run and is not per revolution):

- the virtual X4 (``--scenario``, a simulated run: about 660 samples a revolution at 7 Hz),
  through ``Mapper.feed`` and its revolution assembly;
- a 361-beam log (``--log``, default MIT CSAIL under $LIDARMAP_DATA), through
  ``Mapper.add_scan``.

Run it pinned to one core (``taskset -c 0``) for the one-core figure. The X4's revolution
lasts 125 ms at 8 Hz: the target is a p99 of 5 ms or less. The load average is printed with
the figures: on a shared machine the tail is the other processes'.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

import numpy as np

from lidarmap import MapperConfig
from lidarmap.mapping.mapper import Mapper


def _timed_revolutions(mapper: Mapper) -> list:
    """Wrap the mapper's per-revolution step so that each call's wall time is recorded (s)."""
    times = []
    step = mapper._revolution

    def timed(rev):
        t0 = time.perf_counter()
        out = step(rev)
        times.append(time.perf_counter() - t0)
        return out

    mapper._revolution = timed
    return times


def x4_latency(scenario: str, seed: int) -> tuple:
    """Per-revolution seconds and the mean samples a revolution of a simulated run."""
    from lidarmap.sim import load_scenario

    sc = load_scenario(scenario)
    rec = sc.run(seed=seed)
    m = Mapper(MapperConfig.preset("default"), start=sc.start)
    times = _timed_revolutions(m)
    for a in np.arange(0.0, rec.duration + 0.05, 0.05):  # 50 ms polls, as the live link
        m.feed(rec.between(a, a + 0.05))
    m.finish()
    return np.array(times), len(rec.lidar) / max(m.stats.revolutions, 1)


def log_latency(path: str, scans: int) -> tuple:
    """Per-scan seconds of Mapper.add_scan over a scan-level log, and its beams a scan."""
    from lidarmap.io import read_log
    from lidarmap.io.clock import scan_clock
    from lidarmap.mapping.pipeline import adapt_to_sensor

    log = read_log(path)
    n = min(len(log), scans)
    t = scan_clock(log.times[:n]).times
    m = Mapper(adapt_to_sensor(MapperConfig.preset("default"), log.sensor), start=tuple(log.odometry[0]))
    out = []
    for k in range(n):
        s = log[k]
        t0 = time.perf_counter()
        m.add_scan(float(t[k]), s.ranges, s.angles, odometry=s.odometry)
        out.append(time.perf_counter() - t0)
    return np.array(out), len(log[0].ranges)


def _row(name: str, t: np.ndarray) -> str:
    ms = t * 1e3
    return (
        f"| {name} | {len(t)} | {np.percentile(ms, 50):.2f} | {np.percentile(ms, 99):.2f} | {ms.max():.2f} | "
        f"{ms.mean():.2f} |"
    )


def main() -> int:
    data = Path(os.environ.get("LIDARMAP_DATA", Path(__file__).resolve().parents[2] / "shared" / "data"))
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="office-loop")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--log", default=str(data / "mit-csail" / "mit-csail.clf.gz"))
    ap.add_argument("--scans", type=int, default=100000, help="most scans of the log")
    args = ap.parse_args()
    print(f"load average {os.getloadavg()[0]:.1f}, {len(os.sched_getaffinity(0))} core(s) allowed\n")
    print("| input | revolutions | p50 ms | p99 ms | max ms | mean ms |\n| --- | --- | --- | --- | --- | --- |")
    t, per_rev = x4_latency(args.scenario, args.seed)
    print(_row(f"virtual X4, {args.scenario} seed {args.seed} ({per_rev:.0f} samples a revolution)", t))
    if Path(args.log).is_file():
        t, beams = log_latency(args.log, args.scans)
        print(_row(f"{Path(args.log).name} ({beams} beams a scan)", t))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
