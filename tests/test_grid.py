"""The occupancy grid against the thesis's pure-Python loop (PyPI bresenham), its zero-copy
view, eq. 16, the ROS map_server files and every kind of bad input."""

from __future__ import annotations

import math
import threading
import time

import numpy as np
import pytest
import yaml
from bresenham import bresenham

import lidarmap
from lidarmap import OccupancyGrid
from lidarmap._validate import as_points
from lidarmap.grid import bresenham_line

from thesis_grid import thesis_insert

L_OCC, L_FREE = math.log(0.6 / 0.4), math.log(0.4 / 0.6)


def random_scan(rng, n, r_min, r_max):
    r = rng.uniform(r_min, r_max, n)
    a = rng.uniform(-np.pi, np.pi, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


def room_scan(pose, n=300, radius=1.6, rng=None):
    """Hits on a circle of `radius` m around the map origin, seen from `pose` (sensor frame)."""
    a = rng.uniform(-np.pi, np.pi, n)
    world = np.column_stack([radius * np.cos(a), radius * np.sin(a)])
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    d = world - [x, y]
    return np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]])


@pytest.mark.parametrize("resolution", [0.04, 0.01])
def test_identical_log_odds_to_the_thesis_loop(resolution):
    rng = np.random.default_rng(32)
    grid = OccupancyGrid(4.0, resolution)
    n = round(4.0 / resolution)
    ref = np.zeros((n, n))
    per_scan = 300 if resolution > 0.02 else 120  # keep the Python loop to a second
    # Poses inside, near the edges and outside the grid; rays up to 3 m, many leaving it.
    for k in range(8):
        pose = (rng.uniform(-2.3, 2.3), rng.uniform(-2.3, 2.3), rng.uniform(-np.pi, np.pi))
        pts = room_scan(pose, per_scan, rng=rng) if k % 2 else random_scan(rng, per_scan, 0.05, 3.0)
        grid.insert(pose, pts)
        thesis_insert(ref, 4.0, resolution, pose, pts)
    assert np.array_equal(grid.log_odds, ref)
    assert (ref > L_OCC).sum() > 20 and (ref < 3 * L_FREE).sum() > 100  # repeated updates of both kinds


def test_the_benchmarks_plain_loop_gives_the_thesis_cells():
    """bench_grid.py times the insert against _core.insert_plain: it must update the same
    cells with the same values as the thesis's loop (rays leaving the grid included)."""
    from lidarmap import _core

    rng = np.random.default_rng(5)
    poses, scans = [], []
    for k in range(6):
        poses.append((rng.uniform(-2.3, 2.3), rng.uniform(-2.3, 2.3), rng.uniform(-np.pi, np.pi)))
        scans.append(
            np.ascontiguousarray(room_scan(poses[-1], 200, rng=rng) if k % 2 else random_scan(rng, 200, 0.05, 3.0))
        )
    ref = np.zeros((100, 100))
    for pose, pts in zip(poses, scans):
        thesis_insert(ref, 4.0, 0.04, pose, pts)
    buf = np.zeros((100, 100))
    seconds = _core.insert_plain(buf, -2.0, -2.0, 0.04, np.array(poses), scans, L_OCC, L_FREE, 10.0)
    assert seconds >= 0.0
    assert np.array_equal(buf, ref) and np.count_nonzero(ref) > 500


def test_bresenham_cells_are_the_packages():
    rng = np.random.default_rng(1)
    for i0, j0, i1, j1 in rng.integers(-60, 60, size=(2000, 4)).tolist():
        assert bresenham_line(i0, j0, i1, j1).tolist() == [list(c) for c in bresenham(i0, j0, i1, j1)]


def test_cell_is_equation_32():
    g = OccupancyGrid(4.0, 0.04)
    rng = np.random.default_rng(2)
    for x, y in rng.uniform(-1.999, 1.999, size=(500, 2)).tolist():
        assert g.cell(x, y) == (math.floor((y + 2.0) / 0.04), math.floor((x + 2.0) / 0.04))
    assert g.cell(0.0, 0.0) == (50, 50)
    assert g.cell(2.0, 0.0) is None and g.cell(0.0, -2.01) is None
    assert g.shape == (100, 100) and g.origin == (-2.0, -2.0) and g.extent == (-2.0, 2.0, -2.0, 2.0)
    assert OccupancyGrid(1.0, 0.3 / 3).shape == (10, 10)  # 9.999999999999998 cells round to 10


