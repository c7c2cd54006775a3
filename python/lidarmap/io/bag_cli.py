"""The command line's ROS bag parts: ``replay``'s topic options and ``export-bag``.

lidarmap export-bag OUT [--scenario NAME | --log FILE.lmlog] [--seed N] [--preset P] [--config FILE]
                    [--storage sqlite3|mcap] [--inputs-only]
"""

from __future__ import annotations

import argparse
import time

from ..config import PRESETS

__all__ = ["add_export_bag_command", "add_topic_options", "topics_of"]


def add_topic_options(p: argparse.ArgumentParser) -> None:
    """``replay``'s options for a ROS bag (each found automatically when the bag has one)."""
    g = p.add_argument_group("ROS bags (extra 'ros')")
    g.add_argument("--scan-topic", help="sensor_msgs/LaserScan topic (default: the only one)")
    g.add_argument(
        "--odom-topic",
        help="nav_msgs/Odometry topic, or /tf for the odom -> base transforms "
        "(default: the only Odometry topic, else /tf)",
    )
    g.add_argument("--imu-topic", help="sensor_msgs/Imu topic (default: the only one)")
    g.add_argument(
        "--groundtruth-topic", help="Odometry or PoseStamped ground truth (default: /ground_truth if present)"
    )
    g.add_argument("--base-frame", help="the robot's frame (default: the root of the laser's /tf_static chain)")
    g.add_argument("--odom-frame", help="the odometry's frame in /tf (default: any parent of the base)")


def topics_of(args) -> dict:
    """The topic options given, for :func:`lidarmap.mapping.pipeline.replay`'s ``topics``."""
    keys = ("scan_topic", "odom_topic", "imu_topic", "groundtruth_topic", "base_frame", "odom_frame")
    return {k: getattr(args, k, None) for k in keys if getattr(args, k, None) is not None}


def cmd_export_bag(args) -> int:
    from ..config import MapperConfig
    from ..mapping.mapper import Mapper
    from ..mapping.pipeline import feed_recording
    from .export_bag import export_bag
    from .rosbag import rosbags

    rosbags()  # the install hint before minutes of simulation
    t0 = time.perf_counter()
    config = MapperConfig.from_yaml(args.config) if args.config else MapperConfig.preset(args.preset)
    if args.log:
        from .lmlog import read_log

        rec = read_log(args.log)
        start = rec.meta.get("start", (0.0, 0.0, 0.0))
    else:
        from ..sim import load_scenario

        sc = load_scenario(args.scenario)
        rec, start = sc.run(seed=args.seed), sc.start
    mapper = None
    if not args.inputs_only:
        mapper = Mapper(config, start=start)
        feed_recording(mapper, rec, progress=True)
        mapper.close_loops()
    out = export_bag(args.out, rec, mapper=mapper, config=config, storage=args.storage)
    print(
        f"wrote the ROS 2 bag {out} ({args.storage}) in {time.perf_counter() - t0:.1f} s: "
        + ("inputs only" if mapper is None else f"{len(mapper.corrected)} corrected poses and the map")
    )
    return 0


def add_export_bag_command(sub) -> None:
    p = sub.add_parser("export-bag", help="write a run (scans, odometry, IMU, poses, map) as a ROS 2 bag")
    p.add_argument("out", help="the bag directory to create")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--scenario", default="office-loop", help="a virtual scenario to run (default: %(default)s)")
    src.add_argument("--log", help="a lidarmap log (.lmlog) instead of a scenario")
    p.add_argument("--seed", type=int, default=0, help="simulation seed (default: %(default)s)")
    p.add_argument("--preset", default="default", choices=PRESETS, help="configuration preset")
    p.add_argument("--config", help="a YAML configuration file (overrides --preset)")
    p.add_argument(
        "--storage", default="sqlite3", choices=["sqlite3", "mcap"], help="bag storage (default: %(default)s)"
    )
    p.add_argument("--inputs-only", action="store_true", help="the sensor topics only: no mapping, no poses or map")
    p.set_defaults(func=cmd_export_bag)
