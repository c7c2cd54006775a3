"""ROS bags in and out: the virtual robot's runs written as ROS 2 bags (sqlite3, mcap) and
ROS 1 bags with ``rosbags`` itself, read back and mapped; hand-made bags for the LaserScan
conventions, /tf odometry and the laser's mount; the install hint without the extra."""

from __future__ import annotations

import math
import sys

import numpy as np
import pytest

pytest.importorskip("rosbags", reason="rosbags is in the test extra: pip install -e .[test]")

from rosbags.rosbag2 import Writer  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402

from lidarmap.cli import main  # noqa: E402
from lidarmap.errors import ArgumentError, MissingExtraError  # noqa: E402
from lidarmap.io.export_bag import _Msgs, export_bag  # noqa: E402
from lidarmap.io.lmlog import write_log  # noqa: E402
from lidarmap.io.rosbag import is_rosbag, read_rosbag  # noqa: E402
from lidarmap.mapping.mapper import Mapper  # noqa: E402
from lidarmap.mapping.pipeline import feed_recording, replay  # noqa: E402
from lidarmap.sim import load_scenario  # noqa: E402

TS = get_typestore(Stores.ROS2_HUMBLE)


def _run(name, seed=0):
    sc = load_scenario(name)
    rec = sc.run(seed=seed)
    m = Mapper(None, start=sc.start)
    feed_recording(m, rec)
    m.close_loops()
    return rec, m


@pytest.fixture(scope="module")
def thesis_a(tmp_path_factory):
    d = tmp_path_factory.mktemp("bags")
    rec, m = _run("thesis-a")
    write_log(d / "run.lmlog", rec)
    export_bag(d / "ros2", rec, mapper=m)
    export_bag(d / "ros2_mcap", rec, storage="mcap")
    return d, rec, m


def test_office_run_replays_from_a_ros2_bag_as_from_the_native_recording(tmp_path):
    """The target: the virtual office run, its native recording and its ROS 2 bag, <= 1 mm apart."""
    rec, _ = _run("office-loop")
    write_log(tmp_path / "office.lmlog", rec)
    export_bag(tmp_path / "office_bag", rec, storage="mcap")
    native = replay(tmp_path / "office.lmlog").mapper
    bag = replay(tmp_path / "office_bag").mapper
    assert len(native.corrected) == len(bag.corrected) > 900
    np.testing.assert_allclose(bag.corrected[:, 0], native.corrected[:, 0], atol=1e-6)
    assert np.hypot(*(bag.corrected[:, 1:3] - native.corrected[:, 1:3]).T).max() <= 1e-3
    assert np.hypot(*(bag.optimized[:, 1:3] - native.optimized[:, 1:3]).T).max() <= 1e-3


@pytest.mark.parametrize("bag", ["ros2", "ros2_mcap"])
def test_bag_reads_back_the_recordings_inputs(thesis_a, bag):
    d, rec, _ = thesis_a
    assert is_rosbag(d / bag) and not is_rosbag(d / "run.lmlog")
    b = read_rosbag(d / bag)
    assert b.info["lossless"]  # lidarmap's float64 samples
    for name in ("t", "angle", "range", "quality"):
        np.testing.assert_array_equal(getattr(b.recording.lidar, name), getattr(rec.lidar, name))
    b = read_rosbag(d / bag, lossless=False)  # the LaserScans alone: float32
    assert not b.info["lossless"]
    got = b.recording
    assert b.info["topics"] == {"scan": "/scan", "odometry": "/odom", "imu": "/imu", "groundtruth": "/ground_truth"}
    np.testing.assert_allclose(got.lidar.t, rec.lidar.t, atol=1e-8)
    np.testing.assert_allclose(got.lidar.angle, rec.lidar.angle, atol=2e-6)
    np.testing.assert_allclose(got.lidar.range, rec.lidar.range, rtol=1e-6)  # float32 ranges
    np.testing.assert_array_equal(got.lidar.range == 0, rec.lidar.range == 0)
    np.testing.assert_allclose(got.gyro.rate, rec.gyro.rate, atol=1e-12)
    np.testing.assert_allclose(got.truth.x, rec.truth.x, atol=1e-12)
    assert got.meta["start"] == pytest.approx(list(rec.meta["start"]))