def test_log_odds_is_a_view_of_the_cpp_buffer():
    g = OccupancyGrid(1.0, 0.1)
    v1, v2 = g.log_odds, g.log_odds
    assert np.shares_memory(v1, v2)
    assert not v1.flags.owndata and v1.base is not None and v1.flags.c_contiguous
    v1[3, 4] = 2.0  # a write through the view is the map's
    assert g.probability()[3, 4] == pytest.approx(1 - 1 / (1 + math.e**2), abs=1e-15)
    g.insert((0.0, 0.0, 0.0), [[0.22, 0.03]])  # and an insert shows in an old view
    assert v2[5, 7] == L_OCC and v2[5, 6] == L_FREE
    del g  # the view keeps the buffer alive
    assert v1[5, 7] == L_OCC


def test_points_cross_without_a_copy():
    pts = np.zeros((5, 2))
    assert as_points(pts, "points") is pts
    assert as_points(np.asfortranarray(np.ones((5, 2))), "points").flags.c_contiguous
    core = OccupancyGrid(1.0, 0.1)._g  # the binding maps C-contiguous float64 only, never copies
    core.insert(np.zeros(3), pts)
    for other in (np.asfortranarray(np.ones((5, 2))), np.ones((5, 2), dtype=np.float32)):
        with pytest.raises(TypeError):
            core.insert(np.zeros(3), other)


def test_probability_is_equation_16():
    g = OccupancyGrid(0.2, 0.1)
    l = np.array([[0.0, 10.0], [-10.0, L_OCC]])
    g.log_odds[:] = l
    np.testing.assert_allclose(g.probability(), 1 - 1 / (1 + np.exp(l)), rtol=0, atol=1e-15)
    assert g.probability()[0, 0] == 0.5 and g.probability()[1, 1] == pytest.approx(0.6, abs=1e-15)


def test_clamp_at_every_addition():
    g = OccupancyGrid(1.0, 0.1, clamp=1.0)
    for _ in range(10):
        g.insert((0, 0, 0), [[0.31, 0.02]])
    assert g.log_odds[5, 8] == 1.0 and g.log_odds[5, 6] == -1.0
    g.insert((0, 0, 0), [[0.45, 0.02]])  # crosses the clamped hit cell once
    assert g.log_odds[5, 8] == 1.0 + L_FREE


def test_decay_is_the_thesis_attenuation():
    g = OccupancyGrid(0.3, 0.1)
    l = np.array([[1.0, -1.0, 0.01], [-0.01, 0.0, 5.0], [-5.0, 0.02, -0.02]])
    g.log_odds[:] = l
    g.decay(0.02)

    def atenuacao(v, taxa=0.02):  # the thesis's function, cell by cell
        return max(0.0, v - taxa) if v > 0 else (min(0.0, v + taxa) if v < 0 else v)

    np.testing.assert_array_equal(g.log_odds, np.vectorize(atenuacao)(l))


def test_insert_ranges_hits_and_free_beams():
    pose = (0.3, -0.2, 0.7)
    rng = np.random.default_rng(4)
    angles = rng.uniform(-np.pi, np.pi, 200)
    ranges = rng.uniform(0.05, 1.1, 200)
    a, b = OccupancyGrid(4.0, 0.04), OccupancyGrid(4.0, 0.04)
    a.insert_ranges(pose, ranges, angles, 1.2)
    b.insert(pose, [[r * math.cos(t), r * math.sin(t)] for r, t in zip(ranges, angles)])  # eq. 26, libm as C++
    assert np.array_equal(a.log_odds, b.log_odds)

    # No return (0, NaN, inf) or >= max_range: the beam's cells out to max_range, the last
    # included, are cleared once; nothing is hit.
    g = OccupancyGrid(4.0, 0.04)
    g.insert_ranges((0.02, 0.02, 0.0), [0.0, np.nan, np.inf, 1.5], [0.0, np.pi / 2, -np.pi / 2, np.pi], 1.0)
    expect = np.zeros((100, 100))
    for i1, j1 in [(50, 75), (75, 50), (25, 50), (50, 25)]:
        for i, j in bresenham(50, 50, i1, j1):
            expect[i, j] = L_FREE
    expect[50, 50] = max(-10, 4 * L_FREE)
    np.testing.assert_allclose(g.log_odds, expect, rtol=0, atol=1e-15)
    assert g.log_odds.max() == 0.0


