"""Offline entry points: map a virtual scenario or a recorded log with the :class:`Mapper`.

Both go through the same :class:`~lidarmap.mapper.Mapper` as live mapping: a recording's
streams are fed in chunks, exactly as a link delivers them; a scan-level log's scans go
through :meth:`Mapper.add_scan`.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Optional, Union

import numpy as np

from ..config import MapperConfig
from .mapper import Mapper
from ..io.recording import Recording

__all__ = ["MappingRun", "adapt_to_sensor", "feed_chunk", "feed_recording", "is_lidarmap_log", "replay", "run_scenario"]


@dataclass
class MappingRun:
    """What a mapping run produced: the mapper (grid, trajectories, stats), the ground
    truth (N, 4) [t, x, y, theta] where known, and facts about the input."""

    mapper: Mapper
    groundtruth: Optional[np.ndarray] = None
    info: Dict[str, Any] = field(default_factory=dict)


def is_lidarmap_log(path: Union[str, Path]) -> bool:
    """True when ``path`` starts with lidarmap's log magic (plain or gzip-compressed)."""
    from ..io.lmlog import is_lmlog

    return is_lmlog(path)


def _truth_of(rec: Recording) -> Optional[np.ndarray]:
    if len(rec.truth) == 0:
        return None
    return rec.truth.trajectory


def feed_chunk(mapper: Mapper, chunk: Recording) -> int:
    """Feed one chunk as a live source delivered it: each of the chunks its ``received``
    rows name (:meth:`Recording.chunks`) in turn, or the chunk whole when it has none.
    Live mapping and the replay of its recording both go through here, so both feed the
    mapper the same rows in the same pieces. Returns the revolutions processed."""
    if not len(chunk.received):
        return mapper.feed(chunk)
    return sum(mapper.feed(part) for part in chunk.chunks())


def feed_recording(mapper: Mapper, rec: Recording, *, chunk: float = 1.0, progress: bool = False) -> None:
    """Feed ``rec`` to ``mapper`` as a live link would: a recording of a live run in the
    chunks the link delivered (its ``received`` rows), any other in pieces of ``chunk``
    seconds of its own clock from its first time on. Then :meth:`Mapper.finish`."""
    import warnings

    parts = None
    if len(rec.received):
        try:
            parts = rec.chunks()
        except ValueError as exc:  # a salvaged log lost rows: the chunks cannot be cut again
            warnings.warn(
                f"the log's received chunks cannot be used ({exc}): fed in {chunk:g} s pieces",
                RuntimeWarning,
                stacklevel=2,
            )
    if parts is None:
        t0, t_end = rec.start_time, rec.start_time + rec.duration
        edges = t0 + np.arange(0.0, t_end - t0 + chunk, chunk)
        parts = (rec.between(a, b) for a, b in zip(edges[:-1], edges[1:]))
    bar = None
    if progress:
        from tqdm import tqdm

        bar = tqdm(
            total=float(rec.duration),
            unit="s",
            desc="mapping",
            bar_format="{l_bar}{bar}| {n:.1f}/{total:.1f} s [{elapsed}<{remaining}]",
        )
    t0 = rec.start_time
    for part in parts:
        mapper.feed(part)
        if bar is not None and len(part.lidar):
            bar.update(min(float(part.lidar.t[-1]) - t0, bar.total) - bar.n)
    mapper.finish()
    if bar is not None:
        bar.close()


def run_scenario(
    name: str, *, config: Optional[MapperConfig] = None, seed: int = 0, progress: bool = False
) -> MappingRun:
    """Simulate scenario ``name`` (see :func:`lidarmap.sim.load_scenario`) and map it."""
    from ..sim import load_scenario

    sc = load_scenario(name)
    rec = sc.run(seed=seed)
    mapper = Mapper(config, start=sc.start)
    feed_recording(mapper, rec, progress=progress)
    mapper.close_loops()
    return MappingRun(mapper, _truth_of(rec), {"scenario": sc, "recording": rec, "duration_s": rec.duration})


def adapt_to_sensor(config: MapperConfig, sensor) -> MapperConfig:
    """A copy of ``config`` with the range limits of a dataset's sensor and a growable grid
    of at least 5 cm cells, so that either preset can map a building-sized log."""
    import dataclasses

    scan = dataclasses.replace(
        config.scan,
        min_range=max(config.scan.min_range if config.preset_name != "thesis" else 0.0, sensor.min_range),
        max_range=float(sensor.max_range),
    )
    grid = dataclasses.replace(config.grid, growable=True, resolution=max(config.grid.resolution, 0.05))
    return dataclasses.replace(config, scan=scan, grid=grid)


def _mapper(start, cfg: MapperConfig, session, config_given: bool) -> Mapper:
    """A new mapper at ``start``, or the saved session's continued (:func:`~lidarmap.mapping.session.load_session`)."""
    if session is None:
        return Mapper(cfg, start=start)
    from .session import load_session

    return load_session(session, cfg if config_given else None)


