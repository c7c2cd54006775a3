"""A run as a ROS 2 bag (``lidarmap export-bag``): for rviz2, Foxglove and ``ros2 bag play``.

Written with the ``rosbags`` package (extra ``ros``), ROS 2 Humble message definitions,
storage sqlite3 (the default) or mcap. Topics, frames ``map``, ``odom``, ``base_link`` and
``laser``; stamps are the run's seconds:

==========================  ===========================  ========================================
topic                       type                         what
==========================  ===========================  ========================================
/scan                       sensor_msgs/LaserScan        one per LiDAR revolution, beams in time
                                                         order (no return: +inf)
/lidarmap/scan_samples      std_msgs/Float64MultiArray   each /scan's samples in float64: rows t s,
                                                         angle rad, range m, quality (lossless)
/odom                       nav_msgs/Odometry            wheel odometry at each encoder reading:
                                                         twist = the velocity since the previous
/tf                         tf2_msgs/TFMessage           odom -> base_link, with each /odom
/tf_static                  tf2_msgs/TFMessage           base_link -> laser (the LiDAR's mount)
/imu                        sensor_msgs/Imu              gyro yaw rate and yaw
/ground_truth               nav_msgs/Odometry            the true pose, when known (simulation)
/lidarmap/pose              geometry_msgs/PoseStamped    each corrected pose (EKF), in map
/lidarmap/path              nav_msgs/Path                the corrected trajectory, at the end
/lidarmap/path_optimized    nav_msgs/Path                the loop-closed trajectory, if any
/map                        nav_msgs/OccupancyGrid       the map at the end (0-100, -1 unknown)
==========================  ===========================  ========================================

LaserScan holds float32 ranges and a uniform float32 angle and time increment: 0.1 um and
0.1 urad off the recording's float64 samples. That is enough to tip one of the mapper's
discrete choices some seconds into a long run (the office run's mappings part 10 s in and end
13 cm apart), so lidarmap also writes the samples themselves
(``/lidarmap/scan_samples``); :func:`lidarmap.io.rosbag.read_rosbag` takes them when they
match the scans, and ``lidarmap replay BAG`` then maps the bag as the native recording.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import ArgumentError
from .recording import Recording
from .rosbag import rosbags

__all__ = ["export_bag"]


class _Msgs:
    """Message constructors of one typestore, with the headers and stamps lidarmap uses."""

    def __init__(self, typestore):
        self.ts = typestore
        self.T = {
            name.split("/")[-1]: cls
            for name, cls in typestore.types.items()
            if name.split("/")[0]
            in ("std_msgs", "builtin_interfaces", "geometry_msgs", "sensor_msgs", "nav_msgs", "tf2_msgs")
        }

    def stamp(self, t: float):
        ns = int(round(t * 1e9))
        return self.T["Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)

    def header(self, t: float, frame: str):
        return self.T["Header"](stamp=self.stamp(t), frame_id=frame)

    def pose(self, x, y, th):
        T = self.T
        return T["Pose"](
            position=T["Point"](x=float(x), y=float(y), z=0.0),
            orientation=T["Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2.0), w=math.cos(th / 2.0)),
        )

    def transform(self, t, parent, child, x, y, th):
        T = self.T
        return T["TransformStamped"](
            header=self.header(t, parent),
            child_frame_id=child,
            transform=T["Transform"](
                translation=T["Vector3"](x=float(x), y=float(y), z=0.0),
                rotation=T["Quaternion"](x=0.0, y=0.0, z=math.sin(th / 2.0), w=math.cos(th / 2.0)),
            ),
        )

    def odometry(self, t, frame, child, pose, v=0.0, w=0.0):
        T = self.T
        cov = np.zeros(36)
        twist = T["Twist"](
            linear=T["Vector3"](x=float(v), y=0.0, z=0.0), angular=T["Vector3"](x=0.0, y=0.0, z=float(w))
        )
        return T["Odometry"](
            header=self.header(t, frame),
            child_frame_id=child,
            pose=T["PoseWithCovariance"](pose=self.pose(*pose), covariance=cov),
            twist=T["TwistWithCovariance"](twist=twist, covariance=cov),
        )


def _odometry_rows(recording: Recording, robot) -> np.ndarray:
    """(M, 6) [t, x, y, theta, v, omega] at each encoder reading: the velocity since the
    previous reading (the mapper's own eqs. 10-12, 4-5) and the pose it integrates to."""
    from ..mapping.motion import MotionInput

    mi = MotionInput(robot)
    mi.take_encoders(recording.encoders)
    iv = np.array(list(mi.intervals)).reshape(-1, 4)
    if iv.shape[0] == 0:
        return np.zeros((0, 6))
    t = np.r_[iv[0, 0], iv[:, 1]]
    v, w = np.r_[0.0, iv[:, 2]], np.r_[0.0, iv[:, 3]]
    pose = np.zeros((t.size, 3))
    pose[0] = recording.meta.get("start", (0.0, 0.0, 0.0))
    for k in range(1, t.size):  # exact arcs
        x, y, th = pose[k - 1]
        dt = t[k] - t[k - 1]
        dth = w[k] * dt
        chord = v[k] * dt * (math.sin(dth / 2.0) / (dth / 2.0) if abs(dth) > 1e-12 else 1.0)
        pose[k] = (x + chord * math.cos(th + dth / 2.0), y + chord * math.sin(th + dth / 2.0), th + dth)
    pose[:, 2] = np.arctan2(np.sin(pose[:, 2]), np.cos(pose[:, 2]))
    return np.column_stack([t, pose, v, w])


def _scan_messages(m: _Msgs, recording: Recording, sensor: dict):
    """(t, LaserScan, Float64MultiArray of its samples) per revolution, as the mapper's
    RevolutionAssembler cuts them."""
    from ..mapping.assembly import RevolutionAssembler

    asm = RevolutionAssembler()
    revs = asm.take(recording.lidar)
    last = asm.finish()
    revs += [last] if last is not None else []
    for rev in revs:
        n = len(rev)
        a = np.unwrap(rev.angle)
        inc = (a[-1] - a[0]) / (n - 1) if n > 1 else 0.0
        dt = (rev.t[-1] - rev.t[0]) / (n - 1) if n > 1 else 0.0
        r = np.where(rev.range > 0, rev.range, np.inf).astype(np.float32)
        T = m.T
        samples = T["Float64MultiArray"](
            layout=T["MultiArrayLayout"](
                dim=[
                    T["MultiArrayDimension"](label="field", size=4, stride=4 * n),
                    T["MultiArrayDimension"](label="beam", size=n, stride=n),
                ],
                data_offset=0,
            ),
            data=np.concatenate([rev.t, rev.angle, rev.range, rev.quality.astype(np.float64)]),
        )
        yield (
            float(rev.t[0]),
            T["LaserScan"](
                header=m.header(float(rev.t[0]), "laser"),
                angle_min=float(a[0]),
                angle_max=float(a[0] + inc * (n - 1)),
                angle_increment=float(inc),
                time_increment=float(dt),
                scan_time=float(dt * n),
                range_min=float(sensor.get("min_range", 0.0)),
                range_max=float(sensor.get("max_range", 100.0)),
                ranges=r,
                intensities=rev.quality.astype(np.float32),
            ),
            samples,
        )


def export_bag(out, recording: Recording, *, mapper=None, config=None, storage: str = "sqlite3") -> Path:
    """Write ``recording`` (and, given the ``mapper`` that mapped it, its trajectories and
    map) as a ROS 2 bag directory ``out`` (which must not exist); see the module docstring.

    ``config``: the MapperConfig whose robot geometry turns encoder ticks into odometry
    (default: the mapper's, else the default preset). ``storage``: "sqlite3" or "mcap".
    """
    rb = rosbags()
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    from ..config import MapperConfig

    if storage not in ("sqlite3", "mcap"):
        raise ArgumentError(f"storage must be 'sqlite3' or 'mcap', got {storage!r}")
    if not isinstance(recording, Recording):
        raise ArgumentError(f"recording must be a lidarmap Recording, got {type(recording).__name__}")
    out = Path(out)
    if out.exists():
        raise ArgumentError(f"{out} exists: a bag is written to a new directory")
    cfg = config or (mapper.config if mapper is not None else MapperConfig.preset("default"))
    m = _Msgs(get_typestore(Stores.ROS2_HUMBLE))
    plugin = StoragePlugin.MCAP if storage == "mcap" else StoragePlugin.SQLITE3
    del rb
    with Writer(out, version=8, storage_plugin=plugin) as w:
        _write_inputs(w, m, recording, cfg)
        if mapper is not None:
            _write_results(w, m, mapper)
    return out


def _writer(w, m: _Msgs, topic: str, msgtype: str):
    conn = w.add_connection(topic, msgtype, typestore=m.ts)
    return lambda t, msg: w.write(conn, int(round(t * 1e9)), m.ts.serialize_cdr(msg, msgtype))


def _write_inputs(w, m: _Msgs, rec: Recording, cfg) -> None:
    params = rec.meta.get("params", {}) if isinstance(rec.meta.get("params"), dict) else {}
    sensor = params.get("lidar", {})
    mx, my, mth = sensor.get("mount", (0.0, 0.0, 0.0))
    t0 = min([float(s.t[0]) for s in rec.streams().values() if len(s)] or [0.0])
    put = _writer(w, m, "/tf_static", "tf2_msgs/msg/TFMessage")
    put(t0, m.T["TFMessage"](transforms=[m.transform(t0, "base_link", "laser", mx, my, mth)]))
    put = _writer(w, m, "/scan", "sensor_msgs/msg/LaserScan")
    put_samples = _writer(w, m, "/lidarmap/scan_samples", "std_msgs/msg/Float64MultiArray")
    for t, msg, samples in _scan_messages(m, rec, sensor):
        put(t, msg)
        put_samples(t, samples)
    odo = _odometry_rows(rec, cfg.robot)
    if len(odo):
        put, put_tf = _writer(w, m, "/odom", "nav_msgs/msg/Odometry"), _writer(w, m, "/tf", "tf2_msgs/msg/TFMessage")
        for t, x, y, th, v, om in odo:
            put(t, m.odometry(t, "odom", "base_link", (x, y, th), v, om))
            put_tf(t, m.T["TFMessage"](transforms=[m.transform(t, "odom", "base_link", x, y, th)]))
    if len(rec.gyro):
        put, T = _writer(w, m, "/imu", "sensor_msgs/msg/Imu"), m.T
        cov, unknown = np.zeros(9), np.r_[-1.0, np.zeros(8)]
        for t, rate, yaw in zip(rec.gyro.t, rec.gyro.rate, rec.gyro.yaw):
            put(
                float(t),
                T["Imu"](
                    header=m.header(float(t), "base_link"),
                    orientation=m.pose(0, 0, float(yaw)).orientation,
                    orientation_covariance=cov,
                    angular_velocity=T["Vector3"](x=0.0, y=0.0, z=float(rate)),
                    angular_velocity_covariance=cov,
                    linear_acceleration=T["Vector3"](x=0.0, y=0.0, z=0.0),
                    linear_acceleration_covariance=unknown,
                ),
            )
    if len(rec.truth):
        put = _writer(w, m, "/ground_truth", "nav_msgs/msg/Odometry")
        g = rec.truth
        for t, x, y, th, v, om in zip(g.t, g.x, g.y, g.theta, g.v, g.omega):
            put(float(t), m.odometry(float(t), "map", "base_link_truth", (x, y, th), v, om))


def _write_results(w, m: _Msgs, mapper) -> None:
    T = m.T
    corrected = mapper.corrected
    put = _writer(w, m, "/lidarmap/pose", "geometry_msgs/msg/PoseStamped")
    poses = []
    for t, x, y, th in corrected:
        msg = T["PoseStamped"](header=m.header(float(t), "map"), pose=m.pose(x, y, th))
        poses.append(msg)
        put(float(t), msg)
    t_end = float(corrected[-1, 0]) if len(corrected) else 0.0
    _writer(w, m, "/lidarmap/path", "nav_msgs/msg/Path")(t_end, T["Path"](header=m.header(t_end, "map"), poses=poses))
    opt: Optional[np.ndarray] = mapper.optimized
    if opt is not None and len(opt):
        path = [T["PoseStamped"](header=m.header(float(t), "map"), pose=m.pose(x, y, th)) for t, x, y, th in opt]
        _writer(w, m, "/lidarmap/path_optimized", "nav_msgs/msg/Path")(
            t_end, T["Path"](header=m.header(t_end, "map"), poses=path)
        )
    _writer(w, m, "/map", "nav_msgs/msg/OccupancyGrid")(t_end, occupancy_grid(m, mapper.grid, t_end))


def occupancy_grid(m: _Msgs, grid, t: float):
    """The grid as a nav_msgs/OccupancyGrid: row-major from the lower-left corner, 0-100
    (the occupancy probability in %), -1 for cells never observed."""
    log_odds = np.asarray(grid.log_odds)
    p = 1.0 - 1.0 / (1.0 + np.exp(log_odds))
    data = np.where(log_odds == 0.0, -1, np.round(100.0 * p)).astype(np.int8)
    rows, cols = data.shape
    ox, oy = grid.origin
    info = m.T["MapMetaData"](
        map_load_time=m.stamp(t), resolution=float(grid.resolution), width=cols, height=rows, origin=m.pose(ox, oy, 0.0)
    )
    return m.T["OccupancyGrid"](header=m.header(t, "map"), info=info, data=data.ravel())
