"""The grid's obstacle band and hits-win model against a brute-force Python reference, and the
walls it draws through range noise."""

from __future__ import annotations

import math

import numpy as np
import pytest
from bresenham import bresenham

from lidarmap import MapperConfig, OccupancyGrid
from lidarmap.accuracy.walls import wall_quality
from lidarmap.errors import ConfigError
from lidarmap.sim import World


def reference_insert(grid: np.ndarray, origin, res, pose, points, *, p_occ, p_free, clamp, band, band_per_m, hits_win):
    """The model written plainly: every hit ray's last n cells before its hit (n = the steps
    within alpha / 2 = (band + band_per_m * range) / 2, a step covering hypot(di, dj) / max(|di|,
    |dj|) cells) and its hit cell get log(p_occ / p_free); then every ray's other cells get
    log(p_free / p_occ), skipping, when hits win, the cells that any ray of the scan hit."""
    l_occ, l_free = math.log(p_occ / p_free), math.log(p_free / p_occ)
    rows, cols = grid.shape
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)

    def index(v, o):
        return math.floor((v - o) / res)

    si, sj = index(y, origin[1]), index(x, origin[0])
    rays = []
    for xr, yr in np.asarray(points, dtype=float).tolist():
        ei, ej = index(xr * s + yr * c + y, origin[1]), index(xr * c - yr * s + x, origin[0])
        line = list(bresenham(si, sj, ei, ej))
        dx = len(line) - 1
        n = 0
        if dx > 0:
            step = res * math.hypot(ei - si, ej - sj) / dx
            n = min(dx, math.floor(0.5 * (band + band_per_m * math.hypot(xr, yr)) / step + 1e-9))
        rays.append((line, n))

    def add(i, j, d):
        if 0 <= i < rows and 0 <= j < cols:
            grid[i, j] = max(-clamp, min(clamp, grid[i, j] + d))

    hit = set()
    for line, n in rays:
        for i, j in line[len(line) - 1 - n :]:
            add(i, j, l_occ)
            hit.add((i, j))
    for line, n in rays:
        for i, j in line[: len(line) - 1 - n]:
            if not (hits_win and (i, j) in hit):
                add(i, j, l_free)


L_HIT = math.log(0.7 / 0.45)  # the hit step of p_occ / p_free = 0.7 / 0.45; a miss is its negative


def random_scan(rng, n=40):
    a = rng.uniform(-math.pi, math.pi, n)
    r = rng.uniform(0.05, 1.4, n)
    return np.column_stack([r * np.cos(a), r * np.sin(a)])


@pytest.mark.parametrize("hits_win", [False, True])
@pytest.mark.parametrize("band,band_per_m", [(0.0, 0.0), (0.05, 0.0), (0.04, 0.035), (0.0, 0.2)])
@pytest.mark.parametrize("growable", [False, True])
def test_the_band_and_hits_win_equal_a_brute_force_reference(hits_win, band, band_per_m, growable):
    rng = np.random.default_rng(7)
    opts = dict(p_occ=0.7, p_free=0.45, clamp=2.0, band=band, band_per_m=band_per_m, hits_win=hits_win)
    g = OccupancyGrid(2.0, 0.02, growable=growable, **opts)
    ref = np.zeros(g.shape)
    origin = g.origin
    for pose in [(0.0, 0.0, 0.0), (0.31, -0.2, 0.7), (-0.5, 0.45, 2.9), (0.9, 0.9, -1.2)]:
        for _ in range(3):
            pts = random_scan(rng)
            g.insert(pose, pts)
            reference_insert(ref, origin, 0.02, pose, pts, **opts)
    got = g.log_odds if not growable else g.log_odds_window(*_window_of(g, origin, ref.shape))
    assert np.array_equal(got, ref)


def _window_of(g, origin, shape):
    """(i0, i1, j0, j1) of the cells of a grid that grew, over the reference's square."""
    i0 = round((origin[1] - g.origin[1]) / g.resolution)
    j0 = round((origin[0] - g.origin[0]) / g.resolution)
    return i0, i0 + shape[0], j0, j0 + shape[1]


def test_hits_win_keeps_a_hit_cell_that_another_ray_crosses():
    # Two rays along the x axis in one scan: the short one ends where the long one passes.
    pts = np.array([[0.101, 0.001], [0.301, 0.001]])
    plain = OccupancyGrid(1.0, 0.02, p_occ=0.7, p_free=0.45)
    win = OccupancyGrid(1.0, 0.02, p_occ=0.7, p_free=0.45, hits_win=True)
    plain.insert((0.0, 0.0, 0.0), pts)
    win.insert((0.0, 0.0, 0.0), pts)
    i, j = win.cell(0.101, 0.001)
    assert plain.log_odds[i, j] == pytest.approx(0.0)  # hit once, crossed once
    assert win.log_odds[i, j] == pytest.approx(L_HIT)
    # The cells both rays cross before it are cleared by both, as in Algorithm 1.
    i0, j0 = win.cell(0.05, 0.001)
    assert win.log_odds[i0, j0] == pytest.approx(2 * -L_HIT) == plain.log_odds[i0, j0]


