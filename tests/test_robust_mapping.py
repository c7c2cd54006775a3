"""Mapping logs it was not tuned on: broken stamps, sparse scans, no odometry, large drift."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lidarmap.config import LoopConfig, MapperConfig
from lidarmap.io.clock import DEFAULT_SCAN_PERIOD, scan_clock
from lidarmap.mapping.loops import close_loops, search_windows
from lidarmap.mapping.mapper import Mapper
from lidarmap.mapping.matching import LocalMap, MotionReach, ScanMatcher
from lidarmap.mapping.motion import CONSTANT_VELOCITY_NOISE, increment_sigmas
from lidarmap.se2 import compose, inverse
from lidarmap.synthetic import cast_rays, room_segments, scan


# ------------------------------------------------------------------ stamps
@pytest.mark.parametrize(
    "stamps, reason",
    [
        (np.zeros(50), "every stamp is 0"),
        (np.full(50, 1.13486e9), "all stamps are equal"),
        (np.r_[-1.0, -0.5, 0.0, 0.5, np.full(46, 4.29497e9)], "do not increase"),
        (np.r_[np.arange(25) * 0.1, 4.29e9 + np.arange(25) * 0.1], "jump"),
    ],
)
def test_unusable_stamps_are_detected_and_scans_timed_from_their_order(stamps, reason):
    c = scan_clock(stamps, period=0.2)
    assert c.source == "order" and not c.trusted and reason in c.reason
    np.testing.assert_allclose(c.times, np.arange(50) * 0.2)
    # Without a period: the median positive interval when most intervals increase, else the default.
    d = scan_clock(stamps)
    expected = 0.1 if reason == "jump" else DEFAULT_SCAN_PERIOD
    assert d.period == pytest.approx(expected)


def test_good_stamps_are_kept_and_a_few_late_ones_held():
    t = np.arange(100) * 0.05
    t[40] = t[39] - 0.01  # one late message, as in the Intel log
    c = scan_clock(t)
    assert c.trusted and c.held == 1 and c.times[40] == t[39] and np.all(np.diff(c.times) >= 0)
    assert c.period == pytest.approx(0.05)
    with pytest.raises(ValueError, match="scan stamp 3 is not finite"):
        scan_clock([0.0, 0.1, 0.2, float("nan")])
    with pytest.raises(ValueError, match="period"):
        scan_clock([0.0, 0.0], period=0.0)


# ------------------------------------------------------------------ synthetic building
def _corridor_world(length=250.0):
    """A 250 m corridor, 3 m wide, with a pillar against a wall every 4-6 m (so that a scan
    constrains its position along it): segments (K, 4)."""
    segs = [[0.0, -1.5, length, -1.5], [0.0, 1.5, length, 1.5], [0.0, -1.5, 0.0, 1.5], [length, -1.5, length, 1.5]]
    rng = np.random.default_rng(5)
    x = 3.0
    while x < length - 3.0:
        a, side = rng.uniform(0.15, 0.35), rng.choice([-1.0, 1.0])
        y0 = side * 1.5
        y1 = y0 - side * 2 * a
        segs += [[x - a, y0, x - a, y1], [x - a, y1, x + a, y1], [x + a, y1, x + a, y0]]
        x += rng.uniform(4.0, 6.0)
    return np.array(segs)


def _drive(world, poses, n_beams=181, fov=math.pi, noise=0.01, seed=0):
    rng = np.random.default_rng(seed)
    angles = np.linspace(-fov / 2, fov / 2, n_beams)
    out = []
    for p in poses:
        r = cast_rays(world, p[:2], p[2] + angles)
        r = r + rng.normal(0.0, noise, r.shape)
        r[~np.isfinite(r) | (r > 30.0)] = 0.0
        out.append(r)
    return angles, out


def test_a_building_sized_log_with_broken_stamps_maps_whole():
    """250 m of corridor, every stamp 0, odometry that drifts 61 m: the scans are timed from
    their order, the map grows past 200 m, and the track stays within 2.5 m of the truth (a
    pillar every 5 m is all that fixes the position along the corridor; measured 2.05 m, 1.26 m
    without the odometry calibration, which finds the heading drift of -0.002 rad/m: the
    error along the corridor is what grew)."""
    world = _corridor_world()
    xs = np.arange(1.0, 249.0, 0.25)
    poses = np.column_stack([xs, 0.2 * np.sin(xs / 15.0), 0.05 * np.cos(xs / 15.0)])
    angles, ranges = _drive(world, poses)
    steps = [compose(inverse(a), b) for a, b in zip(poses[:-1], poses[1:])]
    odometry = [poses[0]]
    for d in steps:  # 2 % scale error and a slow heading drift
        odometry.append(compose(odometry[-1], d * np.array([1.02, 1.0, 1.0]) + np.array([0.0, 0.0, 0.0005])))
    cfg = MapperConfig.preset("default")
    cfg.grid.resolution = 0.05
    cfg.loop.enabled = False
    clock = scan_clock(np.zeros(len(poses)))
    assert clock.source == "order"
    m = Mapper(cfg, start=poses[0])
    for t, r, odo in zip(clock.times, ranges, odometry):
        m.add_scan(float(t), r, angles, odometry=odo)
    assert m.stats.aligned_fraction >= 0.95
    err = np.hypot(*(m.corrected[:, 1:3] - poses[:, :2]).T)
    drift = np.hypot(*(np.array(odometry)[:, :2] - poses[:, :2]).T)
    assert err.max() < 2.5 and drift.max() > 50.0, (err.max(), drift.max())
    assert m.calibration.drift == pytest.approx(-0.002, abs=0.0005), m.calibration
    x0, x1, _, _ = m.grid.extent
    assert x1 - x0 > 245.0


# ------------------------------------------------------------------ sparse scans
def test_a_40_return_scan_aligns_against_a_dense_local_map():
    segs = room_segments(4.0)
    cfg = MapperConfig.preset("default").icp
    local = LocalMap(cfg)
    local.add(np.zeros(3), scan((0.0, 0.0, 0.0), n=720, noise=0.005, segments=segs))
    truth = np.array([0.06, -0.04, 0.05])
    rng = np.random.default_rng(3)
    sparse = scan(truth, n=720, noise=0.01, segments=segs, rng=rng)
    sparse = sparse[rng.choice(len(sparse), 40, replace=False)]
    m = ScanMatcher(cfg).match(sparse, local, np.zeros(3), None, np.diag([1e-4, 1e-4, 1e-4]), lost=False)
    assert m.ok
    from lidarmap.se2 import matrix_to_pose

    est = matrix_to_pose(m.result.matrix)
    assert math.hypot(*(est[:2] - truth[:2])) < 0.02 and abs(est[2] - truth[2]) < 0.01


def test_the_correlative_search_finds_a_scan_far_outside_the_icp_gate():
    """A prediction 0.6 m and 0.5 rad off: ICP from it (and from the rotated starts) cannot
    reach; the correlative search over the filter's 3-sigma window can."""
    segs = room_segments(4.0)
    cfg = MapperConfig.preset("default").icp
    local = LocalMap(cfg)
    local.add(np.zeros(3), scan((0.0, 0.0, 0.0), n=720, noise=0.005, segments=segs))
    truth = np.array([0.1, 0.05, 0.1])
    pts = scan(truth, n=360, noise=0.01, segments=segs, rng=np.random.default_rng(0))
    pred = truth + np.array([0.45, -0.4, 0.5])
    sm = ScanMatcher(cfg)
    narrow = sm.match(pts, local, pred, None, np.diag([1e-4, 1e-4, 1e-4]), lost=False)
    wide = sm.match(pts, local, pred, None, np.diag([0.25, 0.25, 0.04]), lost=False)
    from lidarmap.se2 import matrix_to_pose

    assert not narrow.ok or math.hypot(*(matrix_to_pose(narrow.result.matrix)[:2] - truth[:2])) > 0.1
    assert wide.ok and wide.correlative >= 1
    est = matrix_to_pose(wide.result.matrix)
    assert math.hypot(*(est[:2] - truth[:2])) < 0.03 and abs(est[2] - truth[2]) < 0.02


