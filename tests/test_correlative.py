"""Correlative scan matching: the field against brute force, branch and bound against the
exhaustive search, and the poses it must find."""

from __future__ import annotations

import math
from concurrent.futures import ThreadPoolExecutor

import numpy as np
import pytest

import lidarmap
from lidarmap.correlative import CorrelativeMatcher, CorrelativeResult, default_angular_step
from lidarmap.grid import OccupancyGrid
from lidarmap.se2 import wrap_angle
from lidarmap.synthetic import cast_rays

RES = 0.05


def big_room() -> np.ndarray:
    """Segments (K, 4) m of an asymmetric 8 m x 6 m room: a nook, a pillar, a stub wall."""
    poly = np.array([[-4, -3], [4, -3], [4, 1], [2.5, 1], [2.5, 3], [-4, 3]], float)
    segs = [np.r_[poly[i], poly[(i + 1) % len(poly)]] for i in range(len(poly))]
    c, h = np.array([-1.5, 0.8]), 0.3
    box = c + h * np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]])
    segs += [np.r_[box[i], box[(i + 1) % 4]] for i in range(4)]
    segs.append(np.array([1.0, -3.0, 1.0, -1.8]))
    return np.array(segs)


def sample(segs: np.ndarray, spacing: float) -> np.ndarray:
    out = []
    for x0, y0, x1, y1 in segs:
        n = max(1, int(math.ceil(math.hypot(x1 - x0, y1 - y0) / spacing)))
        t = np.linspace(0.0, 1.0, n + 1)[:, None]
        out.append(np.c_[x0 + t * (x1 - x0), y0 + t * (y1 - y0)])
    return np.vstack(out)


def scan_of(segs: np.ndarray, pose, n: int, noise: float, rng) -> np.ndarray:
    a = 2.0 * math.pi * np.arange(n) / n
    r = cast_rays(segs, pose[:2], pose[2] + a)
    keep = np.isfinite(r)
    r = r[keep] + noise * rng.standard_normal(int(keep.sum()))
    return np.c_[r * np.cos(a[keep]), r * np.sin(a[keep])]


@pytest.fixture(scope="module")
def room():
    segs = big_room()
    return segs, CorrelativeMatcher(sample(segs, 0.02), resolution=RES, sigma=0.05, margin=0.2)


def candidate_score(m: CorrelativeMatcher, scan: np.ndarray, centre, res: CorrelativeResult) -> float:
    """The result's candidate scored independently: heading index and cell offsets from the
    pose, points rotated, floored into cells, shifted, looked up in the field."""
    a = round((res.pose[0] - centre[0]) / m.resolution)
    b = round((res.pose[1] - centre[1]) / m.resolution)
    k = round(wrap_angle(res.pose[2] - centre[2]) / res.angular_step)
    assert abs(a) <= res.linear_cells and abs(b) <= res.linear_cells
    th = centre[2] + k * res.angular_step
    c, s = math.cos(th), math.sin(th)
    x = c * scan[:, 0] - s * scan[:, 1] + centre[0]
    y = s * scan[:, 0] + c * scan[:, 1] + centre[1]
    j = np.floor((x - m.origin[0]) / m.resolution).astype(np.int64) + a
    i = np.floor((y - m.origin[1]) / m.resolution).astype(np.int64) + b
    rows, cols = m.shape
    inside = (i >= 0) & (j >= 0) & (i < rows) & (j < cols)
    cells = (m.field * 65535.0).round().astype(np.int64)
    return float(cells[i[inside], j[inside]].sum()) / (len(scan) * 65535.0)


def brute_field(points: np.ndarray, shape, origin, res: float, sigma: float) -> np.ndarray:
    rows, cols = shape
    cx = origin[0] + (np.arange(cols) + 0.5) * res
    cy = origin[1] + (np.arange(rows) + 0.5) * res
    X, Y = np.meshgrid(cx, cy)
    d2 = ((X[..., None] - points[:, 0]) ** 2 + (Y[..., None] - points[:, 1]) ** 2).min(axis=-1)
    return np.where(d2 <= 9 * sigma**2, np.exp(-d2 / (2 * sigma**2)), 0.0)


def test_lazy_submodule():
    assert lidarmap.correlative.CorrelativeMatcher is CorrelativeMatcher


