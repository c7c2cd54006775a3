"""ROS 1 and ROS 2 bags without ROS: LaserScan, wheel odometry and IMU into a Recording.

Read with the ``rosbags`` package (the optional extra ``ros``: ``pip install 'lidarmap[ros]'``),
which reads ROS 1 ``.bag`` files and ROS 2 bag directories (sqlite3 and mcap) alike.

* ``sensor_msgs/LaserScan``: beam i at angle_min + i angle_increment (either sign) and time
  stamp + i time_increment; NaN, inf and ranges outside [range_min, range_max] are
  no-returns (range 0). Each beam becomes one LiDAR sample of the Recording.
* Wheel odometry: a ``nav_msgs/Odometry`` topic (its twist, the velocity since the previous
  message; from pose differences when every twist is zero), else the ``/tf`` transforms
  odom -> base. It drives the prediction as the encoders do
  (:meth:`lidarmap.mapping.motion.MotionInput.take_velocities`).
* ``sensor_msgs/Imu``: the yaw rate (angular_velocity about the base's z axis) and the yaw
  (the orientation, or the integrated rate when the orientation is unknown).
* ``/lidarmap/scan_samples`` (``lidarmap export-bag``'s float64 copy of each scan's samples)
  is taken instead of the scan topic's float32 beams when it matches them beam for beam
  (``lossless=False`` reads the LaserScans alone).
* The laser's mounting on the base from ``/tf_static``: its rotation turns the beam angles
  (an upside-down laser mirrors them); an offset re-expresses each return about the base's
  origin (returns closer to the laser than twice the offset, on the robot itself, are dropped).
* A ground truth (``nav_msgs/Odometry`` or ``geometry_msgs/PoseStamped``) when one is named
  or a topic ``/ground_truth`` exists.

A topic of each kind is found automatically when the bag has one of that message type;
with several, the ``*_topic`` arguments (``--scan-topic`` and friends) choose. Times are
seconds from the whole second before the first message (``meta["time_origin_ns"]``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Dict, Optional

import numpy as np

from ..errors import ArgumentError, LogFormatError, MissingExtraError
from .recording import GroundTruth, GyroReadings, LidarSamples, Recording

__all__ = ["BagRun", "INSTALL_HINT", "is_rosbag", "read_rosbag"]

INSTALL_HINT = "reading or writing ROS bags needs the rosbags package: pip install 'lidarmap[ros]'"
SCAN, ODOM, IMU, POSE, TF = (
    "sensor_msgs/msg/LaserScan",
    "nav_msgs/msg/Odometry",
    "sensor_msgs/msg/Imu",
    "geometry_msgs/msg/PoseStamped",
    "tf2_msgs/msg/TFMessage",
)
_MAGIC = (b"#ROSBAG V2.0", b"\x89MCAP", b"SQLite format 3\x00")


def rosbags():
    """The ``rosbags`` modules (highlevel, typesys), or MissingExtraError with the install hint."""
    try:
        import rosbags.highlevel
        import rosbags.typesys
    except ImportError:
        raise MissingExtraError(INSTALL_HINT) from None
    return rosbags


def is_rosbag(path) -> bool:
    """True for a ROS 1 bag file, a ROS 2 bag directory (metadata.yaml, .db3 or .mcap files)
    or a ``.db3`` / ``.mcap`` file of one; found from the content, not the name alone."""
    p = Path(path)
    if p.is_dir():
        return (p / "metadata.yaml").is_file() or any(p.glob("*.db3")) or any(p.glob("*.mcap"))
    try:
        with open(p, "rb") as f:
            head = f.read(16)
    except OSError:
        return False
    return any(head.startswith(m) for m in _MAGIC) and (
        p.suffix in (".bag", ".db3", ".mcap") or head.startswith(_MAGIC[0])
    )


@dataclass
class BagRun:
    """A bag read for mapping: the Recording (lidar, gyro, truth), the wheel odometry as
    poses (M, 4) [t s, x m, y m, theta rad] and velocities (M, 3) [t s, v m/s, omega rad/s],
    each velocity the motion since the previous row, and what was read (``info``)."""

    recording: Recording
    odometry: np.ndarray
    velocities: np.ndarray
    info: Dict[str, Any] = field(default_factory=dict)


def _stamp_ns(header) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


def _yaw(q) -> float:
    return math.atan2(2.0 * (q.w * q.z + q.x * q.y), q.w * q.w + q.x * q.x - q.y * q.y - q.z * q.z)


def _rotation(q) -> np.ndarray:
    w, x, y, z = q.w, q.x, q.y, q.z
    n = w * w + x * x + y * y + z * z
    if n == 0.0:
        return np.eye(3)
    s = 2.0 / n
    return np.array(
        [
            [1 - s * (y * y + z * z), s * (x * y - z * w), s * (x * z + y * w)],
            [s * (x * y + z * w), 1 - s * (x * x + z * z), s * (y * z - x * w)],
            [s * (x * z - y * w), s * (y * z + x * w), 1 - s * (x * x + y * y)],
        ]
    )


def _choose(reader, msgtypes, given: Optional[str], what: str, option: str, exclude=()) -> Optional[str]:
    """The topic of one of ``msgtypes``: the given one (checked), else the only one, else None."""
    topics = sorted({c.topic for c in reader.connections if c.msgtype in msgtypes} - set(exclude))
    if given is not None:
        present = {c.topic: c.msgtype for c in reader.connections}
        if given not in present:
            raise ArgumentError(
                f"{option} {given}: the bag has no such topic (its {what} topics: {', '.join(topics) or 'none'})"
            )
        if present[given] not in msgtypes:
            raise ArgumentError(f"{option} {given}: a {present[given]} topic, expected {' or '.join(msgtypes)}")
        return given
    if len(topics) > 1:
        raise ArgumentError(f"the bag has {len(topics)} {what} topics ({', '.join(topics)}): choose one with {option}")
    return topics[0] if topics else None


def _messages(reader, topic):
    conns = [c for c in reader.connections if c.topic == topic]
    for conn, _, raw in reader.messages(connections=conns):
        yield reader.deserialize(raw, conn.msgtype)


def _static_tree(reader) -> Dict[str, tuple]:
    """{child frame: (parent frame, 4x4)} of every /tf_static transform."""
    tree = {}
    for c in reader.connections:
        if c.topic == "/tf_static" and c.msgtype == TF:
            for msg in _messages(reader, c.topic):
                for tr in msg.transforms:
                    T = np.eye(4)
                    T[:3, :3] = _rotation(tr.transform.rotation)
                    v = tr.transform.translation
                    T[:3, 3] = (v.x, v.y, v.z)
                    tree[tr.child_frame_id.lstrip("/")] = (tr.header.frame_id.lstrip("/"), T)
            break
    return tree


def _mount(tree, frame: str, base: Optional[str]) -> tuple:
    """(base frame, 4x4 pose of ``frame`` in it): the chain of static transforms up to
    ``base``, or to the chain's root when no base is named."""
    T, f = np.eye(4), frame.lstrip("/")
    while f in tree and f != base:
        parent, P = tree[f]
        T, f = P @ T, parent
    if base is not None and f != base:
        return base, np.eye(4)  # no static chain to the base: the laser is taken at the base
    return f, T