def test_rays_leaving_the_grid_and_a_sensor_outside_it_are_clipped():
    g = OccupancyGrid(1.0, 0.1)
    ref = np.zeros((10, 10))
    pts = np.array([[1e3, 3.0], [-2.0, -1e2], [0.1, 0.1], [40.0, -40.0]])
    for pose in [(0.0, 0.0, 0.3), (5.0, -7.0, 1.0), (-0.6, 0.2, -2.0)]:
        g.insert(pose, pts)
        thesis_insert(ref, 1.0, 0.1, pose, pts)
    assert np.array_equal(g.log_odds, ref)


def test_growable_grid_keeps_earlier_cells_and_refuses_beyond_max_size():
    rng = np.random.default_rng(6)
    g = OccupancyGrid(1.0, 0.04, growable=True, max_size=8.0)
    first = random_scan(rng, 200, 0.1, 0.45)
    g.insert((0.0, 0.0, 0.1), first)
    assert g.shape == (25, 25)
    before, view, origin = g.log_odds.copy(), g.log_odds, g.origin
    g.insert((2.5, 2.5, -1.0), random_scan(rng, 200, 0.1, 0.5))
    assert g.shape[0] > 25 and g.shape[1] > 25
    di, dj = (origin[1] - g.origin[1]) / 0.04, (origin[0] - g.origin[0]) / 0.04
    assert di == pytest.approx(round(di), abs=1e-9) and dj == pytest.approx(round(dj), abs=1e-9)
    np.testing.assert_array_equal(g.log_odds[round(di) : round(di) + 25, round(dj) : round(dj) + 25], before)
    np.testing.assert_array_equal(view, before)  # an old view stays valid, showing the map before growth
    assert g.cell(2.5, 2.5) is not None
    snapshot = g.log_odds.copy()
    with pytest.raises(ValueError, match="max_size"):
        g.insert((0, 0, 0), [[9.0, 0.0]])
    np.testing.assert_array_equal(g.log_odds, snapshot)


