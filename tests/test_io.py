"""Readers of lidarmap.io against the real logs in shared/data and against malformed files."""

from __future__ import annotations

import gzip
import math
import subprocess
import sys
import warnings

import numpy as np
import pytest

import lidarmap
from lidarmap.io import (
    FORMATS,
    NO_RETURN,
    LaserLog,
    LogFormatError,
    detect_format,
    flaser_angles,
    read_breezyslam,
    read_carmen,
    read_log,
    read_x4,
    wheel_odometry,
)
from lidarmap._poses import between, chain, compose

from _shared_data import dataset

MIT = "mit-csail/mit-csail.clf.gz"
INTEL = "intel/intel-corrected.log.gz"
ACES = "aces/aces-corrected.log.gz"
BREEZY = "breezyslam/exp2.dat.gz"
X4_A = "ydlidar_x4/ydlidar_x4_2019-05-03-19-38-28.dat.gz"
X4_B = "ydlidar_x4/ydlidar_x4_2019-05-03-19-42-50.dat.gz"


@pytest.fixture(scope="module")
def mit():
    return read_log(dataset(MIT))


@pytest.fixture(scope="module")
def intel():
    with pytest.warns(UserWarning, match="4 scan timestamp"):
        return read_log(dataset(INTEL))


@pytest.fixture(scope="module")
def aces():
    return read_log(dataset(ACES))


def raw_lines(relative):
    with gzip.open(dataset(relative), "rt") as fh:
        return fh.read().splitlines()


# ------------------------------------------------------------------ CARMEN: real logs


def test_mit_counts_times_and_units(mit):
    assert mit.format == "carmen" and len(mit) == 1988
    assert (mit.beam_counts == 361).all() and mit.ranges_matrix.shape == (1988, 361)
    assert mit.times[0] == pytest.approx(1134864629.895182, abs=1e-6)
    assert mit.times[-1] == pytest.approx(1134865053.892206, abs=1e-6)
    assert np.all(np.diff(mit.times) > 0)
    # MIT: pose and odom triplets are the same raw odometry; no separate ODOM lines
    assert mit.reference_poses is None and mit.odometry_stream is None
    np.testing.assert_allclose(mit.odometry[0], [576.536523, 0.106594, -2.255213])
    np.testing.assert_allclose(mit.odometry[-1], [597.816512, -3.220376, -1.412351])


def test_mit_max_range_code_is_no_return(mit):
    assert mit.sensor.max_range == pytest.approx(81.91)
    R = mit.ranges_matrix
    assert np.count_nonzero(R == NO_RETURN) == 23711 == mit.metadata["no_return_readings"]
    assert R.max() < 81.91 and R.max() == pytest.approx(42.40)
    # the first line, token by token: 81.91 became 0, the rest is kept in m
    first = next(line for line in raw_lines(MIT) if line.startswith("FLASER")).split()
    raw = np.array(first[2:363], dtype=float)
    np.testing.assert_array_equal(R[0], np.where(raw == 81.91, 0.0, raw))


def test_flaser_beam_conventions():
    np.testing.assert_allclose(np.degrees(flaser_angles(361)), -90 + 0.5 * np.arange(361), atol=1e-12)
    np.testing.assert_allclose(np.degrees(flaser_angles(181)), -90 + 1.0 * np.arange(181), atol=1e-12)
    np.testing.assert_allclose(np.degrees(flaser_angles(180)), -90 + 1.0 * np.arange(180), atol=1e-12)
    np.testing.assert_allclose(np.degrees(flaser_angles(360)), -90 + 0.5 * np.arange(360), atol=1e-12)
    np.testing.assert_allclose(np.degrees(flaser_angles(180, "spread")), -90 + 180 / 179 * np.arange(180), atol=1e-12)
    with pytest.raises(ValueError, match="beam_angles"):
        flaser_angles(180, "clockwise")
    with pytest.raises(ValueError, match="whole number"):
        flaser_angles(2.5)


def _occupied_cells(log, cell=0.05):
    """Hits of every scan placed with the log's reference poses, counted as distinct cells."""
    cells = []
    for scan in log:
        ok = scan.valid & (scan.ranges < 20.0)
        x, y, th = scan.reference_pose
        a = th + scan.angles[ok]
        r = scan.ranges[ok]
        cells.append(np.floor(np.c_[x + r * np.cos(a), y + r * np.sin(a)] / cell).astype(np.int64))
    return len(np.unique(np.concatenate(cells), axis=0))


