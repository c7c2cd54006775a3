"""Map a ROS bag: :func:`lidarmap.io.rosbag.read_rosbag`'s Recording fed to the Mapper in
chunks as a native recording is, with the bag's wheel odometry as velocities."""

from __future__ import annotations

import time
from typing import Optional

import numpy as np

from ..config import MapperConfig
from .mapper import Mapper

__all__ = ["feed_bag", "replay_bag"]


def feed_bag(mapper: Mapper, bag, *, chunk: float = 1.0, progress: bool = False) -> None:
    """Feed a :class:`~lidarmap.io.rosbag.BagRun` to ``mapper`` in chunks of ``chunk`` s, each
    chunk's odometry velocities first (as the encoders come with a native chunk)."""
    rec, vel = bag.recording, bag.velocities
    t_end = max([float(s.t[-1]) for s in rec.streams().values() if len(s)] or [0.0])  # times start >= 0
    edges = np.arange(0.0, t_end + chunk, chunk)
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=float(t_end),
            unit="s",
            desc="mapping",
            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]",
        )
    for a, b in zip(edges[:-1], edges[1:]):
        if mapper.config.robot.odometry:
            v = vel[(vel[:, 0] >= a) & (vel[:, 0] < b)]
            mapper.motion.take_velocities(v[:, 0], v[:, 1], v[:, 2])
        mapper.feed(rec.between(a, b))
        if bar is not None:
            bar.update(min(b, t_end) - bar.n)
    mapper.finish()
    if bar is not None:
        bar.close()


def replay_bag(path, *, config: Optional[MapperConfig] = None, progress: bool = False, **topics):
    """Map a ROS 1 / ROS 2 bag; ``topics``: read_rosbag's scan_topic, odom_topic, imu_topic,
    groundtruth_topic, base_frame, odom_frame. Returns a MappingRun (ground truth from the
    bag's ground-truth topic, if any)."""
    from ..io.rosbag import read_rosbag
    from .pipeline import MappingRun, _truth_of

    t0 = time.perf_counter()
    bag = read_rosbag(path, **{k: v for k, v in topics.items() if v is not None})
    read_s = time.perf_counter() - t0
    mapper = Mapper(config or MapperConfig.preset("default"), start=bag.recording.meta["start"])
    feed_bag(mapper, bag, progress=progress)
    mapper.close_loops()
    rec = bag.recording
    return MappingRun(
        mapper,
        _truth_of(rec),
        {
            "format": "rosbag",
            "duration_s": rec.duration,
            "read_s": read_s,
            "wall_s": time.perf_counter() - t0,
            "bag": bag.info,
            "recording": rec,
        },
    )
