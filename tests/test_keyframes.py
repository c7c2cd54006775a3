"""The mapper keeps keyframes' scans and merged views, not every revolution: memory grows
with the keyframes, and the map drawn again after loop closure is the map of every
revolution (exactly, where the views' origins are the revolutions' own)."""

from __future__ import annotations

import numpy as np
import pytest

from lidarmap.config import MapperConfig
from lidarmap.core.grid import OccupancyGrid
from lidarmap.core.se2 import compose
from lidarmap.mapping.mapper import Mapper
from lidarmap.mapping._rows import Rows
from lidarmap.mapping.keyframes import KeyframeScans
from lidarmap.sim.synthetic import room_segments, scan


def _grid(clamp=10.0):
    return OccupancyGrid(10.0, 0.05, p_occ=0.7, p_free=0.45, clamp=clamp)


def test_a_robot_standing_still_adds_no_memory_and_the_views_redraw_its_map_exactly():
    rng = np.random.default_rng(0)
    pose = np.array([0.3, -0.2, 0.4])
    # The same scan every revolution; walls off the cell boundaries (views keep float32
    # points: 0.1 um from the truth, which only matters for a hit exactly on a boundary).
    pts = scan(pose, n=90, rng=rng, segments=room_segments(1.013))  # beams 7 cm apart: one a cell
    store = KeyframeScans(0.025, 0.1)
    store.add_keyframe(0, pose, pts)
    direct = _grid(clamp=1e9)  # unclamped: the log-odds are then sums, whatever the order
    sizes = []
    for r in range(3):
        store.add_revolution(r, pose, pts)
        direct.insert(pose, pts)
    for r in range(3, 300):
        store.add_revolution(r, pose, pts)
        if r in (10, 299):
            sizes.append(store.nbytes)
    assert store.view_count == 1
    assert sizes[1] <= sizes[0] * 1.01
    # Drawn again with the keyframe where it was: 3 revolutions' views give the log-odds of
    # 3 inserts exactly (each point's ray repeated once a revolution, from the same origin).
    few = KeyframeScans(0.025, 0.1)
    few.add_keyframe(0, pose, pts)
    for r in range(3):
        few.add_revolution(r, pose, pts)
    redrawn = _grid(clamp=1e9)
    for p, rays in few.views(np.array([pose])):
        redrawn.insert(p, rays)
    np.testing.assert_allclose(redrawn.log_odds, direct.log_odds, atol=1e-6)


def test_views_of_a_moving_robot_redraw_nearly_the_map_of_every_revolution():
    rng = np.random.default_rng(1)
    segs = room_segments(3.0)  # a 6 m room, walls 1-4 m away: a corridor's scale
    store = KeyframeScans(0.025, 0.1)
    direct = _grid()
    pose = np.array([-1.0, -1.0, 0.0])
    kf_poses = []
    for r in range(120):
        pose = compose(pose, (0.02, 0.0, 0.02))
        pts = scan(pose, n=360, noise=0.005, segments=segs, rng=rng)
        if r % 15 == 0:
            store.add_keyframe(r, pose, pts)
            kf_poses.append(pose)
        store.add_revolution(r, pose, pts)
        direct.insert(pose, pts)
    assert 120 / 6 <= store.view_count <= 120 / 4  # 2 cm a revolution: a view every 10 cm
    redrawn = _grid()
    for p, rays in store.views(np.array(kf_poses)):
        redrawn.insert(p, rays)
    # A view casts its cells' rays from its first origin, and beams that share a half cell
    # become one: cells near p = 0.5 change sides. Measured here: 92 % of the occupied cells
    # in common, 8 % new, 99.4 % of the free ones in common (on MIT CSAIL: 98.5 %, 0.2 %,
    # 99.9 %). A wrong transform would leave almost none in common.
    a, b = redrawn.probability() > 0.5, direct.probability() > 0.5
    assert (a & b).sum() >= 0.88 * b.sum() and (a & ~b).sum() <= 0.12 * b.sum()
    free_a, free_b = redrawn.probability() < 0.35, direct.probability() < 0.35
    assert (free_a & free_b).sum() >= 0.98 * free_b.sum()


def test_the_mappers_memory_of_a_long_stationary_run_stays_flat():
    """2000 revolutions standing still (1 cm range noise): the keyframe store stays about
    as it was after 200; the trajectory costs 17 floats a revolution."""
    rng = np.random.default_rng(2)
    m = Mapper(MapperConfig.preset("default"))
    angles = np.linspace(0, 2 * np.pi, 360, endpoint=False)
    pts = scan((0.0, 0.0, 0.0), n=360, noise=0.01, rng=rng)
    ranges = np.hypot(pts[:, 0], pts[:, 1])
    for i in range(2000):
        noisy = ranges + rng.normal(0, 0.01, ranges.shape)
        m.add_scan(0.1 * i, noisy, angles[: len(noisy)], odometry=(0.0, 0.0, 0.0))
        if i == 200:
            m.keyframes.compact()
            early = m.keyframes.nbytes
    m.keyframes.compact()
    # Measured: 35 KB after 200, 43 KB after 2000 (the noise's tails reach a few more half
    # cells, a band that fills and stops); every revolution kept would be 11.5 MB.
    assert m.keyframes.nbytes <= 1.5 * early and m.keyframes.nbytes < 0.01 * 2000 * 360 * 16
    assert len(m.corrected) == 2000 and m.covariances.shape == (2000, 3, 3)


def test_rows_grow_and_index_like_an_array():
    r = Rows(3)
    for i in range(200):
        r.append((i, 2 * i, 3 * i))
    assert len(r) == 200 and r[-1].tolist() == [199, 398, 597] and r[0].tolist() == [0, 0, 0]
    np.testing.assert_array_equal(r.array()[:, 1], 2 * np.arange(200))
    with pytest.raises(IndexError):
        r[200]