@pytest.mark.parametrize(
    "name, relative, auto_cells, spread_cells", [("intel", INTEL, 26436, 28665), ("aces", ACES, 27592, 30234)]
)
def test_even_beam_convention_gives_the_sharper_map(name, relative, auto_cells, spread_cells, request):
    """The figures quoted in lidarmap.io.carmen: -90 + i*1 deg beats spreading 180 beams over 180 deg."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # Intel's 4 backward timestamps
        spread = read_carmen(dataset(relative), beam_angles="spread")
    assert _occupied_cells(request.getfixturevalue(name)) == auto_cells
    assert _occupied_cells(spread) == spread_cells


def test_mit_beam_angles_and_relations_agree_with_icp(mit):
    """Scan matching between the scans of a relation recovers the relation's heading change:
    checks the 361-beam angles (order, start, step) and the scan times used for matching."""
    from lidarmap.evaluation import read_relations

    rel = read_relations(dataset("mit-csail/mit-csail.relations"))[:40]
    index = {round(t, 4): i for i, t in enumerate(mit.times)}
    diffs = []
    for t1, t2, x, y, yaw in rel:
        s1, s2 = mit[index[round(t1, 4)]], mit[index[round(t2, 4)]]
        guess = between(s1.odometry, s2.odometry)
        coarse = lidarmap.icp(
            s2.points(max_range=20),
            s1.points(max_range=20),
            init=guess,
            max_distance=0.3,
            method="point_to_line",
            max_iterations=60,
        )
        fine = lidarmap.icp(
            s2.points(max_range=20),
            s1.points(max_range=20),
            init=coarse.pose,
            max_distance=0.05,
            method="point_to_line",
            max_iterations=60,
        )
        if fine.fitness > 0.6:
            diffs.append(math.degrees(lidarmap.wrap_angle(fine.pose[2] - yaw)))
    diffs = np.abs(diffs)
    assert len(diffs) >= 30
    assert np.median(diffs) < 0.5 and np.percentile(diffs, 90) < 1.5


def test_intel_counts_times_and_corrected_poses(intel):
    assert len(intel) == 910 and (intel.beam_counts == 180).all()
    assert intel.odometry_stream.shape == (14541, 4)
    assert intel.metadata["corrected_log"] and intel.metadata["ignored_messages"] == {"NEFF": 910, "PARAM": 2}
    assert intel.times[0] == pytest.approx(32.9068) and intel.times[-1] == pytest.approx(2683.77)
    np.testing.assert_allclose(intel.reference_poses[0], [0.600266, -0.0320327, -0.354665])
    # the raw odometry chain starts at the last ODOM pose before the first scan
    np.testing.assert_allclose(intel.odometry[0], [0.698035, -0.0132843, -0.460915])
    np.testing.assert_allclose(np.degrees(intel.angles[0][[0, 1, -1]]), [-90, -89, 89], atol=1e-12)
    assert intel.sensor.max_range == pytest.approx(81.83)


def test_aces_counts_times(aces):
    assert len(aces) == 440 and aces.odometry_stream.shape == (7814, 4)
    assert aces.times[0] == pytest.approx(21.0199) and aces.times[-1] == pytest.approx(1339.08)
    assert aces.sensor.max_range == 50.0 and aces.metadata["no_return_readings"] == 620


@pytest.mark.parametrize("name", ["intel", "aces"])
def test_corrected_log_odometry_is_raw_not_the_reference(name, request):
    """The rebuilt odometry differs from the GMapping poses by odometry-sized steps."""
    log = request.getfixturevalue(name)
    step_odo = between(log.odometry[:-1], log.odometry[1:])
    step_ref = between(log.reference_poses[:-1], log.reference_poses[1:])
    d = between(step_ref, step_odo)
    trans, rot = np.hypot(d[:, 0], d[:, 1]), np.degrees(np.abs(d[:, 2]))
    assert np.median(trans) > 0.01 and np.median(rot) > 0.3  # not the reference itself
    assert np.median(trans) < 0.1 and np.median(rot) < 5.0  # but close to it, step by step


def test_orebro_corrected_log_has_no_raw_odometry_and_says_so():
    """Orebro's ODOM lines repeat its corrected poses; every other corrected log keeps its
    rebuilt odometry (checked above for Intel and ACES)."""
    path = dataset("radish/orebro-corrected.log.gz")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        log = read_log(path)
    said = [str(w.message) for w in caught]
    assert any("no raw odometry" in m and "219 of 236 steps stand still" in m for m in said)
    assert any("236 scan timestamp(s) do not increase" in m for m in said)  # every stamp is 0
    assert log.odometry is None and log.reference_poses.shape == (237, 3)
    assert "219 of 236" in log.metadata["odometry"]


def _corrected_log_text(raw, corrected):
    """A GMapping-style corrected log made from raw odometry (K substeps per scan) and corrected poses."""
    lines = ["# message formats defined: PARAM SYNC ODOM FLASER", "PARAM robot_frontlaser_offset 0.0 nohost 0"]
    n_scans = corrected.shape[0]
    k_sub = (raw.shape[0] - 1) // (n_scans - 1)
    t = 0.0
    anchor_raw, anchor_pose = raw[0], raw[0]  # before scan 0 the ODOM lines are raw
    for s in range(n_scans):
        idx = range(max(0, (s - 1) * k_sub + 1), s * k_sub + 1) if s else range(0, 1)
        for j in idx:
            t += 0.1
            p = compose(anchor_pose, between(anchor_raw, raw[j]))
            lines.append(f"ODOM {p[0]:.9f} {p[1]:.9f} {p[2]:.9f} 0 0 0 {t:.4f} pippo {t:.4f}")
        pose = corrected[s]
        rng = " ".join(["1.5"] * 4)
        pv = f"{pose[0]:.9f} {pose[1]:.9f} {pose[2]:.9f}"
        lines.append(f"FLASER 4 {rng} {pv} {pv} {t:.4f} pippo {t:.4f}")
        lines.append(f"ODOM {pv} 0 0 0 0 pippo 0")
        lines.append("NEFF 12.5")
        anchor_raw, anchor_pose = raw[s * k_sub], pose
    return "\n".join(lines) + "\n"


def test_corrected_log_raw_odometry_rebuilt_exactly(tmp_path):
    rng = np.random.default_rng(3)
    steps = np.column_stack([rng.uniform(0.02, 0.08, 60), np.zeros(60), rng.normal(0, 0.05, 60)])
    raw = chain([1.0, 2.0, 0.3], steps)  # 61 raw odometry poses, 3 per scan -> 21 scans
    truth = raw[::3]
    corrected = compose(
        truth, np.column_stack([rng.normal(0, 0.2, 21), rng.normal(0, 0.2, 21), rng.normal(0, 0.1, 21)])
    )
    path = tmp_path / "synthetic-corrected.log"
    path.write_text(_corrected_log_text(raw, corrected))
    log = read_carmen(path)
    assert log.metadata["corrected_log"]
    np.testing.assert_allclose(log.reference_poses, corrected, atol=1e-8)
    np.testing.assert_allclose(log.odometry[0], raw[0], atol=1e-8)
    # every scan-to-scan odometry step equals the raw one
    np.testing.assert_allclose(between(log.odometry[:-1], log.odometry[1:]), between(truth[:-1], truth[1:]), atol=1e-7)
    # read as a plain log, the odometry would be the corrected poses
    plain = read_carmen(path, corrected=False)
    np.testing.assert_allclose(plain.odometry, corrected, atol=1e-8)
    assert plain.reference_poses is None


def test_corrected_log_without_raw_odometry_reads_none(tmp_path):
    """ODOM lines that only repeat the corrected poses (Orebro's) hold no odometry: the
    rebuilt chain would stand still at every scan while the robot moves, so the reader gives
    no odometry, says so once and records why -- it never hands on a still or copied chain."""
    rng = np.random.default_rng(5)
    corrected = chain(
        [0.0, 0.0, 0.0], np.column_stack([rng.uniform(0.5, 1.5, 20), np.zeros(20), rng.normal(0, 0.3, 20)])
    )
    lines = ["PARAM robot_frontlaser_offset 0.0 nohost 0", "ODOM 0 0 0 0 0 0 0 pippo 0"]
    for k, pose in enumerate(corrected):
        pv, t = f"{pose[0]:.6f} {pose[1]:.6f} {pose[2]:.6f}", f"{0.5 * (k + 1):.1f}"
        lines += [f"FLASER 4 1.5 1.5 1.5 1.5 {pv} {pv} {t} pippo {t}", f"ODOM {pv} 0 0 0 0 pippo 0", "NEFF 60"]
    path = tmp_path / "still-corrected.log"
    path.write_text("\n".join(lines) + "\n")
    with pytest.warns(UserWarning, match=r"still-corrected\.log: no raw odometry .*20 of 20 steps stand still"):
        log = read_carmen(path)
    assert log.odometry is None and log.metadata["corrected_log"]
    assert log.metadata["odometry"].startswith("none: the ODOM lines repeat the corrected poses (20 of 20")
    np.testing.assert_allclose(log.reference_poses, corrected, atol=1e-6)
    # odometry that stands still at a few scans (6 of 20) while the corrected pose moves is kept
    steps = np.tile([0.05, 0.0, 0.01], (60, 1))
    steps[:18] = 0.0
    path.write_text(_corrected_log_text(chain([0.0, 0.0, 0.0], steps), corrected))
    log = read_carmen(path)
    assert log.odometry is not None and "odometry" not in log.metadata
    np.testing.assert_allclose(between(log.odometry[:6], log.odometry[1:7]), 0.0, atol=1e-9)


def test_robotlaser1_line(tmp_path):
    n, m = 5, 2
    ranges = "1.0 2.0 8.0 3.0 0.5"
    # laser 0.2 m ahead of the robot, robot at (1, 2, pi/2)
    line = (
        f"ROBOTLASER1 0 -1.5 3.0 0.75 8.0 0.01 0 {n} {ranges} {m} 10 20 "
        f"1.0 2.2 1.5707963 1.0 2.0 1.5707963 0.1 0 0.5 0.2 0 123.25 host 123.26"
    )
    path = tmp_path / "r.clf"
    path.write_text("# comment\nPARAM x 1 host 0\n" + line + "\n")
    log = read_log(path)
    assert log.metadata["laser_message"] == "ROBOTLASER1"
    np.testing.assert_allclose(log.angles[0], -1.5 + 0.75 * np.arange(5))
    np.testing.assert_array_equal(log.ranges[0], [1.0, 2.0, 0.0, 3.0, 0.5])  # 8.0 m = the max range
    np.testing.assert_allclose(log.odometry[0], [1.0, 2.0, 1.5707963])
    np.testing.assert_allclose(log.sensor.mount, [0.2, 0.0, 0.0], atol=1e-6)
    assert log.times[0] == 123.25
    bad = tmp_path / "bad.clf"
    bad.write_text(line.replace(f" {m} 10 20 ", f" {m} 10 ") + "\n")
    with pytest.raises(LogFormatError, match=r"bad\.clf:1: ROBOTLASER1 with 5 beams and 2 remissions needs 31"):
        read_log(bad)


# ------------------------------------------------------------------ CARMEN: malformed input

FLASER_OK = "FLASER 3 1.0 2.0 3.0 0.1 0.2 0.3 0.1 0.2 0.3 100.5 host 0.5"
ODOM_OK = "ODOM 0.1 0.2 0.3 0 0 0 100.4 host 0.4"


def write(tmp_path, name, text, compress=False):
    path = tmp_path / name
    data = text.encode()
    path.write_bytes(gzip.compress(data) if compress else data)
    return path


def test_carmen_small_file_gzip_detected_by_content(tmp_path):
    text = f"# hello\n{ODOM_OK}\n{FLASER_OK}\n{FLASER_OK.replace('100.5', '100.6')}\n"
    plain = read_log(write(tmp_path, "a.gz", text))  # misleading names both ways
    packed = read_log(write(tmp_path, "b.log", text, compress=True))
    assert len(plain) == len(packed) == 2
    np.testing.assert_array_equal(plain.ranges_matrix, packed.ranges_matrix)
    np.testing.assert_array_equal(plain.times, [100.5, 100.6])
    np.testing.assert_array_equal(plain.odometry_stream, [[100.4, 0.1, 0.2, 0.3]])


@pytest.mark.parametrize(
    "line, message",
    [
        (
            "FLASER 3 1.0 2.0 3.0 0.1 0.2 0.3 0.1 0.2 0.3 100.5 host",
            r"n=3 beams needs 14 tokens .* got 13",
        ),  # truncated
        ("FLASER 3 1.0 2.0 0.1 0.2 0.3 0.1 0.2 0.3 100.5 host 0.5", r"n=3 beams needs 14 tokens"),  # wrong beam count
        ("FLASER 4 1.0 2.0 3.0 0.1 0.2 0.3 0.1 0.2 0.3 100.5 host 0.5", r"n=4 beams needs 15 tokens"),
        ("FLASER 3 1.0 2.x 3.0 0.1 0.2 0.3 0.1 0.2 0.3 100.5 host 0.5", r"token 2 \('2\.x'\) is not a number"),
        ("FLASER 3 1.0 2.0 3.0 nan 0.2 0.3 0.1 0.2 0.3 100.5 host 0.5", r"'nan'\) is not finite"),  # a pose
        ("FLASER 3 1.0 2.0 3.0 1e308 0.2 0.3 0.1 0.2 0.3 100.5 host 0.5", r"pose value 1 .* beyond"),
        ("FLASER 3 1.0 2.0 3.0 0.1 0.2 0.3 0.1 0.2 0.3 1e308 host 0.5", r"time stamp 1e\+308 s is not a finite time"),
        ("FLASER 3 1.0 2.0 3.0 0.1 0.2 0.3 0.1 0.2 0.3 nan host 0.5", r"'nan'\) is not finite"),
        ("FLASER 3 1.0 -2.0 3.0 0.1 0.2 0.3 0.1 0.2 0.3 100.5 host 0.5", r"range 2 is negative"),
        ("FLASER three 1.0 2.0 3.0", r"beam count 'three' is not a whole number"),
        ("FLASER", r"without a beam count"),
        ("ODOM 0.1 0.2 0.3 0 0 0 100.4 host", r"ODOM needs 10 tokens"),
        ("ODOM 0.1 0.2 zero 0 0 0 100.4 host 0.4", r"ODOM: token 3 \('zero'\)"),
        ("1.0 2.0 3.0", r"not a CARMEN message"),
    ],
)
def test_carmen_malformed_line_names_file_and_line(tmp_path, line, message):
    path = write(tmp_path, "broken.clf", f"# header\n{FLASER_OK}\n{line}\n{FLASER_OK}\n")
    with pytest.raises(LogFormatError, match=r"broken\.clf:3: .*" + message) as info:
        read_carmen(path)
    assert info.value.line == 3 and info.value.path.endswith("broken.clf")


def test_carmen_empty_and_scanless_files(tmp_path):
    with pytest.raises(LogFormatError, match=r"empty\.clf: no FLASER lines"):
        read_carmen(write(tmp_path, "empty.clf", ""))
    with pytest.raises(LogFormatError, match="no FLASER lines"):
        read_carmen(write(tmp_path, "odom.clf", f"{ODOM_OK}\n"))
    with pytest.raises(LogFormatError, match="could not detect"):
        read_log(write(tmp_path, "empty.log", "\n\n"))


def test_carmen_truncated_gzip(tmp_path):
    text = "".join(f"{FLASER_OK}\n" for _ in range(2000))
    data = gzip.compress(text.encode())
    path = tmp_path / "cut.clf.gz"
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(LogFormatError, match=r"cut\.clf\.gz:\d+: truncated or corrupt gzip"):
        read_carmen(path)


def test_carmen_options_checked(tmp_path):
    path = write(tmp_path, "a.clf", f"{FLASER_OK}\n")
    with pytest.raises(ValueError, match="laser must be"):
        read_carmen(path, laser="RAWLASER1")
    with pytest.raises(ValueError, match="max_range must be a positive"):
        read_carmen(path, max_range=-1.0)
    with pytest.raises(ValueError, match="beam_angles has 2 angles but the log has scans of \\[3\\] beams"):
        read_carmen(path, beam_angles=[0.0, 0.1])
    log = read_carmen(path, beam_angles=[-0.1, 0.0, 0.1], max_range=2.5)
    np.testing.assert_array_equal(log.ranges[0], [1.0, 2.0, 0.0])
    np.testing.assert_array_equal(log.angles[0], [-0.1, 0.0, 0.1])


def test_time_going_back_warns_with_line(tmp_path):
    path = write(tmp_path, "back.clf", f"{FLASER_OK}\n{FLASER_OK.replace('100.5', '99.0')}\n")
    with pytest.warns(UserWarning, match=r"back\.clf: 1 scan timestamp\(s\) do not increase \(first at line 2\)"):
        read_carmen(path)


# ------------------------------------------------------------------ BreezySLAM


def _breezy_reference_odometry(lines):
    """BreezySLAM's own arithmetic: ticks -> degrees (180/2000 per tick), dxy = r (rad_l + rad_r),
    dtheta_deg = r / h (deg_r - deg_l), then x += dxy cos(theta), y += dxy sin(theta), theta += dtheta."""
    x = y = th_deg = 0.0
    out = [(0.0, 0.0, 0.0)]
    prev = None
    for line in lines:
        toks = line.split()
        deg_l, deg_r = int(toks[2]) * 180.0 / 2000, int(toks[3]) * 180.0 / 2000
        if prev is not None:
            dl, dr = deg_l - prev[0], deg_r - prev[1]
            dxy_mm = 77 * (math.radians(dl) + math.radians(dr))
            dth = 77 / 165 * (dr - dl)
            x += dxy_mm * math.cos(math.radians(th_deg))
            y += dxy_mm * math.sin(math.radians(th_deg))
            th_deg += dth
            out.append((x / 1000, y / 1000, math.radians(th_deg)))
        prev = (deg_l, deg_r)
    return np.array(out)


def test_breezyslam_counts_units_and_odometry():
    log = read_log(dataset(BREEZY))
    lines = raw_lines(BREEZY)
    assert log.format == "breezyslam" and len(log) == 641 == len(lines)
    assert (log.beam_counts == 682).all()
    assert log.times[0] == pytest.approx(361.431443, abs=1e-9) and log.times[-1] == pytest.approx(424.593575, abs=1e-9)
    mm = np.array(lines[100].split()[24:706], dtype=float)
    np.testing.assert_array_equal(log.ranges[100], np.where(mm < 20, 0.0, mm / 1000))
    np.testing.assert_allclose(np.degrees(log.angles[0][[0, 681]]), [-120, 120], atol=1e-12)
    ref = _breezy_reference_odometry(lines)
    np.testing.assert_allclose(log.odometry[:, :2], ref[:, :2], atol=1e-9)
    np.testing.assert_allclose(np.asarray(lidarmap.wrap_angle(log.odometry[:, 2] - ref[:, 2])), 0.0, atol=1e-12)
    assert log.sensor.mount == (0.145, 0.0, 0.0)


def test_breezyslam_turn_sign_agrees_with_scan_matching():
    """Where the wheels say the rover turns, ICP of consecutive scans turns the same way."""
    log = read_log(dataset(BREEZY))
    steps = between(log.odometry[:-1], log.odometry[1:])
    turning = np.nonzero(np.abs(steps[:, 2]) > 0.04)[0][:60]
    agree = []
    for k in turning:
        res = lidarmap.icp(
            log[k + 1].points(), log[k].points(), max_distance=0.2, method="point_to_line", max_iterations=60
        )
        if res.fitness > 0.7:
            agree.append(np.sign(res.pose[2]) == np.sign(steps[k, 2]))
    assert len(agree) >= 40 and np.mean(agree) > 0.85


def test_wheel_odometry_by_hand():
    # one full wheel turn on both wheels: 2 pi r straight ahead; then right wheel alone half a turn
    poses = wheel_odometry([0, 2000, 2000], [0, 2000, 3000], wheel_radius=0.1, half_axle=0.2)
    np.testing.assert_allclose(poses[1], [2 * np.pi * 0.1, 0, 0], atol=1e-12)
    d, dth = 0.1 * np.pi / 2, 0.1 * np.pi / 0.4
    np.testing.assert_allclose(poses[2], [2 * np.pi * 0.1 + d, 0, dth], atol=1e-12)
    with pytest.raises(ValueError, match="wheel_radius must be positive"):
        wheel_odometry([0, 1], [0, 1], wheel_radius=0)
    with pytest.raises(ValueError, match="equal length"):
        wheel_odometry([0, 1], [0])


def _breezy_line(value="500"):
    return " ".join(["1000", "0", "10", "12"] + ["0"] * 20 + [value] * 682 + ["0"])


@pytest.mark.parametrize(
    "line, message",
    [
        (_breezy_line()[:-40], r"needs 707 tokens"),
        (_breezy_line("5.5"), r"token 25 \('5\.5'\) is not a whole number"),
        (_breezy_line("abc"), r"token 25 \('abc'\) is not a number"),
        (_breezy_line("-3"), r"range 1 is negative"),
    ],
)
def test_breezyslam_malformed(tmp_path, line, message):
    path = write(tmp_path, "b.dat", f"{_breezy_line()}\n{line}\n")
    with pytest.raises(LogFormatError, match=r"b\.dat:2: .*" + message):
        read_breezyslam(path)


def test_breezyslam_empty_and_options(tmp_path):
    with pytest.raises(LogFormatError, match=r"e\.dat: no scan lines"):
        read_breezyslam(write(tmp_path, "e.dat", ""))
    path = write(tmp_path, "b.dat", _breezy_line() + "\n")
    with pytest.raises(ValueError, match="scan_size"):
        read_breezyslam(path, scan_size=1)
    log = read_log(path)
    assert log.format == "breezyslam" and log.ranges[0][0] == 0.5


# ------------------------------------------------------------------ X4 dataset


def test_x4_counts_times_and_ranges():
    a, b = read_log(dataset(X4_A)), read_log(dataset(X4_B))
    assert a.format == b.format == "x4" and len(a) == 213 and len(b) == 520
    lines = raw_lines(X4_A)
    first = np.array(lines[0].split(","), dtype=float)
    assert a.beam_counts[0] == first.size - 3 == 2005
    heads = np.array([line.split(",")[:3] for line in lines], dtype=float)
    assert a.times[0] == 0.0 and a.times[-1] == pytest.approx(heads[1:, 2].sum(), abs=1e-9)
    assert a.times[-1] == pytest.approx(29.716) and b.times[-1] == pytest.approx(73.691)
    assert a.ranges_matrix is None  # variable beam counts
    assert a.metadata["impossible_readings"] == 132 and max(r.max() for r in a.ranges) <= 16.384
    raw = np.array(lines[50].split(",")[3:], dtype=float)
    np.testing.assert_array_equal(a.ranges[50], np.where(raw > 16.384, 0.0, raw))
    n = a.beam_counts[50]
    np.testing.assert_allclose(a.angles[50][:2], [0.0, -2 * np.pi / n])


def test_x4_heading_change_agrees_with_scan_matching():
    """Lines 8..40 of the first file turn the robot clockwise by ~175 deg; ICP sees the same."""
    log = read_log(dataset(X4_A))
    odo_turn = math.degrees(np.sum(between(log.odometry[8:40], log.odometry[9:41])[:, 2]))
    icp_turn = 0.0
    for k in range(8, 40):
        src, dst = log[k + 1].points(min_range=0.12, max_range=10), log[k].points(min_range=0.12, max_range=10)
        best = max(
            (
                lidarmap.icp(
                    src, dst, init=(0, 0, math.radians(a)), max_distance=0.15, max_iterations=60, method="point_to_line"
                )
                for a in range(-30, 31, 10)
            ),
            key=lambda r: (r.fitness, -r.rmse),
        )
        icp_turn += math.degrees(best.pose[2])
    assert odo_turn == pytest.approx(-175.3, abs=0.1)
    assert icp_turn == pytest.approx(odo_turn, abs=15.0)


@pytest.mark.parametrize(
    "line, message",
    [
        ("0.0, 0.0, 0.1", r"at least one range, got 3"),
        ("0.0, 0.0, 0.1, 1.0, x, 2.0", r"token 5 \('x'\) is not a number"),
        ("0.0, 0.0, 0.1, 1.0, , 2.0", r"token 5 \(''\) is not a number"),
        ("0.0, 0.0, 0.1, 1.0, -1.0", r"range 2 is negative"),
        ("0.0, 0.0, -0.1, 1.0, 1.0", r"elapsed time is negative"),
    ],
)
def test_x4_malformed(tmp_path, line, message):
    path = write(tmp_path, "x.dat", f"0.0, 0.0, 5.0, 1.0, 2.0,\n{line}\n")
    with pytest.raises(LogFormatError, match=r"x\.dat:2: .*" + message):
        read_x4(path)


def test_x4_small_file_by_hand(tmp_path):
    path = write(
        tmp_path,
        "x.dat",
        "0.0, -754.0, 89.0, 1.0, 0.0, 2.0, 3.0\n0.0, 90.0, 0.1, 1.0, 0.0, 2.0, 3.0\n100.0, 0.0, 0.2, 1.0, 1.0\n",
    )
    log = read_log(path)
    np.testing.assert_allclose(log.times, [0.0, 0.1, 0.3])
    np.testing.assert_allclose(log.odometry, [[0, 0, 0], [0, 0, -np.pi / 2], [0, -0.1, -np.pi / 2]], atol=1e-12)
    np.testing.assert_allclose(np.degrees(log.angles[0]), [0, -90, -180, -270])
    with pytest.raises(LogFormatError, match=r"e\.dat: no scan lines"):
        read_x4(write(tmp_path, "e.dat", "\n"))


# ------------------------------------------------------------------ dispatcher and LaserLog


def test_detect_formats_of_the_real_files():
    assert detect_format(dataset(MIT)) == "carmen"
    assert detect_format(dataset(ACES)) == "carmen"
    assert detect_format(dataset(BREEZY)) == "breezyslam"
    assert detect_format(dataset(X4_A)) == "x4"


def test_formats_table_and_lidarmap_logs_point_to_their_reader(tmp_path):
    assert set(FORMATS) == {"carmen", "breezyslam", "x4", "lidarmap"}
    path = write(tmp_path, "lidarmap.log", "anything\n")
    with pytest.raises(LogFormatError, match="lidarmap.io.lmlog.read_log"):
        read_log(path, format="lidarmap")
    # A file with lidarmap's log magic is recognised as such, plain or gzip-compressed.
    from lidarmap.io.lmlog import MAGIC

    (tmp_path / "run.lmlog").write_bytes(MAGIC + b"HEAD")
    with gzip.open(tmp_path / "run.lmlog.gz", "wb") as g:
        g.write(MAGIC + b"HEAD")
    for name in ("run.lmlog", "run.lmlog.gz"):
        assert detect_format(tmp_path / name) == "lidarmap"
        with pytest.raises(LogFormatError, match="holds sample streams"):
            read_log(tmp_path / name)
    with pytest.raises(ValueError, match="format must be one of"):
        read_log(path, format="rosbag")
    with pytest.raises(LogFormatError, match="could not detect"):
        read_log(path)
    with pytest.raises(FileNotFoundError, match="log file not found"):
        read_log(tmp_path / "missing.clf")


def test_laser_log_access(mit):
    scan = mit[5]
    assert scan.index == 5 and scan.time == mit.times[5]
    assert mit[-1].index == len(mit) - 1
    with pytest.raises(IndexError, match="out of range"):
        mit[len(mit)]
    assert sum(1 for _ in mit) == len(mit)
    pts = scan.points(max_range=30.0)
    ok = scan.valid & (scan.ranges <= 30.0)
    np.testing.assert_allclose(
        pts, np.c_[scan.ranges[ok] * np.cos(scan.angles[ok]), scan.ranges[ok] * np.sin(scan.angles[ok])]
    )
    assert mit.odometry_trajectory().shape == (1988, 4)
    with pytest.raises(ValueError, match="carries no reference poses"):
        mit.reference_trajectory()
    assert not mit.angles[0].flags.writeable and mit.angles[0] is mit.angles[1]


def test_laser_log_validation():
    A = np.zeros(3)
    with pytest.raises(ValueError, match="times must be a non-empty"):
        LaserLog.from_matrix(
            [],
            np.zeros((0, 3)),
            A,
            odometry=None,
            reference_poses=None,
            odometry_stream=None,
            sensor=None,
            source="",
            format="x",
        )
    with pytest.raises(ValueError, match=r"odometry must have shape \(2, 3\)"):
        LaserLog.from_matrix(
            [0, 1],
            np.zeros((2, 3)),
            A,
            odometry=np.zeros((3, 3)),
            reference_poses=None,
            odometry_stream=None,
            sensor=None,
            source="",
            format="x",
        )
    with pytest.raises(ValueError, match="one ranges and one angles array per scan"):
        LaserLog([0.0, 1.0], [np.zeros(3)], [A], None, None, None, None, "", "x")


def test_import_lidarmap_is_lazy():
    code = (
        "import sys, lidarmap; assert 'lidarmap.io' not in sys.modules and 'matplotlib' not in sys.modules; "
        "lidarmap.io.read_log; lidarmap.evaluation.ate; assert 'matplotlib' not in sys.modules"
    )
    subprocess.run([sys.executable, "-c", code], check=True)