def test_save_writes_map_server_pixels_with_the_top_row_first(tmp_path):
    g = OccupancyGrid(0.4, 0.1)  # 4 x 4
    occ_edge = math.log(0.65 / 0.35)
    free_edge = math.log(0.196 / 0.804)
    g.log_odds[:] = np.array(
        [
            [5.0, 0.0, occ_edge + 1e-9, occ_edge - 1e-6],  # row 0: bottom of the map (y in [-0.2, -0.1))
            [-5.0, 0.0, free_edge - 1e-9, free_edge + 1e-6],
            [0.0, 0.0, 0.0, 0.0],
            [-5.0, 0.0, 0.0, 10.0],  # row 3: top of the map
        ]
    )
    yml = g.save(tmp_path / "map")
    raw = (tmp_path / "map.pgm").read_bytes()
    header = raw.split(maxsplit=4)
    assert header[:4] == [b"P5", b"4", b"4", b"255"]
    pixels = np.frombuffer(raw[-16:], dtype=np.uint8).reshape(4, 4)
    np.testing.assert_array_equal(
        pixels,
        [
            [254, 205, 205, 0],  # PGM row 0 = map row 3
            [205, 205, 205, 205],
            [254, 205, 254, 205],
            [0, 205, 0, 205],  # PGM row 3 = map row 0
        ],
    )
    meta = yaml.safe_load(yml.read_text())
    assert meta == {
        "image": "map.pgm",
        "mode": "trinary",
        "resolution": 0.1,
        "origin": [-0.2, -0.2, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
    }


def test_save_load_round_trip(tmp_path):
    rng = np.random.default_rng(8)
    g = OccupancyGrid(1.0, 0.04, growable=True)
    for pose in [(0.0, 0.0, 0.0), (0.9, 0.2, 1.0)]:
        for _ in range(3):
            g.insert(pose, room_scan(pose, radius=0.8, rng=rng))
    assert g.shape[0] != g.shape[1] or g.origin != (-0.5, -0.5)  # a grown, shifted map
    yml = g.save(tmp_path / "grown.yaml")
    h = OccupancyGrid.load(yml)
    assert h.shape == g.shape and h.resolution == g.resolution
    assert h.origin == pytest.approx(g.origin, abs=1e-12)
    p = g.probability()
    q = h.probability()
    np.testing.assert_array_equal(p > 0.65, q > 0.65)
    np.testing.assert_array_equal(p < 0.196, q < 0.196)
    assert set(np.unique(h.log_odds)) <= {-10.0, 0.0, 10.0}  # quantised: +-clamp or unknown
    assert (p > 0.65).any() and (p < 0.196).any()
    yml2 = h.save(tmp_path / "again")
    assert (tmp_path / "again.pgm").read_bytes() == (tmp_path / "grown.pgm").read_bytes()
    assert yaml.safe_load(yml2.read_text())["origin"] == yaml.safe_load(yml.read_text())["origin"]


def test_load_refuses_what_it_cannot_read(tmp_path):
    g = OccupancyGrid(0.4, 0.1)
    yml = g.save(tmp_path / "m")
    meta = yaml.safe_load(yml.read_text())
    for key, value, match in [("mode", "scale", "trinary"), ("origin", [0.0, 0.0, 0.5], "origin")]:
        bad = dict(meta, **{key: value})
        path = tmp_path / f"bad_{key}.yaml"
        path.write_text(yaml.safe_dump(bad))
        with pytest.raises(ValueError, match=match):
            OccupancyGrid.load(path)
    (tmp_path / "empty.yaml").write_text("resolution: 0.1\n")
    with pytest.raises(ValueError, match="image"):
        OccupancyGrid.load(tmp_path / "empty.yaml")


def test_the_gil_is_released_during_an_update():
    g = OccupancyGrid(4.0, 0.01)
    rng = np.random.default_rng(9)
    # A scan big enough to keep the grid busy for a while on this machine: grown until one
    # insert takes over 20 ms (a fixed size took 19 ms on one machine, 40 on another).
    n = 60000
    while True:
        pts = random_scan(rng, n, 1.9, 2.0)
        t0 = time.perf_counter()
        g.insert((0, 0, 0), pts)
        duration = time.perf_counter() - t0
        if duration > 0.02 or n >= 60000 * 64:
            break
        n *= 2
    assert duration > 0.02, "the scan must keep the grid busy for a while"
    stamps = []
    worker = threading.Thread(target=g.insert, args=((0, 0, 0), pts))
    worker.start()
    while worker.is_alive():
        stamps.append(time.perf_counter())
    worker.join()
    gaps = np.diff(stamps) if len(stamps) > 1 else np.array([duration])
    assert len(stamps) > 100 and gaps.max() < 0.5 * duration  # this thread kept running


# ---------------------------------------------------------------- bad input
@pytest.mark.parametrize(
    "kwargs, exc, match",
    [
        (dict(size=0.0), ValueError, "size"),
        (dict(size=-4.0), ValueError, "size"),
        (dict(size=float("nan")), ValueError, "size"),
        (dict(resolution=0.0), ValueError, "resolution"),
        (dict(resolution=-0.04), ValueError, "resolution"),
        (dict(resolution=0.03), ValueError, "whole number of cells"),
        (dict(size=1000.0, resolution=0.001), ValueError, "too large"),
        (dict(size="4"), TypeError, "size"),
        (dict(p_occ=0.5), ValueError, "p_occ"),
        (dict(p_occ=1.0), ValueError, "p_occ"),
        (dict(p_occ=0.3), ValueError, "p_occ"),
        (dict(p_free=0.0), ValueError, "p_free"),
        (dict(p_free=0.5), ValueError, "p_free"),
        (dict(p_free=0.7), ValueError, "p_free"),
        (dict(clamp=0.0), ValueError, "clamp"),
        (dict(clamp=float("inf")), ValueError, "clamp"),
        (dict(growable=True, max_size=2.0), ValueError, "max_size"),
        (dict(growable=True, max_size=-1.0), ValueError, "max_size"),
        (dict(growable="yes"), TypeError, "growable"),
    ],
)
def test_bad_construction(kwargs, exc, match):
    with pytest.raises(exc, match=match):
        OccupancyGrid(**kwargs)


@pytest.mark.parametrize(
    "points, exc, match",
    [
        (np.zeros((4, 3)), ValueError, r"points.*\(N, 2\)"),
        (np.zeros(4), ValueError, "points"),
        (np.array([[1, 2], ["a", "b"]], dtype=object), TypeError, "points"),
        (np.array([["a", "b"]]), TypeError, "points"),
        (np.array([[0.1, np.nan]]), ValueError, "points.*NaN"),
        (np.array([[np.inf, 0.1]]), ValueError, "points.*NaN or inf"),
        (np.array([[1e300, 0.0]]), ValueError, "points.*too far"),
    ],
)
def test_bad_points(points, exc, match):
    g = OccupancyGrid(1.0, 0.1)
    with pytest.raises(exc, match=match):
        g.insert((0, 0, 0), points)
    assert not g.log_odds.any()


def test_other_layouts_and_dtypes_give_the_same_map():
    rng = np.random.default_rng(10)
    pts = random_scan(rng, 100, 0.1, 1.5)
    ref = OccupancyGrid(2.0, 0.04)
    ref.insert((0.1, 0.2, 0.3), pts)
    strided = np.column_stack([pts, pts[:, :1]])[:, :2]  # a non-contiguous view
    for variant in [np.asfortranarray(pts), pts.tolist(), strided]:
        g = OccupancyGrid(2.0, 0.04)
        g.insert((0.1, 0.2, 0.3), variant)
        np.testing.assert_array_equal(g.log_odds, ref.log_odds)
    ints = OccupancyGrid(4.0, 0.04)
    ints.insert((0, 0, 0), np.array([[1, 1]], dtype=np.int32))
    assert ints.log_odds[ints.cell(1.0, 1.0)] == L_OCC
    g = OccupancyGrid(2.0, 0.04)
    g.insert((0, 0, 0), np.zeros((0, 2)))  # an empty scan changes nothing
    g.insert((0, 0, 0), [])
    assert not g.log_odds.any()


@pytest.mark.parametrize(
    "call, exc, match",
    [
        (lambda g: g.insert((0, 0), [[0.1, 0.1]]), ValueError, "pose"),
        (lambda g: g.insert((0, 0, np.nan), [[0.1, 0.1]]), ValueError, "pose"),
        (lambda g: g.insert_ranges((0, 0, 0), [0.5, 0.5], [0.0], 1.0), ValueError, "same length"),
        (lambda g: g.insert_ranges((0, 0, 0), [-0.5], [0.0], 1.0), ValueError, "ranges"),
        (lambda g: g.insert_ranges((0, 0, 0), [0.5], [np.nan], 1.0), ValueError, "angles"),
        (lambda g: g.insert_ranges((0, 0, 0), [[0.5]], [[0.0]], 1.0), ValueError, "ranges"),
        (lambda g: g.insert_ranges((0, 0, 0), ["a"], [0.0], 1.0), TypeError, "ranges"),
        (lambda g: g.insert_ranges((0, 0, 0), [0.5], [0.0], 0.0), ValueError, "max_range"),
        (lambda g: g.insert_ranges((0, 0, 0), [0.5], [0.0], np.inf), ValueError, "max_range"),
        (lambda g: g.decay(-0.1), ValueError, "amount"),
        (lambda g: g.decay(np.nan), ValueError, "amount"),
        (lambda g: g.cell(np.nan, 0.0), ValueError, "x"),
        (lambda g: g.cell(0.0, "1"), TypeError, "y"),
    ],
)
def test_bad_calls(call, exc, match):
    g = OccupancyGrid(1.0, 0.1)
    with pytest.raises(exc, match=match):
        call(g)
    assert not g.log_odds.any()


def test_exported():
    assert lidarmap.OccupancyGrid is OccupancyGrid and "OccupancyGrid" in lidarmap.__all__


def test_center_moves_the_grid_by_whole_cells():
    g = OccupancyGrid(4.0, 0.04, center=(10.013, -3.0))
    assert g.shape == (100, 100)
    assert g.origin == pytest.approx((10.0 - 2.0, -3.0 - 2.0))
    assert g.cell(10.0, -3.0) == (50, 50)
    with pytest.raises(ValueError, match="center"):
        OccupancyGrid(4.0, 0.04, center=(np.nan, 0.0))


# ---------------------------------------------------------------- growable (tiled) grid
TILE = OccupancyGrid.TILE_SIDE  # 64 cells a side


def sparse_insert(ref: dict, anchor: float, cell: float, pose, points) -> None:
    """The thesis's loop (PyPI bresenham, eq. 2/3 and 32 with math.floor) into an unbounded
    sparse map {(i, j): log-odds} whose cell (0, 0) has its corner at (anchor, anchor)."""
    x, y, theta = (float(v) for v in pose)
    c, s = math.cos(theta), math.sin(theta)

    def index(v):
        return math.floor((v - anchor) / cell)

    i_s, j_s = index(y), index(x)
    for xl, yl in np.asarray(points, dtype=float).tolist():
        line = list(bresenham(i_s, j_s, index(xl * s + yl * c + y), index(xl * c - yl * s + x)))
        for k, ij in enumerate(line):
            inc = L_OCC if k == len(line) - 1 else L_FREE
            ref[ij] = max(-10.0, min(10.0, ref.get(ij, 0.0) + inc))


def scan_tiles(anchor: float, cell: float, pose, points) -> set:
    """The tiles (64 x 64 cells from the anchor's cell 0) of every cell of the scan's rays."""
    x, y, theta = (float(v) for v in pose)
    c, s = math.cos(theta), math.sin(theta)
    out = set()
    i_s, j_s = math.floor((y - anchor) / cell), math.floor((x - anchor) / cell)
    for xl, yl in np.asarray(points, dtype=float).tolist():
        i1, j1 = math.floor((xl * s + yl * c + y - anchor) / cell), math.floor((xl * c - yl * s + x - anchor) / cell)
        out.update((i // TILE, j // TILE) for i, j in bresenham(i_s, j_s, i1, j1))
    return out


def test_growable_grid_is_tiled_and_equals_an_unbounded_thesis_loop():
    # Negative coordinates, sensors far from the initial square, rays across many tile
    # borders (64 cells of 4 cm: 2.56 m tiles).
    rng = np.random.default_rng(40)
    g = OccupancyGrid(1.0, 0.04, growable=True)
    assert g.max_size == math.inf and g.tile_count == 0 and g.memory_bytes < 1024
    ref: dict = {}
    for k in range(10):
        pose = (rng.uniform(-25, 15), rng.uniform(-15, 10), rng.uniform(-np.pi, np.pi))
        pts = random_scan(rng, 120, 0.1, 7.0)
        g.insert(pose, pts)
        sparse_insert(ref, -0.5, 0.04, pose, pts)
    i0 = round((g.origin[1] + 0.5) / 0.04)
    j0 = round((g.origin[0] + 0.5) / 0.04)
    assert i0 < -100 and j0 < -100  # far into negative cells and tiles
    expect = np.zeros(g.shape)
    for (i, j), v in ref.items():
        expect[i - i0, j - j0] = v
    got = g.log_odds
    assert np.array_equal(got, expect)
    # The box is that of the cells updated (and the initial square): nothing more.
    rows = np.nonzero(expect.any(axis=1))[0]
    cols = np.nonzero(expect.any(axis=0))[0]
    assert (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1) == g.observed_box() == (0, g.shape[0], 0, g.shape[1])
    np.testing.assert_allclose(g.probability(), 1 - 1 / (1 + np.exp(expect)), rtol=0, atol=1e-15)
    # Copies, not views: a write raises rather than being lost.
    assert not got.flags.writeable
    with pytest.raises(ValueError):
        got[0, 0] = 1.0


def test_tiled_and_dense_grids_give_identical_cells():
    rng = np.random.default_rng(41)
    dense = OccupancyGrid._from_geometry(400, 400, 0.04, (-8.0, -8.0))
    tiled = OccupancyGrid._from_geometry(1, 1, 0.04, (-8.0, -8.0), growable=True)
    for k in range(12):
        pose = (rng.uniform(-4, 4), rng.uniform(-4, 4), rng.uniform(-np.pi, np.pi))
        pts = random_scan(rng, 300, 0.1, 3.9)
        dense.insert(pose, pts)
        tiled.insert(pose, pts)
        if k == 5:
            dense.decay(0.1)
            tiled.decay(0.1)
    ranges = rng.uniform(0.5, 4.0, 100)
    ranges[::5] = np.nan
    angles = rng.uniform(-np.pi, np.pi, 100)
    dense.insert_ranges((0.5, -0.5, 1.0), ranges, angles, 3.5)
    tiled.insert_ranges((0.5, -0.5, 1.0), ranges, angles, 3.5)
    i0 = round((tiled.origin[1] + 8.0) / 0.04)
    j0 = round((tiled.origin[0] + 8.0) / 0.04)
    rows, cols = tiled.shape
    assert np.array_equal(tiled.log_odds, dense.log_odds[i0 : i0 + rows, j0 : j0 + cols])
    assert np.array_equal(tiled.log_odds_window(-i0, 400 - i0, -j0, 400 - j0), dense.log_odds)
    assert np.array_equal(
        tiled.probability_window(5, 60, 7, 99), dense.probability()[i0 + 5 : i0 + 60, j0 + 7 : j0 + 99]
    )
    assert tiled.tile_count <= math.ceil(rows / TILE + 1) * math.ceil(cols / TILE + 1)
    assert (dense.log_odds > 0).sum() > 500


def test_a_kilometre_square_at_5cm_holds_only_the_tiles_touched():
    # A diagonal path across 1 km x 1 km (a 20000 x 20000 cell box, 3.2 GB dense), scans of
    # 8 m every 25 m: memory follows the tiles the rays touched, counted independently.
    rng = np.random.default_rng(42)
    g = OccupancyGrid(4.0, 0.05, growable=True)
    tiles: set = set()
    for s in np.arange(0.0, 1000.1, 25.0):
        pose = (float(s), float(s), 0.01 * s)
        pts = random_scan(rng, 40, 3.0, 8.0)
        g.insert(pose, pts)
        tiles |= scan_tiles(-2.0, 0.05, pose, pts)
    rows, cols = g.shape
    assert rows * 0.05 >= 1000.0 and cols * 0.05 >= 1000.0
    assert g.tile_count == len(tiles)
    assert OccupancyGrid.TILE_BYTES <= 1.02 * TILE * TILE * 8  # 8 bytes a cell, and a little padding
    assert (
        OccupancyGrid.TILE_BYTES * len(tiles) <= g.memory_bytes < (OccupancyGrid.TILE_BYTES + 256) * len(tiles) + 4096
    )
    assert g.memory_bytes < 0.01 * rows * cols * 8  # under 1 % of the dense box
    with pytest.raises(ValueError, match="window"):  # a dense copy of 4e8 cells is refused, clearly
        g.probability()
    c = g.cell(1000.0, 1000.0)
    assert g.log_odds_window(c[0], c[0] + 1, c[1], c[1] + 1)[0, 0] < 0  # the last sensor cell, seen free


def test_the_old_200_m_limit_is_gone_and_max_size_still_caps():
    g = OccupancyGrid(4.0, 0.05, growable=True)
    g.insert((0.0, 0.0, 0.0), [[250.0, -10.0]])
    g.insert((0.0, 0.0, 0.0), [[0.0, 250.0]])
    assert g.extent[1] - g.extent[0] >= 250.0 and g.extent[3] - g.extent[2] >= 250.0
    i, j = g.cell(250.0, -10.0)
    assert g.log_odds_window(i, i + 1, j, j + 1)[0, 0] == L_OCC
    capped = OccupancyGrid(4.0, 0.05, growable=True, max_size=200.0)
    with pytest.raises(ValueError, match="max_size = 200"):
        capped.insert((0.0, 0.0, 0.0), [[250.0, -10.0]])
    assert capped.tile_count == 0 and capped.shape == (80, 80)
    from lidarmap.config import GridConfig, MapperConfig

    assert GridConfig().max_size is None
    MapperConfig().validate()
    bad = MapperConfig()
    bad.grid.max_size = -1.0
    with pytest.raises(ValueError, match="grid.max_size"):
        bad.validate()


def test_set_log_odds_writes_a_growable_grid_and_allocates_only_what_it_needs():
    g = OccupancyGrid(8.0, 0.04, growable=True)  # 200 x 200 cells, nothing allocated
    assert g.tile_count == 0
    values = np.zeros((70, 90))
    values[3, 4], values[69, 89] = 2.0, -1.0
    g.set_log_odds(values, 100, 60)
    assert g.tile_count == 2  # cells (103, 64) and (169, 149): tiles (1, 1) and (2, 2)
    lo = g.log_odds
    assert lo[103, 64] == 2.0 and lo[169, 149] == -1.0 and np.count_nonzero(lo) == 2
    g.set_log_odds(np.zeros((200, 200)))  # zeros allocate nothing new
    assert g.tile_count == 2 and not g.log_odds.any()
    for args, exc, match in [
        ((np.zeros((3, 3)), 199, 0), ValueError, "inside"),
        ((np.full((2, 2), np.nan),), ValueError, "finite"),
        ((np.zeros(3),), ValueError, "2-D"),
        ((np.zeros((2, 2)), 1.5, 0), TypeError, "i0"),
    ]:
        with pytest.raises(exc, match=match):
            g.set_log_odds(*args)
    with pytest.raises(ValueError, match="i0 <= i1"):
        g.log_odds_window(5, 4, 0, 1)


def test_save_load_round_trip_of_a_tiled_map_with_a_negative_origin(tmp_path, monkeypatch):
    import lidarmap.grid as grid_module

    rng = np.random.default_rng(43)
    g = OccupancyGrid(1.0, 0.05, growable=True)
    for pose in [(-6.0, -4.0, 0.3), (-2.0, -7.5, 2.0), (3.0, 1.0, -1.0)]:
        for _ in range(3):
            g.insert(pose, random_scan(rng, 200, 1.0, 4.0))
    rows, cols = g.shape
    assert rows > 2 * TILE and cols > 2 * TILE and g.tile_count > 4
    assert g.origin[0] < -5 and g.origin[1] < -5
    yml = g.save(tmp_path / "tiled")
    whole = (tmp_path / "tiled.pgm").read_bytes()
    # Blocks of a few rows give the same file (the streaming path).
    monkeypatch.setattr(grid_module, "_BLOCK_CELLS", 7 * cols)
    g.save(tmp_path / "blocks")
    assert (tmp_path / "blocks.pgm").read_bytes() == whole
    # Pixels: map_server's classes of the probabilities, top row first.
    p = g.probability()
    expect = np.full(p.shape, 205, dtype=np.uint8)
    expect[p > 0.65] = 0
    expect[p < 0.196] = 254
    assert whole == b"P5\n%d %d\n255\n" % (cols, rows) + expect[::-1].tobytes()
    meta = yaml.safe_load(yml.read_text())
    assert meta["origin"] == pytest.approx([g.origin[0], g.origin[1], 0.0], abs=1e-12)
    for growable in (True, False):
        h = OccupancyGrid.load(yml, growable=growable)
        assert h.growable == growable and h.shape == g.shape
        assert h.origin == pytest.approx(g.origin, abs=1e-12)
        q = h.probability()
        np.testing.assert_array_equal(q > 0.65, p > 0.65)
        np.testing.assert_array_equal(q < 0.196, p < 0.196)
        h.save(tmp_path / "again")
        assert (tmp_path / "again.pgm").read_bytes() == whole
    loaded = OccupancyGrid.load(yml, growable=True)  # tiles only where cells are known
    assert 0 < loaded.tile_count <= math.ceil(rows / TILE) * math.ceil(cols / TILE)


def test_a_large_tiled_map_is_drawn_from_pooled_strips():
    from lidarmap.plots import _observed, _pooled

    rng = np.random.default_rng(44)
    g = OccupancyGrid(4.0, 0.02, growable=True)
    for s in np.arange(0.0, 60.0, 6.0):
        g.insert((s, 0.5 * s, 0.0), random_scan(rng, 200, 1.0, 5.0))
    i0, i1, j0, j1 = g.observed_box()
    m = round(1.0 / 0.02)
    image, extent = _observed(g, 300, 200)  # k = 13: several strips of 2^22 cells
    expect = _pooled(g.probability_window(i0 - m, i1 + m, j0 - m, j1 + m), 300, 200)
    assert image.shape == expect.shape and max(image.shape[1] / 300, image.shape[0] / 200) <= 1
    np.testing.assert_array_equal(image, expect)
    x0, y0 = g.origin
    assert extent == pytest.approx(
        (x0 + (j0 - m) * 0.02, x0 + (j1 + m) * 0.02, y0 + (i0 - m) * 0.02, y0 + (i1 + m) * 0.02)
    )