class _Landscape(ScanMatcher):
    """A scan matcher whose ICP lands, from the prediction, 0.3 m ahead of it (a slide past
    max_shift) with fitness ``slid_fit``, and from every other start at that start with
    fitness 0.7 (acceptable); half-way to the slid pose the scan fits ``half_fit``. The
    decision of :meth:`ScanMatcher.match` alone."""

    def __init__(self, cfg, slid_fit, half_fit):
        super().__init__(cfg)
        self.slid_fit, self.half_fit = slid_fit, half_fit
        self.asked = []

    def icp(self, source, matcher, init):
        from lidarmap.core.icp import IcpResult
        from lidarmap.se2 import matrix_to_pose, pose_to_matrix

        start = matrix_to_pose(init)
        if np.allclose(start, np.zeros(3)):
            pose, fit = np.array([0.3, 0.0, 0.0]), self.slid_fit
        else:
            pose, fit = start, 0.7
        return IcpResult(pose_to_matrix(pose), True, 5, fit, 0.02, int(fit * 100), np.eye(3) * 1e-4)

    def fitness_at(self, pts, local, pose):
        self.asked.append(np.asarray(pose).copy())
        return self.half_fit


@pytest.mark.parametrize(
    "slid_fit, half_fit, wins",
    [
        (0.95, 0.5, "slid"),  # a valley between the prediction and the slid pose: the prediction was off
        (0.95, 0.9, "other start"),  # level all the way: a slide along a corridor
        (0.78, 0.5, "other start"),  # the slid alignment explains too little more of the scan
        (0.7, 0.5, "other start"),
    ],
)
def test_an_alignment_that_slid_wins_only_across_a_valley_of_the_fit(slid_fit, half_fit, wins):
    """The prediction's alignment slid 0.3 m from it; another start's is acceptable. The
    slid one is taken (as a recovery: the prediction was off) only when it explains more
    than SLID_DOMINANCE (a tenth) of the scan more and the scan half-way back to the
    prediction a tenth less; otherwise the slide is refused as before."""
    from lidarmap.mapping.matching import SLID, SLID_DOMINANCE
    from lidarmap.se2 import matrix_to_pose

    cfg = MapperConfig.preset("default").icp
    sm = _Landscape(cfg, slid_fit, half_fit)
    assert sm.judge(sm.icp(None, None, np.eye(3)), np.zeros(3)) == SLID
    local = LocalMap(cfg)  # empty: the stand-in ICP needs no map
    m = sm.match(np.zeros((50, 2)), local, np.zeros(3), None, np.diag([1e-4, 1e-4, 1e-4]), lost=False)
    assert m.ok and m.recovered and m.attempts == 12  # the 12 rotated starts were tried
    if wins == "slid":
        assert slid_fit > 0.7 + SLID_DOMINANCE and half_fit < slid_fit - SLID_DOMINANCE
        np.testing.assert_allclose(matrix_to_pose(m.result.matrix), [0.3, 0.0, 0.0])
    else:
        assert m.result.fitness == 0.7 and abs(matrix_to_pose(m.result.matrix)[2]) > 0.05
    if slid_fit > 0.7 + SLID_DOMINANCE:  # the half-way pose asked is half-way to the slid one
        np.testing.assert_allclose(sm.asked, [[0.15, 0.0, 0.0]])
    else:
        assert sm.asked == []


