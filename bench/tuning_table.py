"""Tuned Q/R against the thesis's hand-picked gains on held-out runs of the office world.

    python bench/tuning_table.py [--budget S] [--max-evals N] [--tune-seed 0] [--eval-seeds 1,2,3,4]
                                 [--duration S] [--out DIR]

Q and R are searched with lidarmap.tuning.tune on one simulated run of ``office-loop`` (the
tuning seed, optionally only its first ``--duration`` s), starting from the default preset.
Then every configuration maps the held-out seeds, whole runs, and the ATE of the corrected
trajectory (RMSE of the SE(2)-aligned positions against the ground truth, m) is tabled:

* thesis gains A / B: lidarmap's default pipeline with the thesis's Q and R as we read them
  (lidarmap.figures.thesis_gains: B is the published numbers) and the thesis's observation
  z = [t_x, t_y, theta_gyro] (eq. 30) with fixed R;
* the default preset (R from the ICP covariance, a separate gyro update);
* the tuned configuration;
* for context, the thesis's whole program (the "thesis" preset: scan-to-scan ICP accumulated
  as an absolute observation) with the LiDAR's full 10 m.

The table is printed and written to DIR/tuning_table.{md,csv} with the tuned YAML.
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import time
from pathlib import Path

from lidarmap.config import MapperConfig
from lidarmap.figures import thesis_gains
from lidarmap.tuning import evaluate_config, runs_from_scenario, tune


def thesis_gains_on_default(scenario: str) -> MapperConfig:
    c = MapperConfig.preset("default")
    g = thesis_gains(scenario)
    c.ekf = dataclasses.replace(c.ekf, Q=g["Q"], R=g["R"], r_from_icp=False, heading_from="gyro", gyro_variance=None)
    return c


def thesis_program_full_range() -> MapperConfig:
    c = MapperConfig.preset("thesis")
    c.scan.max_range = 10.0
    c.grid.growable = True
    return c


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--budget", type=float, default=900.0, help="tuning time, s")
    ap.add_argument("--max-evals", type=int, default=80, help="most tuning evaluations")
    ap.add_argument("--tune-seed", type=int, default=0)
    ap.add_argument("--eval-seeds", default="1,2,3,4")
    ap.add_argument("--duration", type=float, help="tune on the first DURATION s of the tuning run only")
    ap.add_argument("--consistency", type=float, default=0.0, help="weight of the NEES/NIS factor")
    ap.add_argument("--tuned", help="a tuned YAML to evaluate instead of tuning")
    ap.add_argument("--out", default="out/bench", help="output directory")
    args = ap.parse_args()
    eval_seeds = [int(s) for s in args.eval_seeds.split(",")]
    if args.tune_seed in eval_seeds:
        ap.error("the tuning seed must not be one of the evaluation seeds")
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    tuning_runs = runs_from_scenario("office-loop", [args.tune_seed], args.duration)
    on_tuning = {}  # {label: ATE on the tuning run, m} that the search already measured
    if args.tuned:
        tuned = MapperConfig.from_yaml(args.tuned)
        print(f"tuned configuration from {args.tuned}")
    else:
        t0 = time.perf_counter()
        result = tune(
            tuning_runs,
            MapperConfig.preset("default"),
            budget=args.budget,
            max_evals=args.max_evals,
            consistency_weight=args.consistency,
        )
        tuned = result.config
        print(result.summary())
        print(f"tuning took {time.perf_counter() - t0:.0f} s")
        tuned.to_yaml(out / "tuned_office.yaml")
        on_tuning = {"lidarmap default preset": result.start.ate, "lidarmap tuned": result.best.ate}

    configs = {
        "thesis gains A (balanced), thesis observation": thesis_gains_on_default("thesis-a"),
        "thesis gains B (published values), thesis observation": thesis_gains_on_default("thesis-b"),
        "lidarmap default preset": MapperConfig.preset("default"),
        "lidarmap tuned": tuned,
        "thesis's whole program, 10 m range (context)": thesis_program_full_range(),
    }
    held = runs_from_scenario("office-loop", eval_seeds)
    rows = []
    for label, cfg in configs.items():
        t0 = time.perf_counter()
        on_tuning_ate = on_tuning[label] if label in on_tuning else evaluate_config(cfg, tuning_runs).ate
        ev = evaluate_config(cfg, held)
        rows.append([label, on_tuning_ate, *ev.ates, ev.ate, ev.nees_ratio, ev.nis_ratio])
        print(f"{label}: held-out mean ATE {ev.ate:.4f} m ({time.perf_counter() - t0:.0f} s)", flush=True)

    e = tuned.ekf
    header = [
        "configuration",
        f"seed {args.tune_seed} (tuning)" + (f", first {args.duration:g} s" if args.duration else ""),
        *[f"seed {s}" for s in eval_seeds],
        "held-out mean",
        "NEES/3",
        "NIS/dof",
    ]
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    for r in rows:
        lines.append("| " + " | ".join([r[0], *[f"{v:.4f}" for v in r[1:-2]], f"{r[-2]:.1f}", f"{r[-1]:.2f}"]) + " |")
    mean = {r[0]: r[-3] for r in rows}
    best_thesis = min(
        mean["thesis gains A (balanced), thesis observation"],
        mean["thesis gains B (published values), thesis observation"],
    )
    notes = [
        "",
        "ATE of the corrected trajectory, m (RMSE of the SE(2)-aligned positions against the ground truth), "
        f"office-loop, whole runs; tuned on seed {args.tune_seed}, evaluated on seeds {args.eval_seeds}.",
        f"Tuned: Q = diag({e.Q[0]:.3g}, {e.Q[1]:.3g}, {e.Q[2]:.3g}), R = diag({e.R[0]:.3g}, {e.R[1]:.3g}, "
        f"{e.R[2]:.3g})" + (f", gyro variance {e.gyro_variance:.3g}" if e.gyro_variance is not None else "") + ".",
        f"Held-out ATE ratio tuned / best thesis gains: {mean['lidarmap tuned'] / best_thesis:.2f}; "
        f"tuned / default preset: {mean['lidarmap tuned'] / mean['lidarmap default preset']:.2f}.",
    ]
    text = "\n".join(lines + notes) + "\n"
    print()
    print(text)
    (out / "tuning_table.md").write_text(text, encoding="utf-8")
    with open(out / "tuning_table.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows([[r[0], *[f"{v:.6f}" for v in r[1:]]] for r in rows])
    print(f"wrote {out / 'tuning_table.md'} and {out / 'tuning_table.csv'}")


if __name__ == "__main__":
    main()
