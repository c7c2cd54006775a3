"""``lidarmap demo``, ``replay`` and ``localize``: map a virtual scenario or a log, or localise
in a saved map (registered in :mod:`lidarmap.cli`)."""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path
from .options import _config
from .results import _check_viewer, _finish, _show


def cmd_demo(args) -> int:
    from ..mapping.pipeline import run_scenario

    _check_viewer(args)
    t0 = time.perf_counter()
    run = run_scenario(args.scenario, config=_config(args), seed=args.seed, progress=True)
    out = Path(args.out)
    _finish(run, out, f"{args.scenario} ({run.mapper.config.preset_name} preset)", t0, args)
    _show(run, not args.no_window, args)
    return 0


def cmd_replay(args) -> int:
    import warnings

    from ..io._stream import open_regular, read_limits
    from ..io.lmlog import salvaging
    from ..mapping.pipeline import replay

    from ..io.bag_cli import topics_of
    from ..io.rosbag import is_rosbag

    if not is_rosbag(args.log):  # a ROS 2 bag is a directory
        open_regular(args.log).close()  # missing, a directory or a FIFO: one clear line, before anything blocks
    _check_viewer(args)
    # --continue: the session's own configuration, unless --config says otherwise
    config = None if args.continue_from and not args.config and not args.scan_only else _config(args)
    limits = {
        k: v
        for k, v in (
            ("max_total_bytes", args.max_log_bytes),
            ("max_line_bytes", args.max_line_bytes),
            ("max_chunk_bytes", args.max_chunk_bytes),
        )
        if v is not None
    }
    t0 = time.perf_counter()
    if args.scan_only:
        config.robot.odometry = False
    with warnings.catch_warnings(record=True) as caught, read_limits(**limits), salvaging(args.salvage):
        warnings.simplefilter("always", RuntimeWarning)
        run = replay(
            args.log,
            config=config,
            format=args.format,
            max_scans=args.max_scans,
            progress=True,
            scan_period=args.scan_period,
            topics=topics_of(args),
            continue_from=args.continue_from,
        )
    for w in caught:  # what was skipped or repaired in the log, one line each
        if issubclass(w.category, RuntimeWarning):
            print(f"lidarmap replay: warning: {w.message}", file=sys.stderr)
        else:
            warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
    clock = run.info.get("clock")
    dur = run.info.get("duration_s", 0.0)
    wall = time.perf_counter() - t0
    if clock is not None and not clock.trusted:
        print(
            f"log: {run.info.get('format')}, {run.info.get('scans')} scans mapped in {wall:.2f} s; stamps unusable "
            f"({clock.reason}): timed from the scan order, {clock.period:g} s apart, so no real-time factor"
        )
    else:
        print(
            f"log: {run.info.get('format')}, {dur:.1f} s of data mapped in {wall:.2f} s "
            f"({dur / max(wall, 1e-9):.0f}x real time)"
        )
    if run.mapper.loop_result is not None:
        lr = run.mapper.loop_result
        print(
            f"loop closure: {len(lr.closures)} closures in {lr.rounds} round(s), {run.info.get('loops_s', 0.0):.2f} s of the total"
        )
        g = lr.gates
        if g is not None:
            measured = f"from {g.references} of the log's own matches" if g.references else "as configured"
            print(
                f"loop gates ({measured}): fitness >= {g.min_fitness:.2f}, RMSE <= {100 * g.max_rmse:.1f} cm, "
                f"sigma <= {100 * g.max_position_sigma:.1f} cm and {math.degrees(g.max_heading_sigma):.2f} deg"
            )
    _finish(run, Path(args.out), Path(args.log).name, t0, args)
    _show(run, not args.no_window, args)
    return 0


def cmd_localize(args) -> int:
    """``lidarmap localize``: localisation only in a saved map, from a log or the robot."""
    from ..accuracy.metrics import write_tum
    from ..mapping.localize import Localizer
    from ..mapping.pipeline import feed_recording

    if (args.log is None) == (args.connect is None):
        raise ValueError("give a log or --connect HOST:PORT (one of them)")
    start = None if args.start is None else tuple(args.start)
    loc = Localizer(args.map, start=start)
    t0 = time.perf_counter()
    if args.connect is not None:
        from ..link.client import RobotLink, parse_address
        from ..link.live import map_live

        host, port = parse_address(args.connect)
        summary = map_live(RobotLink(host, port), loc, duration=args.duration)
        seconds = summary["seconds"]
    else:
        from ..io.lmlog import read_log

        rec = read_log(args.log)
        feed_recording(loc, rec)
        seconds = rec.duration
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    write_tum(out / "trajectory_localized.tum", loc.corrected)
    print(
        f"localize: {'located' if loc.located else 'NOT located'} in {args.map} after {loc.global_searches} "
        f"global search(es); {len(loc.corrected)} poses, {seconds:.1f} s of data in {wall:.2f} s; "
        f"wrote trajectory_localized.tum in {out}"
    )
    return 0 if loc.located else 1
