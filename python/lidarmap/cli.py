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
:mod:`lidarmap.thesis.tuning`). A command whose module is not shipped is left out. The
handlers of ``demo``, ``replay``, ``localize`` and ``eval`` are in :mod:`lidarmap.commands`.

Every :class:`lidarmap.Error` (a bad log, configuration or argument) and every OSError on a
file (missing, a directory, unreadable) ends the command with one line on stderr,
``lidarmap CMD: error: ...``, and exit status 2; no traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from typing import List, Optional
from .commands.evaluation import cmd_eval
from .commands.mapping import cmd_demo, cmd_localize, cmd_replay
from .commands.options import _add_mapping_options, _positive_int, _size
from .commands.options import add_image_options as add_image_options  # its old home (CHANGELOG)

__all__ = ["main"]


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