def test_field_equals_brute_force():
    rng = np.random.default_rng(2)
    pts = rng.uniform([-0.7, -0.4], [0.8, 0.5], size=(30, 2))
    for sigma in (0.03, 0.07):
        m = CorrelativeMatcher(pts, resolution=RES, sigma=sigma, margin=0.25)
        ref = brute_field(pts, m.shape, m.origin, RES, sigma)
        np.testing.assert_allclose(m.field, ref, atol=1.0 / 65535 + 1e-12)
        assert (ref > 0).sum() > 100 and (ref == 0).sum() > 100  # both sides of the 3-sigma cut
        x0, y0 = m.origin
        assert x0 <= pts[:, 0].min() - 0.25 and y0 <= pts[:, 1].min() - 0.25
        assert x0 + m.shape[1] * RES >= pts[:, 0].max() + 0.25
        assert abs(x0 / RES - round(x0 / RES)) < 1e-9  # cell edges on multiples of the resolution
    # Defaults: sigma = one cell, margin = 3 sigma.
    m = CorrelativeMatcher(pts)
    assert m.sigma == RES and m.resolution == RES
    assert m.origin[0] <= pts[:, 0].min() - 3 * RES


def test_levels_are_window_maxima():
    rng = np.random.default_rng(4)
    m = CorrelativeMatcher(rng.uniform(0, 0.8, size=(10, 2)), resolution=RES, sigma=0.04, margin=0.1)
    f = m._grid.cells.astype(np.int64)
    rows, cols = f.shape
    for h in (1, 2, 3):
        w = 2**h
        pad, level = m._grid.level(h)
        assert pad == w - 1 and level.shape == (rows + w - 1, cols + w - 1)
        padded = np.zeros((rows + 2 * (w - 1), cols + 2 * (w - 1)), np.int64)
        padded[w - 1 : w - 1 + rows, w - 1 : w - 1 + cols] = f
        ref = np.zeros(level.shape, np.int64)
        for di in range(w):
            for dj in range(w):
                ref = np.maximum(ref, padded[di : di + level.shape[0], dj : dj + level.shape[1]])
        np.testing.assert_array_equal(level, ref)


def test_branch_and_bound_equals_exhaustive(room):
    segs, m = room
    rng = np.random.default_rng(7)
    same_pose = 0
    for seed in range(40):
        truth = np.array([rng.uniform(-3, 3), rng.uniform(-2.5, 2.5), rng.uniform(-math.pi, math.pi)])
        scan = scan_of(segs, truth, 30 + 25 * (seed % 4), 0.01, rng)
        centre = truth + rng.uniform(-0.4, 0.4, 3)
        kw = dict(
            angular_step=0.02, min_score=0.3 if seed % 5 == 4 else 0.0, depth=None if seed % 3 == 0 else 1 + seed % 4
        )
        lw, aw = RES * (seed % 6), 0.02 + 0.03 * (seed % 3)
        bb = m.match(scan, centre, lw, aw, **kw)
        ex = m.match(scan, centre, lw, aw, exhaustive=True, **kw)
        assert bb.found == ex.found
        assert bb.score == ex.score  # exactly: the bounds are integer sums
        assert ex.candidates == (2 * ex.linear_cells + 1) ** 2 * ex.headings
        if ex.found:
            assert candidate_score(m, scan, centre, bb) == bb.score
            assert candidate_score(m, scan, centre, ex) == ex.score
            same_pose += bool(np.array_equal(bb.pose, ex.pose))
        else:
            np.testing.assert_array_equal(bb.pose, centre)
    assert same_pose > 20


