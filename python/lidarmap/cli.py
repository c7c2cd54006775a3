"""The ``lidarmap`` command line.

    lidarmap demo [--scenario thesis-b] [--seed 0] [--preset default] [--config FILE] [--out DIR] [--no-window]
    lidarmap replay LOG|BAG [--format F] [--scan-topic T] [--odom-topic T] [--imu-topic T] [--preset P] [--config FILE] [--out DIR] [--max-scans N] [--no-window]
                    [--salvage] [--max-log-bytes SIZE] [--max-line-bytes SIZE] [--max-chunk-bytes SIZE]
    lidarmap localize (LOG | --connect HOST:PORT) --map DIR [--start X Y THETA] [--out DIR]
    lidarmap eval TRAJECTORY.tum [--relations FILE] [--groundtruth FILE] [--no-align] [--delta D] [--delta-unit f|m]
                  [--all-pairs] [--t-max-diff S]
    lidarmap export-bag OUT [--scenario NAME | --log FILE.lmlog] [--storage sqlite3|mcap] [--inputs-only]

Every command is registered here, in this order: ``demo``, ``replay``, ``localize``, ``eval``, ``export-bag``
(:mod:`lidarmap.io.bag_cli`), the robot
link's ``run``, ``teleop`` and ``sim-robot`` (their options from :mod:`lidarmap.link.cli`),
and the thesis's ``figures`` and ``tune`` (options from :mod:`lidarmap.thesis.figures` and
:mod:`lidarmap.thesis.tuning`). A command whose module is not shipped is left out.

Every :class:`lidarmap.Error` (a bad log, configuration or argument) and every OSError on a
file (missing, a directory, unreadable) ends the command with one line on stderr,
``lidarmap CMD: error: ...``, and exit status 2; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import json
import math
import sys
import time
from pathlib import Path
from typing import List, Optional

__all__ = ["main"]


def _config(args):
    from .config import MapperConfig

    if getattr(args, "config", None):
        return MapperConfig.from_yaml(args.config)
    return MapperConfig.preset(args.preset)


def _add_mapping_options(p: argparse.ArgumentParser, out_default: str) -> None:
    p.add_argument(
        "--preset", default="default", choices=["default", "thesis"], help="configuration preset (default: %(default)s)"
    )
    p.add_argument("--config", help="a YAML configuration file (overrides --preset; see config.yaml in any output)")
    p.add_argument("--out", default=out_default, help="output directory (default: %(default)s)")
    p.add_argument("--no-window", action="store_true", help="do not open the live matplotlib window")
    p.add_argument(
        "--viewer",
        choices=["matplotlib", "rerun"],
        default="matplotlib",
        help="matplotlib (the default) or rerun: scans, map, trajectories, loop edges and the EKF's "
        "covariance in the Rerun viewer (extra 'viewer')",
    )
    p.add_argument(
        "--save-rrd",
        metavar="FILE",
        help="with --viewer rerun: write a .rrd file (`rerun FILE` opens it) instead of spawning the viewer",
    )
    add_image_options(p)


def _figure_size(text: str):
    """argparse type of ``--size``: WxH in inches, e.g. 12x9."""
    parts = str(text).lower().split("x")
    try:
        w, h = (float(v) for v in parts)
    except ValueError:
        w = h = float("nan")
    if len(parts) != 2 or not (0 < w <= 200 and 0 < h <= 200):
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT in inches, each in (0, 200], such as 12x9, got {text!r}"
        )
    return (w, h)


def _dpi(text: str) -> int:
    if not text.strip().isdigit() or not 10 <= int(text) <= 1200:
        raise argparse.ArgumentTypeError(f"expected a whole number of dots per inch in [10, 1200], got {text!r}")
    return int(text)


def add_image_options(p: argparse.ArgumentParser) -> None:
    """``--size WxH`` (inches) and ``--dpi N`` of the PNG figures a command writes."""
    p.add_argument(
        "--size",
        type=_figure_size,
        metavar="WxH",
        help="size of map.png in inches, e.g. 12x9 (default: one map cell per pixel, at most 4000 pixels)",
    )
    p.add_argument(
        "--dpi", type=_dpi, default=120, help="resolution of the PNG figures, dots per inch (default: %(default)s)"
    )


def _write_obstacles(run, out: Path) -> Optional[float]:
    """For scenarios with reference boards: obstacles.csv (the thesis's Tables 2-3) and the MAE (mm)."""
    from .accuracy.metrics import obstacle_table
    from .accuracy.obstacles import map_obstacle_distances

    sc = run.info.get("scenario")
    if sc is None or not sc.reference_distances:
        return None
    mids = sc.world.landmark_midpoints(sc.sensor_start)
    measured = map_obstacle_distances(run.mapper.grid, sc.sensor_start, mids)
    table = obstacle_table(sc.obstacle_distances(), measured)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "obstacles.csv")
    return table.mae_mm