def _scans(reader, topic, base, tree, info) -> tuple:
    """LaserScan messages -> sample arrays (t ns offset-free float s later, angle, range, quality)."""
    ts, angles, ranges, quality = [], [], [], []
    mount = None
    for msg in _messages(reader, topic):
        n = len(msg.ranges)
        if n == 0:
            continue
        if mount is None:
            base, mount = _mount(tree, msg.header.frame_id or "laser", base)
        i = np.arange(n, dtype=np.float64)
        a = float(msg.angle_min) + i * float(msg.angle_increment)
        r = np.asarray(msg.ranges, dtype=np.float64)
        with np.errstate(invalid="ignore"):
            ok = np.isfinite(r) & (r >= float(msg.range_min)) & (r <= float(msg.range_max)) & (r > 0)
        q = np.full(n, 255.0)
        if len(msg.intensities) == n:
            q = np.clip(np.round(np.nan_to_num(np.asarray(msg.intensities, dtype=np.float64))), 1, 255)
        ts.append((_stamp_ns(msg.header), i * float(msg.time_increment)))
        angles.append(a)
        ranges.append(np.where(ok, r, 0.0))
        quality.append(np.where(ok, q, 0).astype(np.uint8))
    if not ts:
        raise LogFormatError(info["bag"], None, f"topic {topic} has no scans with ranges")
    info["first_scan_ns"] = ts[0][0]
    exact = _lossless(reader, topic, ts) if info["lossless"] else None
    info["lossless"] = exact is not None
    if exact is not None:
        ts, angles, ranges, quality = exact
    a, r = np.concatenate(angles), np.concatenate(ranges)
    a, r = _apply_mount(a, r, mount)
    info["base_frame"], info["mount"] = (
        base,
        [float(mount[0, 3]), float(mount[1, 3]), math.atan2(mount[1, 0], mount[0, 0])],
    )
    return ts, a, r, np.concatenate(quality), base