def test_the_band_marks_the_cells_before_a_hit_and_nothing_beyond():
    g = OccupancyGrid(2.0, 0.02, p_occ=0.7, p_free=0.45, band=0.1)  # 50 mm before the hit: 2 cells more
    g.insert((0.0, 0.0, 0.0), np.array([[0.501, 0.001]]))
    row = g.log_odds[g.cell(0.0, 0.001)[0]]
    j_hit = g.cell(0.501, 0.001)[1]
    j_sensor = g.cell(0.0, 0.001)[1]
    assert np.allclose(row[j_hit - 2 : j_hit + 1], L_HIT)
    assert np.allclose(row[j_sensor : j_hit - 2], -L_HIT)
    assert np.all(row[j_hit + 1 :] == 0.0)


def test_insert_ranges_free_beams_clear_but_never_over_a_hit_that_wins():
    g = OccupancyGrid(2.0, 0.02, p_occ=0.7, p_free=0.45, band=0.04, hits_win=True)
    ranges = np.array([0.3, 0.0])  # a return at 0.3 m and a beam with no return on the same bearing
    g.insert_ranges((0.0, 0.0, 0.0), ranges, np.zeros(2), 0.8)
    i, j = g.cell(0.3, 0.0)
    assert g.log_odds[i, j] == pytest.approx(L_HIT)
    assert g.log_odds[i, g.cell(0.79, 0.0)[1]] == pytest.approx(-L_HIT)  # the free beam's last cell


@pytest.mark.parametrize(
    "kwargs,match",
    [
        (dict(band=-0.01), "band must be >= 0"),
        (dict(band_per_m=math.inf), "band_per_m"),
        (dict(hits_win=1), "hits_win"),
    ],
)
def test_bad_band_options(kwargs, match):
    with pytest.raises((ValueError, TypeError), match=match):
        OccupancyGrid(1.0, 0.02, **kwargs)


def test_the_presets_ray_models():
    thesis, default = MapperConfig.preset("thesis").grid, MapperConfig.preset("default").grid
    assert (thesis.band, thesis.band_per_m, thesis.hits_win) == (0.0, 0.0, False)  # Algorithm 1
    # The default keeps Algorithm 1 too: a band moves the boards' faces (README, Walls).
    assert (default.band, default.band_per_m, default.hits_win) == (0.0, 0.0, False)
    banded = MapperConfig.from_dict({"grid": {"band": 0.04, "band_per_m": 0.035, "hits_win": True}}).grid
    assert banded.band == 0.04 and banded.hits_win
    with pytest.raises(ConfigError, match="grid.band"):
        MapperConfig.from_dict({"grid": {"band": -1.0}})
    with pytest.raises(ConfigError, match="grid.hits_win"):
        MapperConfig.from_dict({"grid": {"hits_win": "yes"}})


ROOM = World.from_dict({"obstacles": [{"shape": "rectangle", "center": [0, 0], "size": [7.0, 4.0]}]})


def noisy_room_map(**model) -> tuple:
    """A 7 m x 4 m room scanned from 5 poses along its middle with the X4's range noise
    (2 cm to 1 m, 3.5 % beyond), 600 beams a scan, 20 scans a pose; the wall measure."""
    rng = np.random.default_rng(1)
    g = OccupancyGrid(8.0, 0.02, p_occ=0.7, p_free=0.45, **model)
    poses = [(x, 0.3 * math.sin(x), 0.0) for x in np.linspace(-2.5, 2.5, 5)]
    a = np.linspace(-math.pi, math.pi, 600, endpoint=False)
    for x, y, _ in poses:
        r, _ = ROOM.cast(np.tile([x, y], (a.size, 1)), a, 10.0)
        for _ in range(20):
            z = r + np.where(r <= 1.0, 0.02, 0.035 * r) * rng.standard_normal(a.size)
            g.insert((x, y, 0.0), np.column_stack([z * np.cos(a), z * np.sin(a)]))
    return wall_quality(g, ROOM, poses, max_range=10.0, beam_step=0.002)


def test_walls_come_out_solid_through_range_noise_with_the_banded_ray_model():
    q = noisy_room_map(band=0.04, band_per_m=0.035, hits_win=True)
    plain = noisy_room_map()
    assert plain.wall_fraction < 0.5  # Algorithm 1: walls mostly cleared by the rays landing beyond them
    assert q.wall_fraction >= 0.9 and q.free_false_positive_fraction <= 0.01