def replay(
    path: Union[str, Path],
    *,
    config: Optional[MapperConfig] = None,
    format: Optional[str] = None,
    adapt: bool = True,
    max_scans: Optional[int] = None,
    progress: bool = False,
    scan_period: Optional[float] = None,
    topics: Optional[Dict[str, Optional[str]]] = None,
    continue_from: Union[None, str, Path] = None,
) -> MappingRun:
    """Map a recorded log: lidarmap's own (sample streams) or any :mod:`lidarmap.io` format.

    ``adapt``: for scan-level logs, take the range limits from the log's sensor and use a
    growable grid (:func:`adapt_to_sensor`). Reference poses the log carries (e.g. the
    corrected logs' GMapping poses) come back as ``groundtruth``.

    A scan-level log's stamps are checked first (:func:`lidarmap.io.clock.scan_clock`):
    when they are zero, equal, mostly non-increasing or jump, the scans are timed from their
    order at ``scan_period`` s each (default: the median stamp interval, else 0.1 s), with one
    warning that says so; ``info["clock"]`` tells which. ``config.robot.odometry = False``
    maps scan-only (the log's odometry unused: motion from matching alone).

    A ROS 1 bag or ROS 2 bag directory (extra ``ros``) is mapped by
    :func:`lidarmap.mapping.bag_replay.replay_bag`; ``topics`` picks its topics and frames.

    ``continue_from``: a saved session (a folder with ``session.lmsession``): the log extends
    it, from the session's last pose, with the session's configuration unless ``config`` is
    given (:mod:`lidarmap.mapping.session`).
    """
    cfg = MapperConfig.preset("default") if config is None else config
    p = Path(path)
    if not p.exists():
        raise FileNotFoundError(f"{p}: no such log file")
    from ..io.rosbag import is_rosbag

    if format in (None, "rosbag") and is_rosbag(p):
        from .bag_replay import replay_bag

        if max_scans is not None:
            from ..errors import ArgumentError

            raise ArgumentError("max_scans (--max-scans) is for scan-level logs; a ROS bag is mapped whole")
        return replay_bag(p, config=cfg, progress=progress, **(topics or {}))
    if format in (None, "lidarmap") and is_lidarmap_log(p):
        return _replay_recording(p, cfg, continue_from, config is not None, progress)
    return _replay_scans(p, cfg, format, adapt, max_scans, progress, scan_period, continue_from, config is not None)


def _replay_recording(p: Path, cfg: MapperConfig, continue_from, config_given: bool, progress: bool) -> MappingRun:
    """:func:`replay` of lidarmap's own log: its sample streams fed as the live link did."""
    import time

    from ..io.lmlog import read_log as read_recording

    t0 = time.perf_counter()
    rec = read_recording(p)
    mapper = _mapper(rec.meta.get("start", (0.0, 0.0, 0.0)), cfg, continue_from, config_given)
    feed_recording(mapper, rec, progress=progress)
    mapper.close_loops()
    return MappingRun(
        mapper, _truth_of(rec), {"format": "lidarmap", "duration_s": rec.duration, "wall_s": time.perf_counter() - t0}
    )


def _replay_scans(
    p: Path, cfg: MapperConfig, format, adapt, max_scans, progress, scan_period, continue_from, config_given: bool
) -> MappingRun:
    """:func:`replay` of a scan-level log (:mod:`lidarmap.io`), its stamps checked first."""
    import time
    import warnings

    from ..io import read_log as read_scans
    from ..io.clock import scan_clock

    t0 = time.perf_counter()
    log = read_scans(p, format)
    read_s = time.perf_counter() - t0
    if adapt and (continue_from is None or config_given):
        cfg = adapt_to_sensor(cfg, log.sensor)
    n = len(log) if max_scans is None else min(len(log), int(max_scans))
    start = (0.0, 0.0, 0.0)
    if log.reference_poses is not None:
        start = tuple(log.reference_poses[0])
    elif log.odometry is not None:
        start = tuple(log.odometry[0])
    mapper = _mapper(start, cfg, continue_from, config_given)
    it = range(n)
    if progress:
        from tqdm import tqdm

        it = tqdm(it, unit="scan", desc="mapping")
    clock = scan_clock(log.times[:n], period=scan_period)
    if not clock.trusted:
        warnings.warn(
            f"{p}: scan stamps unusable ({clock.reason}): scans timed from their order, "
            f"{clock.period:g} s apart; real-time figures are nominal"
        )
    elif clock.held:
        # A few logs (Intel) hold scans stamped before their predecessor: they are mapped at
        # the previous time (no prediction), counted and reported.
        warnings.warn(f"{p}: {clock.held} scan(s) stamped before their predecessor were mapped at the previous time")
    for k in it:
        s = log[k]
        mapper.add_scan(float(clock.times[k]), s.ranges, s.angles, odometry=s.odometry)
    t_loops = time.perf_counter()
    mapper.close_loops()
    loops_s = time.perf_counter() - t_loops
    gt = None
    if log.reference_poses is not None:
        gt = np.column_stack([clock.times, log.reference_poses[:n]])
    info = {
        "format": log.format,
        "scans": n,
        "backward_times": clock.held,
        "clock": clock,
        "duration_s": float(clock.times[-1] - clock.times[0]) if n else 0.0,
        "read_s": read_s,
        "loops_s": loops_s,
        "wall_s": time.perf_counter() - t0,
        "log": log,
    }
    return MappingRun(mapper, gt, info)