def test_laserscans_alone_map_as_the_native_recording_to_a_micrometre(thesis_a):
    """Without the float64 samples (any other tool's bag): float32 beams, the same map to 1 um here."""
    from lidarmap.mapping.bag_replay import feed_bag

    d, rec, m = thesis_a
    b = read_rosbag(d / "ros2", lossless=False)
    m2 = Mapper(None, start=b.recording.meta["start"])
    feed_bag(m2, b)
    m2.close_loops()
    assert np.hypot(*(m2.corrected[:, 1:3] - m.corrected[:, 1:3]).T).max() < 1e-6


def test_replay_of_the_bag_equals_the_native_replay(thesis_a, tmp_path, capsys):
    d, _, _ = thesis_a
    native = replay(d / "run.lmlog").mapper.corrected
    assert main(["replay", str(d / "ros2"), "--out", str(tmp_path / "r"), "--no-window"]) == 0
    from lidarmap.accuracy.metrics import read_tum

    got = read_tum(tmp_path / "r" / "trajectory_corrected.tum")
    assert got.shape == native.shape
    assert np.abs(got[:, 1:3] - native[:, 1:3]).max() < 1e-5  # the TUM file's 6 decimals
    assert "ATE corrected" in capsys.readouterr().out  # the bag's /ground_truth


def test_ros1_bag_replays_as_the_ros2_bag(thesis_a, tmp_path):
    """The ROS 2 bag's messages rewritten as a ROS 1 bag (rosbags' own CDR -> ROS 1 conversion)."""
    from rosbags.highlevel import AnyReader
    from rosbags.rosbag1 import Writer as Writer1

    d, _, _ = thesis_a
    ros1 = get_typestore(Stores.ROS1_NOETIC)  # has no tf2_msgs: the bag goes without /tf (odometry from /odom)
    with AnyReader([d / "ros2"], default_typestore=TS) as r, Writer1(tmp_path / "run.bag") as w:
        kept = [c for c in r.connections if c.msgtype in ros1.types]
        conns = {c.id: w.add_connection(c.topic, c.msgtype, typestore=ros1) for c in kept}
        for c, t, raw in r.messages(connections=kept):
            w.write(conns[c.id], t, TS.cdr_to_ros1(raw, c.msgtype))
    assert is_rosbag(tmp_path / "run.bag")
    a = replay(tmp_path / "run.bag").mapper.corrected
    b = replay(d / "ros2").mapper.corrected
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_export_holds_the_results(thesis_a):
    from rosbags.highlevel import AnyReader

    d, _, m = thesis_a
    with AnyReader([d / "ros2"], default_typestore=TS) as r:
        kinds = {c.topic: c.msgtype for c in r.connections}
        assert kinds["/map"] == "nav_msgs/msg/OccupancyGrid" and kinds["/lidarmap/path"] == "nav_msgs/msg/Path"
        counts = {c.topic: c.msgcount for c in r.connections}
        assert counts["/lidarmap/pose"] == len(m.corrected) and counts["/scan"] == len(m.corrected)
        (grid,) = [
            r.deserialize(raw, c.msgtype) for c, _, raw in r.messages([c for c in r.connections if c.topic == "/map"])
        ]
        (path,) = [
            r.deserialize(raw, c.msgtype)
            for c, _, raw in r.messages([c for c in r.connections if c.topic == "/lidarmap/path"])
        ]
    rows, cols = m.grid.shape
    assert (grid.info.height, grid.info.width) == (rows, cols) and grid.info.resolution == pytest.approx(
        m.grid.resolution
    )
    p = m.grid.probability().ravel()
    data = np.asarray(grid.data)
    seen = data >= 0
    np.testing.assert_allclose(data[seen], np.round(100 * p[seen]), atol=0)
    assert (data[p > 0.65] > 65).all()
    xy = np.array([(q.pose.position.x, q.pose.position.y) for q in path.poses])
    np.testing.assert_allclose(xy, m.corrected[:, 1:3], atol=1e-12)