def _finish(run, out: Path, title: str, t0: float, args=None) -> None:
    from .accuracy.metrics import trajectory_ate

    from .mapping.session import save_session

    files = run.mapper.save(
        out, groundtruth=run.groundtruth, title=title, dpi=getattr(args, "dpi", 120), size=getattr(args, "size", None)
    )
    files["session"] = save_session(run.mapper, out)  # for --continue and localisation later
    m = run.mapper
    print(
        f"{m.stats.revolutions} revolutions/scans, {m.stats.aligned} aligned, {m.stats.rejected} rejected; "
        f"wall {time.perf_counter() - t0:.2f} s"
    )
    print("health: " + m.stats.health())
    if m.calibration is not None and m.calibration.updates:
        print("odometry calibration: " + m.calibration.summary())
    if run.groundtruth is not None and len(m.corrected) > 1:
        trajectories = [("predicted", m.predicted), ("corrected", m.corrected)]
        if m.optimized is not None and m.loop_result is not None and m.loop_result.closures:
            trajectories.append(("loop-closed", m.optimized))
        for name, traj in trajectories:
            try:
                a = trajectory_ate(traj, run.groundtruth)
                print(
                    f"ATE {name} (SE(2)-aligned RMSE): {a.translation.rmse:.4f} m, max {a.translation.max:.4f} m, "
                    f"{a.matched} poses"
                )
            except ValueError as exc:
                print(f"ATE {name}: {exc}")
        # A turn in place barely moves the centre: only the heading tells the two apart.
        print(
            f"heading RMSE predicted: {_heading_rmse(m.predicted, run.groundtruth):.1f} deg, "
            f"corrected: {_heading_rmse(m.corrected, run.groundtruth):.1f} deg"
        )
    mae = _write_obstacles(run, out)
    if mae is not None:
        print((out / "obstacles.csv").read_text().rstrip())
        print(f"obstacle distance MAE: {mae:.2f} mm")
    print(
        "wrote "
        + ", ".join(sorted(p.name for p in files.values()) + (["obstacles.csv"] if mae is not None else []))
        + f" in {out}"
    )


def _heading_rmse(trajectory, truth) -> float:
    """RMSE (deg) of a trajectory's heading against the truth interpolated at its times."""
    import numpy as np

    th = np.interp(trajectory[:, 0], truth[:, 0], np.unwrap(truth[:, 3]))
    return float(np.degrees(np.sqrt(np.mean((np.unwrap(trajectory[:, 3]) - th) ** 2))))


def _check_viewer(args) -> None:
    """The install hint before minutes of mapping, when the Rerun viewer is asked for and missing."""
    if args.viewer == "rerun" or args.save_rrd:
        from .viz.rerun import _rerun

        _rerun()


def _show(run, enabled: bool, args=None) -> None:
    if args is not None and (args.viewer == "rerun" or args.save_rrd):
        from .viz.rerun import log_run

        path = log_run(run, save=args.save_rrd, spawn=enabled)
        if path is not None:
            print(f"wrote {path} (open it with: rerun {path})")
        return
    if not enabled:
        return
    from .plots import LiveView

    view = LiveView()
    view.update(run.mapper, force=True)
    import matplotlib.pyplot as plt

    plt.ioff()
    plt.show()


