"""Predicted (dead reckoning) against corrected (EKF) ATE on the virtual runs, per seed.

    python bench/predicted_vs_corrected.py [--scenarios thesis-a,thesis-b,office-loop]
                                           [--seeds 0,1,2,3,4] [--robot realistic|ideal]

Each scenario is simulated with the given robot model (``realistic``: per-robot wheel radii,
effective track, slip and single-channel encoders; ``ideal``: the old near-perfect robot),
mapped with the default preset, and the ATE (lidarmap.accuracy.metrics.trajectory_ate, m) of
the predicted, corrected and loop-closed trajectories printed as a Markdown table, with the
RMSE of their headings against the truth (a turn in place shows only there).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from lidarmap.accuracy.metrics import trajectory_ate
from lidarmap.config import MapperConfig
from lidarmap.mapping.pipeline import feed_recording
from lidarmap.mapping.mapper import Mapper
from lidarmap.sim import load_scenario


def measure(name: str, seed: int, robot: str, preset: str = "default"):
    sc = load_scenario(name)
    params = sc.params.updated({"robot": {"model": robot}})
    rec = sc.run(seed=seed, params=params)
    m = Mapper(MapperConfig.preset(preset), start=sc.start)
    feed_recording(m, rec)
    m.close_loops()
    truth = rec.truth.trajectory
    out = {k: trajectory_ate(getattr(m, k), truth).translation.rmse for k in ("predicted", "corrected")}
    opt = m.optimized if getattr(m, "optimized", None) is not None and len(m.optimized) else None
    out["optimized"] = trajectory_ate(opt, truth).translation.rmse if opt is not None else float("nan")
    for k in ("predicted", "corrected"):
        est = getattr(m, k)
        th = np.interp(est[:, 0], truth[:, 0], np.unwrap(truth[:, 3]))
        out[k + "_heading"] = float(np.sqrt(np.mean((np.unwrap(est[:, 3]) - th) ** 2)))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="thesis-a,thesis-b,office-loop")
    ap.add_argument("--seeds", default="0,1,2,3,4")
    ap.add_argument("--robot", default="realistic", choices=["realistic", "ideal"])
    ap.add_argument("--preset", default="default")
    a = ap.parse_args()
    seeds = [int(s) for s in a.seeds.split(",")]
    print(
        f"robot {a.robot}, preset {a.preset}: ATE predicted / corrected / loop-closed, m; "
        "heading RMSE predicted / corrected, deg"
    )
    print("| scenario | " + " | ".join(f"seed {s}" for s in seeds) + " | corrected < predicted |")
    print("| --- |" + " --- |" * (len(seeds) + 1))
    t0 = time.perf_counter()
    for name in a.scenarios.split(","):
        cells, wins = [], 0
        for s in seeds:
            r = measure(name, s, a.robot, a.preset)
            wins += r["corrected"] < r["predicted"]
            cells.append(
                f"{r['predicted']:.4f} / {r['corrected']:.4f} / {r['optimized']:.4f}; "
                f"{np.degrees(r['predicted_heading']):.1f}° / {np.degrees(r['corrected_heading']):.1f}°"
            )
        print(f"| {name} | " + " | ".join(cells) + f" | {wins} of {len(seeds)} |", flush=True)
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