# ------------------------------------------------------------------ hand-made bags


def _handmade(path, *, odom_twist=True, laser_roll=0.0, two_scans=False, use_odom=True, laser_x=0.0):
    """Three scans of 4 beams, clockwise (negative increment), a NaN, an inf and one beyond
    range_max; the laser upside down when laser_roll = pi; odometry driving at 0.5 m/s."""
    m = _Msgs(TS)
    T = m.T
    with Writer(path, version=8) as w:

        def topic(name, kind):
            conn = w.add_connection(name, kind, typestore=TS)
            return lambda t, msg: w.write(conn, int(t * 1e9), TS.serialize_cdr(msg, kind))

        tr = m.transform(0.0, "base_link", "laser", laser_x, 0.0, 0.0)
        tr.transform.rotation = T["Quaternion"](x=math.sin(laser_roll / 2), y=0.0, z=0.0, w=math.cos(laser_roll / 2))
        topic("/tf_static", "tf2_msgs/msg/TFMessage")(0.0, T["TFMessage"](transforms=[tr]))
        scans = [topic("/scan", "sensor_msgs/msg/LaserScan")] + (
            [topic("/scan2", "sensor_msgs/msg/LaserScan")] if two_scans else []
        )
        put_odom = topic("/odom", "nav_msgs/msg/Odometry") if use_odom else None
        put_tf = topic("/tf", "tf2_msgs/msg/TFMessage")
        for k in range(3):
            t = 100.5 + 0.1 * k
            scan = T["LaserScan"](
                header=m.header(t, "laser"),
                angle_min=1.0,
                angle_max=1.0 - 3 * 0.5,
                angle_increment=-0.5,
                time_increment=0.01,
                scan_time=0.04,
                range_min=0.1,
                range_max=5.0,
                ranges=np.array([1.0, np.nan, np.inf, 7.0], dtype=np.float32),
                intensities=np.array([], dtype=np.float32),
            )
            for put in scans:
                put(t, scan)
            pose = (0.05 * k, 0.0, 0.0)
            if put_odom:
                put_odom(t, m.odometry(t, "odom", "base_link", pose, 0.5 if odom_twist and k else 0.0, 0.0))
            put_tf(t, T["TFMessage"](transforms=[m.transform(t, "odom", "base_link", *pose)]))
    return path


def test_laserscan_conventions(tmp_path):
    b = read_rosbag(_handmade(tmp_path / "bag"))
    lid = b.recording.lidar
    assert b.info["time_origin_ns"] == 100 * 10**9  # the whole second before the first message
    np.testing.assert_allclose(lid.t[:4], [0.5, 0.51, 0.52, 0.53])
    np.testing.assert_allclose(lid.angle[:4], np.mod([1.0, 0.5, 0.0, -0.5], 2 * math.pi))
    np.testing.assert_array_equal(lid.range[:4], [1.0, 0.0, 0.0, 0.0])  # NaN, inf, > range_max: no return
    np.testing.assert_allclose(b.velocities[1:, 1], [0.5, 0.5])  # the twist


def test_upside_down_laser_mirrors_the_angles(tmp_path):
    b = read_rosbag(_handmade(tmp_path / "bag", laser_roll=math.pi))
    np.testing.assert_allclose(b.recording.lidar.angle[:4], np.mod([-1.0, -0.5, 0.0, 0.5], 2 * math.pi), atol=1e-12)