def cmd_demo(args) -> int:
    from .mapping.pipeline import run_scenario

    _check_viewer(args)
    t0 = time.perf_counter()
    run = run_scenario(args.scenario, config=_config(args), seed=args.seed, progress=True)
    out = Path(args.out)
    _finish(run, out, f"{args.scenario} ({run.mapper.config.preset_name} preset)", t0, args)
    _show(run, not args.no_window, args)
    return 0


def _positive_int(text: str) -> int:
    try:
        v = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {text!r}") from None
    if v < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number >= 1, got {v}")
    return v


def _size(text: str) -> int:
    from .errors import ArgumentError
    from .io._stream import parse_size

    try:
        return parse_size(text)
    except ArgumentError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def cmd_replay(args) -> int:
    import warnings

    from .io._stream import open_regular, read_limits
    from .io.lmlog import salvaging
    from .mapping.pipeline import replay

    from .io.bag_cli import topics_of
    from .io.rosbag import is_rosbag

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
    from .accuracy.metrics import write_tum
    from .mapping.localize import Localizer
    from .mapping.pipeline import feed_recording

    if (args.log is None) == (args.connect is None):
        raise ValueError("give a log or --connect HOST:PORT (one of them)")
    start = None if args.start is None else tuple(args.start)
    loc = Localizer(args.map, start=start)
    t0 = time.perf_counter()
    if args.connect is not None:
        from .link.cli import _parse_connect
        from .link.client import RobotLink
        from .link.live import map_live

        host, port = _parse_connect(args.connect)
        summary = map_live(RobotLink(host, port), loc, duration=args.duration)
        seconds = summary["seconds"]
    else:
        from .io.lmlog import read_log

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


def cmd_eval(args) -> int:
    from .accuracy.metrics import evaluate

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


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose errors are one line, ``lidarmap CMD: error: ...`` (the usage
    stays with ``--help``); the subcommands' parsers are of this class too."""

    def error(self, message: str):  # type: ignore[override]
        text = " ".join(str(message).split())
        self.exit(2, f"{self.prog}: error: {text} (see {self.prog} --help)\n")