def test_fitness_at_is_the_fraction_of_the_scan_near_the_map():
    segs = room_segments(4.0)
    cfg = MapperConfig.preset("default").icp
    local = LocalMap(cfg)
    local.add(np.zeros(3), scan((0.0, 0.0, 0.0), n=720, noise=0.0, segments=segs))
    pts = scan((0.0, 0.0, 0.0), n=360, noise=0.0, segments=segs)
    sm = ScanMatcher(cfg)
    assert sm.fitness_at(pts, local, np.zeros(3)) == 1.0
    # placed off the truth, it is the brute-force fraction of points within the gate
    from scipy.spatial import cKDTree

    for pose in ([0.5, 0.0, 0.0], [0.05, -0.08, 0.1], [0.0, 0.0, 0.3]):
        c, s_ = math.cos(pose[2]), math.sin(pose[2])
        world = pts @ np.array([[c, s_], [-s_, c]]) + np.array(pose[:2])
        d, _ = cKDTree(local.points).query(world)
        expected = float(np.mean(d <= cfg.max_distance))
        assert 0.0 < expected < 1.0
        assert sm.fitness_at(pts, local, np.array(pose)) == pytest.approx(expected, abs=1e-9)


def test_constant_velocity_noise_grows_with_the_motion():
    small = increment_sigmas([0.01, 0.0, 0.0], CONSTANT_VELOCITY_NOISE)
    large = increment_sigmas([1.0, 0.0, 0.3], CONSTANT_VELOCITY_NOISE)
    assert np.all(large > small) and large[0] == pytest.approx(0.5 + 0.1 * 0.3 + 0.005)