def test_laser_ahead_of_the_base_is_re_expressed_about_the_base(tmp_path):
    """A laser 0.2 m ahead: the 1 m return at 1 rad is at (0.2 + cos 1, sin 1) from the base."""
    b = read_rosbag(_handmade(tmp_path / "bag", laser_x=0.2))
    assert b.info["mount"] == pytest.approx([0.2, 0.0, 0.0])
    lid = b.recording.lidar
    x, y = 0.2 + math.cos(1.0), math.sin(1.0)
    assert lid.range[0] == pytest.approx(math.hypot(x, y)) and lid.angle[0] == pytest.approx(math.atan2(y, x))
    np.testing.assert_array_equal(lid.range[1:4], 0.0)


@pytest.mark.parametrize("use_odom", [True, False])
def test_odometry_from_poses_when_no_twist(tmp_path, use_odom):
    """Zero twists (or /tf alone): the velocity from the pose differences, 0.05 m per 0.1 s."""
    b = read_rosbag(_handmade(tmp_path / "bag", odom_twist=False, use_odom=use_odom))
    assert b.info["topics"]["odometry"] == ("/odom" if use_odom else "/tf")
    np.testing.assert_allclose(b.velocities[1:, 1], [0.5, 0.5], rtol=1e-9)


def test_ambiguous_and_missing_topics(tmp_path):
    bag = _handmade(tmp_path / "bag", two_scans=True)
    with pytest.raises(ArgumentError, match="2 sensor_msgs/LaserScan topics .*--scan-topic"):
        read_rosbag(bag)
    assert read_rosbag(bag, scan_topic="/scan2").info["topics"]["scan"] == "/scan2"
    with pytest.raises(ArgumentError, match="--scan-topic /nope: the bag has no such topic"):
        read_rosbag(bag, scan_topic="/nope")
    with pytest.raises(ArgumentError, match="--imu-topic /odom: a nav_msgs/msg/Odometry topic"):
        read_rosbag(bag, scan_topic="/scan", imu_topic="/odom")


def test_not_a_bag_is_one_line(tmp_path, capsys):
    bad = tmp_path / "broken"
    bad.mkdir()
    (bad / "metadata.yaml").write_text("not: a bag\n")
    assert main(["replay", str(bad), "--no-window", "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert err.startswith("lidarmap replay: error: ") and "not a readable ROS bag" in err and err.count("\n") == 1


def test_without_the_extra_a_bag_gives_the_install_hint(thesis_a, monkeypatch, capsys, tmp_path):
    d, _, _ = thesis_a
    for name in [k for k in sys.modules if k == "rosbags" or k.startswith("rosbags.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rosbags", None)  # import rosbags -> ImportError
    with pytest.raises(MissingExtraError, match=r"pip install 'lidarmap\[ros\]'"):
        read_rosbag(d / "ros2")
    assert main(["replay", str(d / "ros2"), "--no-window", "--out", str(tmp_path / "o")]) == 2
    assert main(["export-bag", str(tmp_path / "new"), "--scenario", "thesis-a"]) == 2
    err = capsys.readouterr().err.splitlines()
    assert err == [
        "lidarmap replay: error: reading or writing ROS bags needs the rosbags package: pip install 'lidarmap[ros]'",
        "lidarmap export-bag: error: reading or writing ROS bags needs the rosbags package: "
        "pip install 'lidarmap[ros]'",
    ]


def test_max_scans_is_refused_for_a_bag(thesis_a, tmp_path, capsys):
    d, _, _ = thesis_a
    assert main(["replay", str(d / "ros2"), "--max-scans", "3", "--no-window", "--out", str(tmp_path / "o")]) == 2
    assert "--max-scans" in capsys.readouterr().err


def test_export_refuses_an_existing_directory(thesis_a):
    d, rec, _ = thesis_a
    with pytest.raises(ArgumentError, match="exists"):
        export_bag(d / "ros2", rec)
    with pytest.raises(ArgumentError, match="storage"):
        export_bag(d / "new", rec, storage="zip")