def build_parser() -> argparse.ArgumentParser:
    from . import __version__

    ap = _Parser(prog="lidarmap", description="Map a static environment from a low-cost 2D LiDAR robot.")
    ap.add_argument("--version", action="version", version=f"lidarmap {__version__}")
    sub = ap.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True

    p = sub.add_parser("demo", help="map a virtual scenario (no robot, no network)")
    p.add_argument(
        "--scenario",
        default="thesis-b",
        help="thesis-a, thesis-b, office-loop, cluttered-room or a scenario YAML file (default: %(default)s)",
    )
    p.add_argument("--seed", type=int, default=0, help="simulation seed (default: %(default)s)")
    _add_mapping_options(p, "out/demo")
    p.set_defaults(func=cmd_demo)

    p = sub.add_parser("replay", help="map a recorded log (lidarmap, CARMEN, BreezySLAM, X4 dataset, ROS 1/2 bag)")
    p.add_argument("log", help="the log file (gzip or not), a ROS 1 .bag or a ROS 2 bag directory")
    p.add_argument("--format", help="carmen, breezyslam, x4, lidarmap or rosbag (default: detected)")
    p.add_argument("--max-scans", type=_positive_int, help="stop after this many scans (>= 1)")
    p.add_argument(
        "--salvage",
        action="store_true",
        help="read past damaged chunks of a lidarmap log: recover every later intact chunk and report "
        "the rows lost (default: a damaged chunk in the middle of a log is an error)",
    )
    p.add_argument(
        "--max-log-bytes",
        type=_size,
        metavar="SIZE",
        help="largest size a log may decompress to, e.g. 16G (default: 8G)",
    )
    p.add_argument(
        "--max-line-bytes", type=_size, metavar="SIZE", help="longest line of a text log, e.g. 64M (default: 16M)"
    )
    p.add_argument(
        "--max-chunk-bytes", type=_size, metavar="SIZE", help="largest chunk of a lidarmap log, e.g. 1G (default: 512M)"
    )
    p.add_argument("--scan-only", action="store_true", help="ignore the log's odometry: motion from matching alone")
    p.add_argument(
        "--continue",
        dest="continue_from",
        metavar="DIR",
        help="extend the session saved in DIR (session.lmsession, written beside map.* by every "
        "command) from its last pose; loops between the old and the new part close",
    )
    p.add_argument(
        "--scan-period",
        type=float,
        metavar="S",
        help="seconds between scans, used when the log's stamps are unusable (default: from the log, else 0.1)",
    )
    _add_mapping_options(p, "out/replay")
    from .io.bag_cli import add_export_bag_command, add_topic_options

    add_topic_options(p)
    p.set_defaults(func=cmd_replay)

    p = sub.add_parser(
        "localize",
        help="localisation only in a saved map (no map update), from a log or the robot",
        description="Track the robot in the map saved in --map (its session.lmsession) from a "
        "lidarmap log or the robot's link; without --start the pose is found by a global "
        "correlative search over the whole map.",
    )
    p.add_argument("log", nargs="?", help="a lidarmap log (or --connect)")
    p.add_argument("--map", required=True, help="an output folder of lidarmap holding session.lmsession")
    p.add_argument("--connect", metavar="HOST:PORT", help="the robot's address instead of a log")
    p.add_argument("--duration", type=float, metavar="S", help="with --connect: stop after S seconds")
    p.add_argument(
        "--start",
        type=float,
        nargs=3,
        metavar=("X", "Y", "THETA"),
        help="the known start in the map (m, m, rad); default: unknown, searched globally",
    )
    p.add_argument("--out", default="out/localize", help="output directory (default: %(default)s)")
    p.set_defaults(func=cmd_localize)

    p = sub.add_parser("eval", help="evaluate a TUM trajectory (ATE/RPE, Kummerle relations)")
    p.add_argument("trajectory", help="TUM file, e.g. trajectory_corrected.tum")
    p.add_argument("--relations", help="a .relations file (Kummerle et al. 2009)")
    p.add_argument(
        "--groundtruth", help="a TUM file or a log with reference poses: ATE and RPE as evo_ape / evo_rpe give them"
    )
    p.add_argument("--no-align", action="store_true", help="ATE without evo's --align (SE(3) Umeyama, no scale)")
    p.add_argument(
        "--delta", type=float, default=1, help="RPE pair spacing, as evo_rpe's --delta (default: %(default)s)"
    )
    p.add_argument(
        "--delta-unit", choices=["f", "m"], default="f", help="RPE spacing in frames or metres (default: %(default)s)"
    )
    p.add_argument("--all-pairs", action="store_true", help="RPE over all pairs, as evo_rpe's --all_pairs")
    p.add_argument(
        "--t-max-diff",
        type=float,
        metavar="S",
        help="largest stamp difference of associated poses, s (default: 0.01 as evo's --t_max_diff; 0.001 for relations)",
    )
    p.set_defaults(func=cmd_eval)

    add_export_bag_command(sub)

    link = _shipped("lidarmap.link.cli")
    if link is not None:
        link.add_link_commands(sub)  # run, teleop, sim-robot

    figures = _shipped("lidarmap.thesis.figures")
    if figures is not None:
        p = sub.add_parser(
            "figures",
            help="reproduce the thesis's Figures 21-27 and Tables 2-3 on the virtual robot",
            description=figures._DESCRIPTION,
        )
        figures._figures_arguments(p)

    tuning = _shipped("lidarmap.thesis.tuning")
    if tuning is not None:
        tuning.add_tune_command(sub)
    return ap


def _shipped(module: str):
    """The module, or None when it (or its package) is not part of this installation."""
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as exc:
        if not exc.name or not module.startswith(exc.name):
            raise
        return None


def _one_line(exc: BaseException) -> str:
    if isinstance(exc, OSError) and exc.filename is not None and exc.strerror:
        return f"{exc.filename}: {exc.strerror}"
    text = str(exc) or type(exc).__name__
    return " ".join(text.split())  # one line, whatever the message held


def main(argv: Optional[List[str]] = None) -> int:
    from .errors import Error

    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (Error, OSError, ValueError, TypeError) as exc:
        print(f"lidarmap {args.command}: error: {_one_line(exc)}", file=sys.stderr)
        return 2
    except MemoryError:
        print(f"lidarmap {args.command}: error: out of memory", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    raise SystemExit(main())