SAMPLES = "/lidarmap/scan_samples"


def _lossless(reader, topic, ts):
    """lidarmap's float64 samples of the scans, when the bag has one per scan of the same
    length (then the scans are lidarmap's own, from ``/scan``), else None."""
    if topic != "/scan" or not any(c.topic == SAMPLES for c in reader.connections):
        return None
    rows = [np.asarray(msg.data, dtype=np.float64) for msg in _messages(reader, SAMPLES)]
    if len(rows) != len(ts) or any(d.size != 4 * off.size for d, (_, off) in zip(rows, ts)):
        return None
    parts = [d.reshape(4, -1) for d in rows]
    absolute = [(0, p[0]) for p in parts]  # stamp 0 ns + the sample's own time, s
    return absolute, [p[1] for p in parts], [p[2] for p in parts], [p[3].astype(np.uint8) for p in parts]


def _apply_mount(a: np.ndarray, r: np.ndarray, T: np.ndarray) -> tuple:
    """Beam angles and ranges in the base frame (see the module docstring)."""
    if np.allclose(T, np.eye(4), atol=0.0):
        return a, r
    c, s = np.cos(a), np.sin(a)
    dx, dy = T[0, 0] * c + T[0, 1] * s, T[1, 0] * c + T[1, 1] * s
    offset = math.hypot(T[0, 3], T[1, 3])
    if offset == 0.0:
        return np.arctan2(dy, dx), r
    px, py = T[0, 3] + r * dx, T[1, 3] + r * dy
    ok = r > 2.0 * offset
    return np.where(ok, np.arctan2(py, px), np.arctan2(dy, dx)), np.where(ok, np.hypot(px, py), 0.0)


def _odometry_topic(reader, topic) -> tuple:
    """(stamps ns, poses (M, 3), twists (M, 2)) of a nav_msgs/Odometry or PoseStamped topic."""
    ts, poses, twists = [], [], []
    for msg in _messages(reader, topic):
        pose = msg.pose.pose if hasattr(msg.pose, "pose") else msg.pose
        ts.append(_stamp_ns(msg.header))
        poses.append((pose.position.x, pose.position.y, _yaw(pose.orientation)))
        tw = getattr(msg, "twist", None)
        twists.append((tw.twist.linear.x, tw.twist.angular.z) if tw is not None else (0.0, 0.0))
    return np.array(ts, dtype=np.int64), np.array(poses).reshape(-1, 3), np.array(twists).reshape(-1, 2)