def _lap_poses(n=10, radius=3.0, reverse=False):
    """n keyframe poses around a circle (1.9 m apart for n = 10), heading along it."""
    a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    th = a + (np.pi / 2 if not reverse else -np.pi / 2)
    return np.column_stack([radius * np.cos(a), radius * np.sin(a), np.angle(np.exp(1j * th))])


def _ahead(n=90):
    """A scan that sees only ahead (x > 0): its heading matters."""
    a = np.linspace(-1.2, 1.2, n)
    return np.column_stack([2.0 * np.cos(a), 2.0 * np.sin(a)])


def _around(n=90):
    """A scan that sees all around: its heading does not matter."""
    a = np.linspace(-np.pi, np.pi, n, endpoint=False)
    return np.column_stack([2.0 * np.cos(a), 2.0 * np.sin(a)])


@pytest.mark.parametrize("around", [False, True])
def test_a_place_revisited_keeps_the_node_but_not_the_scan_after_keep_visits_visits(around):
    rng = np.random.default_rng(3)
    store = KeyframeScans(0.025, 0.1, keep_visits=2, revisit_distance=0.5, revisit_angle=0.2, separation=5)
    laps, kept, sizes = [_lap_poses()] * 6 + [_lap_poses(reverse=True)] * 3, [], []
    pts = _around() if around else _ahead()
    for poses in laps:
        for pose in poses:
            k = len(store)
            jitter = pose + rng.normal(0.0, [0.05, 0.05, 0.02])
            kept.append(store.add_keyframe(10 * k, jitter, pts + rng.normal(0.0, 0.01, pts.shape)))
            store.add_revolution(10 * k, jitter, pts + rng.normal(0.0, 0.01, pts.shape))
        store.compact()
        sizes.append(store.nbytes)
    kept = np.array(kept).reshape(len(laps), 10)
    # Brute force: each place holds one keyframe a lap, so laps 0 and 1 are kept and 2-5
    # revisit; driven the other way round (headings pi apart) the places are new again for
    # a scan that sees only ahead, and revisits still for one that sees all around.
    assert kept[:2].all() and not kept[2:6].any() and not kept[8].any()
    assert kept[6:8].all() if not around else not kept[6:8].any()
    assert len(store) == 90 and store.revolutions == [10 * k for k in range(90)]
    lost = np.flatnonzero(~kept.ravel())
    assert store.revisits == len(lost) == (50 if not around else 70)
    assert all(len(store.scans[k]) == 0 for k in lost) and all(len(store.scans[k]) == 90 for k in np.flatnonzero(kept))
    # a revisit adds its pose (3 floats), nothing else
    assert sizes[5] - sizes[1] == 40 * 24 and sizes[8] - sizes[7] == 10 * 24
    assert sum(1 for _ in store.views(np.zeros((90, 3)))) == store.view_count == 90 - len(lost)
    # keep=True / False overrides the check (a session's keyframes come back as they were)
    assert store.add_keyframe(900, laps[0][0], np.zeros((3, 2)), keep=True) and store.scans[-1].shape == (3, 2)
    assert not KeyframeScans(0.025, 0.1).covered(laps[0][0])  # keep_visits 0: keep everything


def test_a_robot_turning_on_the_spot_keeps_at_most_twice_keep_visits_keyframes_there():
    store = KeyframeScans(0.025, 0.1, keep_visits=2, revisit_distance=0.5, revisit_angle=0.2, separation=5)
    kept = [store.add_keyframe(k, (1.0, 2.0, 0.25 * k), _around()) for k in range(20)]
    # Brute force: keyframe k sees the kept ones up to k - 5, all one visit; from 2 * 2 of
    # them on (k = 8) the place is covered.
    assert kept == [True] * 8 + [False] * 12


def test_a_robot_driving_laps_adds_memory_for_its_first_laps_only(tmp_path):
    """A circle of 1 m radius in a 6 m room, eight times: from the fourth lap on, the
    keyframes keep their nodes and not their scans, the store stops growing, loop
    closure keeps the trajectory whole, and a saved session comes back the same."""
    from lidarmap.mapping.session import load_session, save_session

    rng = np.random.default_rng(4)
    segs = room_segments(3.0)
    m = Mapper(MapperConfig.preset("default"))
    steps = 126  # 0.05 rad (5 cm) a scan
    sizes = []
    for i in range(8 * steps):
        a = 0.05 * i
        pose = np.array([np.cos(a) - 1.0, np.sin(a), a + np.pi / 2])
        pts = scan(pose, n=360, noise=0.005, segments=segs, rng=rng)
        m.add_scan(0.1 * i, np.hypot(pts[:, 0], pts[:, 1]), np.arctan2(pts[:, 1], pts[:, 0]), odometry=pose)
        if (i + 1) % steps == 0:
            m.keyframes.compact()
            sizes.append(m.keyframes.nbytes)
    kf = m.keyframes
    assert len(kf) == m.stats.keyframes and kf.revisits >= 4 * len(kf) // 8
    assert sizes[-1] <= 1.02 * sizes[3], sizes  # laps 5-8 add (nearly) nothing
    res = m.close_loops()
    assert res is not None and len(res.poses) == len(kf)
    assert m.optimized.shape == m.corrected.shape
    path = save_session(m, tmp_path)
    back = load_session(path)
    assert back.keyframes.revisits == kf.revisits and back.keyframes.view_count == kf.view_count
    assert [len(s) for s in back.keyframes.scans] == [len(s) for s in kf.scans]
