"""`lidarmap tune` on one core against a process pool: the same search, timed in the same run.

    python bench/bench_tune_jobs.py [--scenario office-loop] [--seeds 0,1] [--duration S]
                                    [--max-evals N] [--jobs N]

Tunes Q and R on the scenario's seeds (one tuning run each) with ``jobs=1`` and then with
``jobs=N`` (default: every core), the same evaluation limit and no time budget, and prints
both wall times, their ratio and whether the two searches took the same steps (every
evaluation's values and ATEs equal). The pool maps the runs of an evaluation in parallel,
and the first simplex's vertices all at once: with one run per core the ratio approaches
the number of cores on a quiet machine; with a single run only the first simplex is
parallel. The machine's load average is printed with the figures.
"""

from __future__ import annotations

import argparse
import os
import time

from lidarmap.thesis.evaluator import default_jobs
from lidarmap.tuning import runs_from_scenario, tune


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="office-loop")
    ap.add_argument("--seeds", default="0,1", help="one tuning run per seed (default: %(default)s)")
    ap.add_argument("--duration", type=float, default=20.0, help="s of each run (default: %(default)s)")
    ap.add_argument("--max-evals", type=int, default=16)
    ap.add_argument("--jobs", type=int, default=default_jobs(), help="processes of the pool (default: every core)")
    args = ap.parse_args()
    seeds = [int(s) for s in args.seeds.split(",")]
    runs = runs_from_scenario(args.scenario, seeds, args.duration)
    out = {}
    for jobs in (1, args.jobs):
        load = os.getloadavg()[0]
        t0 = time.perf_counter()
        out[jobs] = (
            tune(runs, budget=1e9, max_evals=args.max_evals, progress=False, jobs=jobs),
            time.perf_counter() - t0,
            load,
        )
    (a, ta, la), (b, tb, lb) = out[1], out[args.jobs]
    same = [h.values for h in a.history] == [h.values for h in b.history] and [h.ates for h in a.history] == [
        h.ates for h in b.history
    ]
    print(f"{args.scenario}, seeds {seeds}, {args.duration:g} s each, {len(a.history)} evaluations")
    print(
        f"| jobs | wall s | load average at start |\n| --- | --- | --- |\n| 1 | {ta:.1f} | {la:.1f} |\n"
        f"| {args.jobs} | {tb:.1f} | {lb:.1f} |"
    )
    print(
        f"speed-up {ta / tb:.2f}x; same steps and result: {'yes' if same else 'NO'}; "
        f"best ATE {a.best.ate:.4f} m / {b.best.ate:.4f} m"
    )
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