def _tf_odometry(reader, base: str, odom_frame: Optional[str]) -> tuple:
    """(stamps ns, poses (M, 3), zero twists) of the /tf transforms odom_frame -> base."""
    ts, poses = [], []
    for c in reader.connections:
        if c.topic != "/tf" or c.msgtype != TF:
            continue
        for msg in _messages(reader, c.topic):
            for tr in msg.transforms:
                parent = tr.header.frame_id.lstrip("/")
                if tr.child_frame_id.lstrip("/") != base or (odom_frame is not None and parent != odom_frame):
                    continue
                ts.append(_stamp_ns(tr.header))
                v = tr.transform.translation
                poses.append((v.x, v.y, _yaw(tr.transform.rotation)))
    order = np.argsort(np.array(ts, dtype=np.int64), kind="stable")
    return np.array(ts, dtype=np.int64)[order], np.array(poses).reshape(-1, 3)[order], np.zeros((len(ts), 2))


def _velocities(t: np.ndarray, poses: np.ndarray, twists: np.ndarray) -> np.ndarray:
    """(M, 2) velocity since the previous row: the twists, or from the pose differences
    (arc length over time, heading change over time) when every twist is zero."""
    if np.any(twists != 0.0) or len(t) < 2:
        return twists
    from ..core._poses import between

    d = between(poses[:-1], poses[1:])
    dt = np.diff(t)
    half = d[:, 2] / 2.0
    arc = np.hypot(d[:, 0], d[:, 1]) * np.where(np.abs(half) > 1e-9, half / np.sin(np.where(half == 0, 1, half)), 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        v = np.where(dt > 0, np.copysign(arc, d[:, 0]) / dt, 0.0)
        w = np.where(dt > 0, d[:, 2] / dt, 0.0)
    return np.vstack([[0.0, 0.0], np.column_stack([v, w])])


def _imu(reader, topic, base, tree) -> tuple:
    """(stamps ns, yaw rate about the base's z rad/s, yaw rad or NaN when unknown)."""
    ts, rates, yaws = [], [], []
    R, level = None, False
    for msg in _messages(reader, topic):
        if R is None:
            R = _mount(tree, msg.header.frame_id or base, base)[1][:3, :3]
            level = bool(np.allclose(R, np.eye(3)))  # the IMU's orientation is the base's
        w = msg.angular_velocity
        ts.append(_stamp_ns(msg.header))
        rates.append(R[2, 0] * w.x + R[2, 1] * w.y + R[2, 2] * w.z)
        known = level and msg.orientation_covariance[0] != -1.0
        q = msg.orientation
        yaws.append(_yaw(q) if known and (q.w, q.x, q.y, q.z) != (0.0, 0.0, 0.0, 0.0) else math.nan)
    return np.array(ts, dtype=np.int64), np.array(rates), np.array(yaws)


def read_rosbag(
    path,
    *,
    scan_topic: Optional[str] = None,
    odom_topic: Optional[str] = None,
    imu_topic: Optional[str] = None,
    groundtruth_topic: Optional[str] = None,
    base_frame: Optional[str] = None,
    odom_frame: Optional[str] = None,
    lossless: bool = True,
) -> BagRun:
    """Read a ROS 1 bag (file) or ROS 2 bag (directory, sqlite3 or mcap) for mapping.

    Parameters
    ----------
    scan_topic, odom_topic, imu_topic, groundtruth_topic : the topics (default: the only
        one of its message type; the ground truth: ``/ground_truth`` if present). An
        odom_topic of ``/tf`` takes the odometry from the transforms odom -> base.
    base_frame, odom_frame : the robot's frame (default: the root of the laser's static
        transforms, else ``base_link``) and the odometry's (default: any parent of it).
    lossless : take ``/lidarmap/scan_samples`` (lidarmap's own bags) over the float32
        LaserScans when they match; ``info["lossless"]`` tells whether they were.

    Raises MissingExtraError without the ``rosbags`` package, LogFormatError for a bag
    without scans, ArgumentError for a topic that is missing or ambiguous.
    """
    rb = rosbags()
    from rosbags.typesys import Stores, get_typestore

    p = Path(path)
    if p.is_file() and p.suffix in (".db3", ".mcap") and (p.parent / "metadata.yaml").is_file():
        p = p.parent
    info: Dict[str, Any] = {"bag": str(path), "lossless": bool(lossless)}
    try:
        reader = rb.highlevel.AnyReader([p], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except Exception as exc:  # rosbags' own errors: not a bag, a damaged one
        raise LogFormatError(str(path), None, f"not a readable ROS bag: {exc}") from None
    try:
        return _read(reader, info, scan_topic, odom_topic, imu_topic, groundtruth_topic, base_frame, odom_frame)
    finally:
        reader.close()


def _read(reader, info, scan_topic, odom_topic, imu_topic, gt_topic, base, odom_frame) -> BagRun:
    gt_default = "/ground_truth" if any(c.topic == "/ground_truth" for c in reader.connections) else None
    gt = (
        _choose(reader, (ODOM, POSE), gt_topic or gt_default, "ground truth", "--groundtruth-topic")
        if (gt_topic or gt_default)
        else None
    )
    scan = _choose(reader, (SCAN,), scan_topic, "sensor_msgs/LaserScan", "--scan-topic")
    if scan is None:
        raise LogFormatError(info["bag"], None, "the bag has no sensor_msgs/LaserScan topic")
    odom = (
        None
        if odom_topic == "/tf"
        else _choose(
            reader, (ODOM,), odom_topic, "nav_msgs/Odometry", "--odom-topic", exclude=() if gt is None else (gt,)
        )
    )
    imu = _choose(reader, (IMU,), imu_topic, "sensor_msgs/Imu", "--imu-topic")
    tree = _static_tree(reader)
    scan_ts, angle, rng, quality, base = _scans(reader, scan, base, tree, info)
    base = base or "base_link"
    if odom is not None:
        o_t, o_pose, o_tw = _odometry_topic(reader, odom)
    else:
        o_t, o_pose, o_tw = _tf_odometry(reader, base, odom_frame)
        odom = "/tf" if len(o_t) else None
    g = _imu(reader, imu, base, tree) if imu is not None else None
    truth = _odometry_topic(reader, gt) if gt is not None else None
    firsts = [info.pop("first_scan_ns")] + [a[0] for a in (o_t, g[0] if g else (), truth[0] if truth else ()) if len(a)]
    origin = (min(firsts) // 1_000_000_000) * 1_000_000_000
    sec = lambda ns: (np.asarray(ns, dtype=np.int64) - origin) / 1e9  # noqa: E731
    t = np.concatenate([sec(s) + off for s, off in scan_ts])
    lidar = LidarSamples(t=t, angle=np.mod(angle, 2.0 * math.pi), range=rng, quality=quality)
    gyro = GyroReadings.empty()
    if g is not None and len(g[0]):
        gt_s, rate, yaw = sec(g[0]), g[1], g[2]
        if np.isnan(yaw).any():  # no orientation: the integrated rate
            yaw = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(gt_s))])
        gyro = GyroReadings(t=gt_s, rate=rate, yaw=np.mod(yaw, 2.0 * math.pi))
    truth_stream = GroundTruth.empty()
    if truth is not None and len(truth[0]):
        tt, tp, tw = truth
        z = np.zeros(len(tt))
        truth_stream = GroundTruth(
            t=sec(tt), x=tp[:, 0], y=tp[:, 1], theta=tp[:, 2], v=tw[:, 0], omega=tw[:, 1], wheel_left=z, wheel_right=z
        )
    o_s = sec(o_t)
    start = o_pose[0] if len(o_t) else (truth[1][0] if truth is not None and len(truth[0]) else np.zeros(3))
    info.update(
        {
            "topics": {"scan": scan, "odometry": odom, "imu": imu, "groundtruth": gt},
            "scans": len(scan_ts),
            "time_origin_ns": int(origin),
        }
    )
    meta = {"source": "rosbag", "bag": info["bag"], "start": [float(v) for v in start], **info}
    rec = Recording(lidar=lidar, gyro=gyro, truth=truth_stream, meta=meta)
    vel = _velocities(o_s, o_pose, o_tw)
    return BagRun(rec, np.column_stack([o_s, o_pose]).reshape(-1, 4), np.column_stack([o_s, vel]).reshape(-1, 3), info)