def test_zeroed_odometry_does_not_freeze_the_track():
    """Odometry that reads 0 while the robot drives (the X4 logs): the track follows the
    matching, keyframes keep coming, and the map is not a starburst at the start."""
    segs = room_segments(4.0)
    n = 80
    truth = np.array([[0.03 * k - 1.2, 0.4 * math.sin(0.05 * k), 0.02 * k] for k in range(n)])
    angles = np.linspace(0, 2 * math.pi, 360, endpoint=False)
    rng = np.random.default_rng(1)
    cfg = MapperConfig.preset("default")
    cfg.loop.enabled = False
    m = Mapper(cfg, start=truth[0])
    for k, p in enumerate(truth):
        r = cast_rays(segs, p[:2], p[2] + angles) + rng.normal(0, 0.01, 360)
        r[~np.isfinite(r)] = 0.0
        m.add_scan(0.1 * k, r, angles, odometry=(0.0, 0.0, 0.0))
    err = np.hypot(*(m.corrected[:, 1:3] - truth[:, :2]).T)
    assert err.max() < 0.05, err.max()
    assert m.stats.keyframes >= 4


# ------------------------------------------------------------------ global loop closure
def _ring_world():
    """A square ring corridor (outer 16 m, inner 8 m) with a few boxes and nooks along it."""
    segs = []
    for h in (8.0, 4.0):
        c = [(-h, -h), (h, -h), (h, h), (-h, h)]
        segs += [[*c[i], *c[(i + 1) % 4]] for i in range(4)]
    rng = np.random.default_rng(7)
    for _ in range(24):
        side, u = rng.integers(4), rng.uniform(-6.5, 6.5)
        a = rng.uniform(0.2, 0.5)
        x, y = [(u, -7.6), (7.6, u), (u, 7.6), (-7.6, u)][side]
        segs += [
            [x - a, y - a, x + a, y - a],
            [x + a, y - a, x + a, y + a],
            [x + a, y + a, x - a, y + a],
            [x - a, y + a, x - a, y - a],
        ]
    return np.array(segs)


def _loop_with_drift(seed=0):
    """Keyframes every 0.5 m around the ring (12 m square path) and 18 m on; the estimate
    drifts smoothly from the truth to 2 m and 40 deg off by the revisit."""
    rng = np.random.default_rng(seed)
    world = _ring_world()
    corners = np.array([[-6.0, -6.0], [6.0, -6.0], [6.0, 6.0], [-6.0, 6.0], [-6.0, -6.0], [6.0, -6.0], [6.0, 6.0]])
    truth = []
    for a, b in zip(corners[:-1], corners[1:]):
        heading = math.atan2(*(b - a)[::-1])
        for s in np.arange(0.0, 12.0, 0.5):
            truth.append(np.array([*(a + (b - a) * s / 12.0), heading]))
    truth = np.array(truth[: 4 * 24 + 36])
    bearings = np.linspace(0, 2 * math.pi, 360, endpoint=False)
    scans = []
    for p in truth:
        r = cast_rays(world, p[:2], p[2] + bearings) + rng.normal(0, 0.01, 360)
        ok = np.isfinite(r)
        scans.append(np.column_stack([r[ok] * np.cos(bearings[ok]), r[ok] * np.sin(bearings[ok])]))
    n = len(truth)
    # Drift about the start, so that at the revisit (keyframe 96, the start's place) the
    # estimate is 2 m and 40 deg off.
    o = truth[0]
    est = [
        compose(o, compose(np.array([1.9, 0.6, math.radians(40.0)]) * min(k / 96, 1.0), compose(inverse(o), truth[k])))
        for k in range(n)
    ]
    return truth, np.array(est), scans


def test_the_global_search_closes_a_revisit_that_the_local_search_misses():
    truth, est, scans = _loop_with_drift()
    k = 96
    drift_xy = math.hypot(*(est[k, :2] - truth[k, :2]))
    assert 1.9 < drift_xy < 2.1  # the estimate has drifted beyond the local search
    local_only = close_loops(est, scans, LoopConfig(global_search=False))
    assert not any(c.new >= 96 for c in local_only.closures)
    # Searched every 10 keyframes (the default samples every 20, for cost, and on this short
    # revisit lands on keyframe 110, whose candidate submap does not verify).
    # With the gates measured on these keyframes (slightly wider: RMSE 3.3 cm) the same
    # revisit closes (0 -> 90, 1.1 cm from the truth) and four more closures join the tail;
    # one of them slid 8.7 cm along the corridor and pulls the end 1.67 m off.
    adaptive = close_loops(est, scans, LoopConfig(global_stride=10))
    assert adaptive.gates.references > 0
    assert any(c.new >= 90 and c.old < 12 for c in adaptive.closures)
    for c in adaptive.closures:
        want = compose(inverse(truth[c.old]), truth[c.new])
        assert math.hypot(*(c.relative[:2] - want[:2])) < 0.1
    # With the configured gates alone:
    res = close_loops(est, scans, LoopConfig(global_stride=10, adaptive_gates=False))
    assert any(c.new >= 96 and c.old < 12 for c in res.closures)
    # The closure measures the true relative pose, and the optimised end lands on the truth.
    for c in (c for c in res.closures if c.new >= 96 and c.old < 12):
        want = compose(inverse(truth[c.old]), truth[c.new])
        assert math.hypot(*(c.relative[:2] - want[:2])) < 0.1  # two cells of the correlative field
    end = res.poses[-1]
    assert math.hypot(*(end[:2] - truth[-1, :2])) < 0.5 < drift_xy  # measured 0.33 m after 2 m of drift


