"""``lidarmap eval``: a TUM trajectory against relations or a ground truth (registered in
:mod:`lidarmap.cli`)."""

from __future__ import annotations

import json
import sys


def cmd_eval(args) -> int:
    from ..accuracy.metrics import evaluate

    if not args.relations and not args.groundtruth:
        print("eval: give --relations and/or --groundtruth", file=sys.stderr)
        return 2
    res = evaluate(
        args.trajectory,
        relations=args.relations,
        groundtruth=args.groundtruth,
        max_dt=args.t_max_diff,
        align=not args.no_align,
        rpe_delta=args.delta,
        rpe_unit=args.delta_unit,
        all_pairs=args.all_pairs,
    )
    print(json.dumps(res, indent=2, default=float))
    return 0