def test_finds_scan_far_from_the_centre(room):
    segs, m = room
    rng = np.random.default_rng(11)
    for truth in ([0.7, -1.2, 0.4], [-2.6, 1.9, -2.5]):
        truth = np.array(truth)
        scan = scan_of(segs, truth, 360, 0.01, rng)
        # The centre 1.5 m and 60 degrees off.
        centre = truth + [1.5 * math.cos(2.0), 1.5 * math.sin(2.0), -math.pi / 3]
        r = m.match(scan, centre, 1.7, 1.2)
        assert r.found and r.score > 0.5
        assert np.all(np.abs(r.pose[:2] - truth[:2]) <= RES)
        assert abs(wrap_angle(r.pose[2] - truth[2])) <= r.angular_step
        assert r.angular_step == pytest.approx(1.2 / ((r.headings - 1) // 2))
        assert r.angular_step <= default_angular_step(RES, float(np.hypot(*scan.T).max())) + 1e-15
        assert r.candidates < (2 * r.linear_cells + 1) ** 2 * r.headings / 20


def test_lost_robot_with_forty_points(room):
    segs, m = room
    rng = np.random.default_rng(13)
    truth = np.array([-0.8, -1.4, 2.2])
    scan = scan_of(segs, truth, 40, 0.01, rng)
    assert len(scan) == 40
    r = m.match(scan, [0.0, 0.0, 0.0], 3.0, math.pi)
    assert r.found
    assert np.all(np.abs(r.pose[:2] - truth[:2]) <= RES)
    assert abs(wrap_angle(r.pose[2] - truth[2])) <= r.angular_step
    assert r.headings == math.ceil(2 * math.pi / default_angular_step(RES, float(np.hypot(*scan.T).max())) - 1e-9)


def test_straight_wall_leaves_the_along_wall_shift():
    wall = np.c_[np.linspace(-5, 5, 1001), np.zeros(1001)]
    m = CorrelativeMatcher(wall, resolution=RES, sigma=0.05)
    scan = np.c_[np.linspace(-1.5, 1.5, 61) + 0.013, -np.ones(61)]  # seen from (x, 1.0, 0)
    for centre in ([0.3, 1.22, 0.1], [-0.4, 0.81, -0.17]):
        r = m.match(scan, centre, 0.6, 0.3)  # the automatic step: about one cell at the scan's ends
        ex = m.match(scan, centre, 0.6, 0.3, exhaustive=True)
        assert r.score == ex.score
        assert abs(r.pose[1] - 1.0) <= RES and abs(wrap_angle(r.pose[2])) <= r.angular_step
        shifted = r.pose + [0.3, 0.0, 0.0]
        assert m.score(scan, shifted) == pytest.approx(r.score, abs=1e-3)


def test_probability_image_agrees_with_points():
    ox, oy, sigma = -1.0, -0.5, 0.06
    image = np.full((30, 44), 0.5)
    image[5, 3:40] = 0.9
    image[5:27, 20] = 0.7
    image[25, 30] = 0.6  # below the occupied threshold
    m = CorrelativeMatcher.from_probability(image, RES, (ox, oy), sigma=sigma)
    assert m.shape == image.shape and m.origin == (ox, oy)
    ii, jj = np.nonzero(image >= 0.65)
    centres = np.c_[ox + (jj + 0.5) * RES, oy + (ii + 0.5) * RES]
    ref = brute_field(centres, image.shape, (ox, oy), RES, sigma)
    np.testing.assert_allclose(m.field, ref, atol=1.0 / 65535 + 1e-12)
    assert m.field[25, 30] == 0.0


def test_matches_against_a_saved_occupancy_map(room, tmp_path):
    segs, _ = room
    rng = np.random.default_rng(17)
    grid = OccupancyGrid(size=9.0, resolution=RES)
    for pose in ([0.0, 0.0, 0.0], [2.0, -1.5, 1.0], [-2.5, 1.5, -2.0], [3.0, 0.0, 2.5]):
        grid.insert(np.array(pose), scan_of(segs, np.array(pose), 720, 0.005, rng))
    saved = OccupancyGrid.load(grid.save(tmp_path / "room.yaml"))
    m = CorrelativeMatcher.from_probability(saved.probability(), saved.resolution, saved.origin)
    truth = np.array([1.1, 0.4, -0.7])
    scan = scan_of(segs, truth, 360, 0.01, rng)
    r = m.match(scan, truth + [0.9, -0.8, 0.5], 1.5, 1.0)
    assert r.found
    assert np.all(np.abs(r.pose[:2] - truth[:2]) <= 1.5 * RES)
    assert abs(wrap_angle(r.pose[2] - truth[2])) <= 2 * r.angular_step


def test_threads_share_one_matcher(room):
    segs, _ = room
    m = CorrelativeMatcher(sample(segs, 0.02), resolution=RES, sigma=0.05, margin=0.2)  # levels not built yet
    rng = np.random.default_rng(19)
    truths = [np.array(t) for t in ([0.5, 0.5, 0.3], [-2, -1, -1], [2, -2, 2], [-3, 2, 0])]
    scans = [scan_of(segs, t, 120, 0.01, rng) for t in truths]
    ref = [
        CorrelativeMatcher(sample(segs, 0.02), resolution=RES, sigma=0.05, margin=0.2).match(s, t, 0.4, 0.3)
        for s, t in zip(scans, truths)
    ]
    with ThreadPoolExecutor(4) as pool:
        out = list(pool.map(lambda k: m.match(scans[k % 4], truths[k % 4], 0.4, 0.3), range(12)))
    for k, r in enumerate(out):
        assert r.score == ref[k % 4].score and np.array_equal(r.pose, ref[k % 4].pose)


def test_min_score(room):
    segs, m = room
    truth = np.array([0.4, 0.3, 0.2])
    scan = scan_of(segs, truth, 180, 0.0, np.random.default_rng(0))
    best = m.match(scan, truth, 0.3, 0.1)
    above = m.match(scan, truth, 0.3, 0.1, min_score=min(1.0, best.score + 1e-3))
    assert not above.found and above.score == 0.0
    np.testing.assert_array_equal(above.pose, truth)
    assert m.match(scan, truth, 0.3, 0.1, min_score=best.score).found


def test_invalid_input_raises_clear_errors(room):
    _, m = room
    pts = np.array([[0.0, 0.0], [1.0, 0.0]])
    bad = pts.copy()
    bad[1, 0] = np.nan
    with pytest.raises(ValueError, match="resolution"):
        CorrelativeMatcher(pts, resolution=0.0)
    with pytest.raises(ValueError, match="sigma"):
        CorrelativeMatcher(pts, sigma=-1.0)
    with pytest.raises(ValueError, match="margin"):
        CorrelativeMatcher(pts, margin=-0.1)
    with pytest.raises(ValueError, match="points"):
        CorrelativeMatcher(bad)
    with pytest.raises(ValueError, match="points"):
        CorrelativeMatcher(np.zeros((0, 2)))
    with pytest.raises(ValueError, match="points"):
        CorrelativeMatcher(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="cap"):
        CorrelativeMatcher([[0.0, 0.0], [300.0, 300.0]])
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        CorrelativeMatcher.from_probability(np.full((3, 3), 1.5), RES, (0, 0))
    with pytest.raises(ValueError, match="finite"):
        CorrelativeMatcher.from_probability(np.full((3, 3), np.nan), RES, (0, 0))
    with pytest.raises(ValueError, match="origin"):
        CorrelativeMatcher.from_probability(np.zeros((3, 3)), RES, (0, np.inf))
    with pytest.raises(ValueError, match="image"):
        CorrelativeMatcher.from_probability(np.zeros(3), RES, (0, 0))
    with pytest.raises(ValueError, match="occupied"):
        CorrelativeMatcher.from_probability(np.zeros((3, 3)), RES, (0, 0), occupied=0.0)
    with pytest.raises(ValueError, match="scan"):
        m.match(bad, [0, 0, 0], 0.1, 0.1)
    with pytest.raises(ValueError, match="scan"):
        m.match(np.zeros((0, 2)), [0, 0, 0], 0.1, 0.1)
    with pytest.raises(ValueError, match="centre"):
        m.match(pts, [0, np.nan, 0], 0.1, 0.1)
    with pytest.raises(ValueError, match="linear_window"):
        m.match(pts, [0, 0, 0], -0.1, 0.1)
    with pytest.raises(ValueError, match="angular_window"):
        m.match(pts, [0, 0, 0], 0.1, math.inf)
    with pytest.raises(ValueError, match="angular_step"):
        m.match(pts, [0, 0, 0], 0.1, 0.1, angular_step=0.0)
    with pytest.raises(ValueError, match="min_score"):
        m.match(pts, [0, 0, 0], 0.1, 0.1, min_score=2.0)
    with pytest.raises(ValueError, match="depth"):
        m.match(pts, [0, 0, 0], 0.1, 0.1, depth=0)
    with pytest.raises(ValueError, match="cap"):
        m.match(pts, [0, 0, 0], 1000.0, 0.1)
    with pytest.raises(ValueError, match="headings"):
        m.match(pts, [0, 0, 0], 0.1, 3.0, angular_step=1e-9)
    with pytest.raises(TypeError, match="linear_window"):
        m.match(pts, [0, 0, 0], "wide", 0.1)
    with pytest.raises(ValueError, match="pose"):
        m.score(pts, [0, 0])