def test_search_windows_grow_with_the_path_travelled():
    poses = np.column_stack([np.arange(11.0), np.zeros(11), np.zeros(11)])
    cfg = LoopConfig()
    lin, ang = search_windows(poses, 10, cfg)
    np.testing.assert_allclose(
        lin, np.minimum(cfg.global_window[0] + cfg.global_drift[0] * (10 - np.arange(10)), cfg.global_max_window)
    )
    assert np.all(np.diff(lin) <= 0) and np.all(ang <= math.pi)


def _frozen_turn(turn: float, reach: bool):
    """A robot in a room, a scan every 2 s, weaving 0.5 rad a scan; at scan 25 it turns
    ``turn`` rad in place and the odometry misses the whole turn (it froze), then goes on
    right. Returns the corrected trajectory's worst position (m) and heading (rad) errors."""
    segs = room_segments(4.0)
    truth = [np.array([-1.5, -0.8, 0.3])]
    for k in range(1, 40):
        step = (0.0, 0.0, -turn) if k == 25 else (0.1, 0.0, 0.5 if (k // 4) % 2 else -0.5)
        truth.append(compose(truth[-1], step))
    odo = [truth[0]]
    for k in range(1, len(truth)):
        odo.append(odo[-1] if k == 25 else compose(odo[-1], compose(inverse(truth[k - 1]), truth[k])))
    angles = np.linspace(0, 2 * math.pi, 360, endpoint=False)
    rng = np.random.default_rng(2)
    cfg = MapperConfig.preset("default")
    cfg.loop.enabled = False
    m = Mapper(cfg, start=truth[0])
    if not reach:
        m.reach.window = lambda t: (0.0, 0.0)
    for k, p in enumerate(truth):
        r = cast_rays(segs, p[:2], p[2] + angles) + rng.normal(0, 0.01, 360)
        r[~np.isfinite(r)] = 0.0
        m.add_scan(2.0 * k, r, angles, odometry=tuple(odo[k]))
    truth = np.array(truth)
    c = m.corrected
    return (
        float(np.hypot(*(c[:, 1:3] - truth[:, :2]).T).max()),
        float(np.abs(np.angle(np.exp(1j * (c[:, 3] - truth[:, 2])))).max()),
    )


def test_an_odometry_frozen_through_a_turn_is_found_at_once_within_the_robots_reach():
    """The filter is confident in a prediction that missed a 0.8 rad turn. Searched over
    the motion the robot can have made in 2 s at the turn rates it has shown (MotionReach),
    the scan is placed right at once; searched only within the filter's 3-sigma window, it
    is placed 0.8 rad off and the track restarts a scan later."""
    pos, head = _frozen_turn(0.8, reach=True)
    assert pos < 0.01 and head < math.radians(1.0), (pos, head)
    pos, head = _frozen_turn(0.8, reach=False)
    assert head > 0.7


def test_motion_reach_is_the_speeds_seen_times_the_time_since_the_last_accepted_pose():
    r = MotionReach(steps=100, min_steps=3)
    assert r.window(5.0) == (0.0, 0.0)  # nothing seen yet
    for k in range(21):
        r.accepted(0.5 * k, (0.2 * k, 0.0, 0.1 * k))  # 0.4 m/s, 0.2 rad/s
    lin, ang = r.window(10.0 + 2.0)  # 2 s since the last accepted pose
    assert lin == pytest.approx(1.5 * 0.4 * 2.0) and ang == pytest.approx(1.5 * 0.2 * 2.0)
    r.accepted(10.5, (100.0, 0.0, 2.0))  # one wrong leap is not a speed: the 90th percentile
    assert r.window(10.5 + 2.0) == pytest.approx((lin, ang))
