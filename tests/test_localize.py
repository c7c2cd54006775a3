"""The localiser in a saved map: global relocalisation against the simulator's truth, the map
it tracks against, its per-revolution prediction and its coarse-to-fine global search.

One map for the module: the first 60 s of office-loop (seed 0), saved as a session; the
second run (seed 1) joins it at times that are not given to the localiser."""

import math

import numpy as np
import pytest

from lidarmap.accuracy.metrics import align_se2, lookup_poses
from lidarmap.core.se2 import compose, inverse, wrap_angle
from lidarmap.mapping.localize import Localizer, supported_points
from lidarmap.mapping.mapper import Mapper
from lidarmap.mapping.pipeline import feed_recording
from lidarmap.mapping.session import _unragged, open_session, save_session
from lidarmap.sim import load_scenario

MAPPED = 60.0  # s of the first run in the map


@pytest.fixture(scope="module")
def office(tmp_path_factory):
    """(session folder, world-to-map motion, second run)."""
    sc = load_scenario("office-loop")
    first = sc.run(seed=0)
    m = Mapper(start=sc.start)
    feed_recording(m, first.between(first.start_time, first.start_time + MAPPED))
    m.close_loops()
    out = tmp_path_factory.mktemp("office")
    save_session(m, out)
    # the map's frame is the one the first run was mapped in: its keyframes' best SE(2) fit
    # to their true positions takes it to the world's
    _, _, d, _ = open_session(out)
    kf = d["keyframe_revolutions"].astype(np.intp)
    true, ok = lookup_poses(first.truth.trajectory, d["corrected"][kf, 0], max_dt=0.05, interpolate=True)
    world_to_map = inverse(align_se2(d["keyframe_poses"][ok, :2], true[ok, :2]))
    return out, world_to_map, sc.run(seed=1)


@pytest.mark.parametrize("join", [4.0, 22.0, 41.0])
def test_found_from_anywhere_then_within_5_cm_and_1_degree(office, join):
    path, world_to_map, second = office
    t0 = second.start_time + join
    loc = Localizer(path)
    feed_recording(loc, second.between(t0, t0 + 6.0))
    assert loc.located and loc.global_searches == 1
    est = loc.corrected
    truth = np.array([[t, *compose(world_to_map, p)] for t, *p in second.truth.trajectory])
    true, ok = lookup_poses(truth, est[:, 0], max_dt=0.2, interpolate=True)
    after = ok & (est[:, 0] >= t0 + 3.0)  # 3 s of data to find itself and settle
    assert after.sum() >= 20
    err = np.hypot(est[after, 1] - true[after, 0], est[after, 2] - true[after, 1])
    herr = np.abs(wrap_angle(est[after, 3] - true[after, 2]))
    print(f"join at {join} s: worst {100 * err.max():.1f} cm, {math.degrees(herr.max()):.2f} deg")
    assert err.max() <= 0.05, f"{100 * err.max():.1f} cm from the truth"
    assert herr.max() <= math.radians(1.0), f"{math.degrees(herr.max()):.2f} deg from the truth"


def test_supported_points_keep_the_walls_and_leave_the_far_noise():
    rng = np.random.default_rng(3)
    # a wall along y = 0 seen many times (1 cm noise) and a few far returns scattered 0.5 m
    wall = np.column_stack([rng.uniform(0.0, 4.0, 20000), rng.normal(0.0, 0.01, 20000)])
    noise = np.column_stack([rng.uniform(0.0, 4.0, 2000), rng.normal(0.0, 0.5, 2000)])
    pts = np.concatenate([wall, noise])
    kept = supported_points(pts, 0.04, 0.7)
    assert np.percentile(np.abs(kept[:, 1]), 99) < 0.04  # the wall, none of the scatter
    assert np.ptp(kept[:, 0]) > 3.8  # the whole of it
    every = supported_points(pts, 0.04, 1.0)
    assert np.percentile(np.abs(every[:, 1]), 90) > 0.2  # one point per voxel: the scatter outnumbers the wall
    assert len(every) == len(np.unique(np.floor(pts / 0.04), axis=0))


def test_one_prediction_per_revolution_is_the_per_step_one(office):
    path, _, _ = office
    start = (1.0, 2.0, 0.3)
    loc = Localizer(path, start=start)
    m = Mapper(loc.config, start=start)
    steps = [(0.35, 0.1, 0.02), (0.35, 0.3, 0.017), (0.2, -0.6, 0.021), (0.0, 1.2, 0.02), (0.3, 0.0, 0.05)]
    for v, w, dt in steps:
        loc._predict(v, w, dt)
        m._predict(v, w, dt)
    loc._flush_motion()
    np.testing.assert_allclose(loc.ekf.x, m.ekf.x, atol=1e-12)
    np.testing.assert_allclose(loc._dead_reckoning, m._dead_reckoning, atol=1e-12)
    # the same covariance: the steps carried through the same Jacobians
    np.testing.assert_allclose(loc.ekf.P, m.ekf.P, rtol=1e-9, atol=1e-15)
    assert loc.stats.predictions == m.stats.predictions == len(steps)


def test_the_global_search_puts_the_maps_own_scans_where_they_were(office):
    path, _, _ = office
    loc = Localizer(path)
    _, _, d, _ = open_session(path)
    poses, scans = d["keyframe_poses"], _unragged(d, "keyframe_scans")
    for k in np.linspace(0, len(poses) - 1, 4).astype(int):
        r = loc._global_match(np.ascontiguousarray(scans[k]))
        assert r.found
        assert math.hypot(*(r.pose[:2] - poses[k][:2])) <= 0.05
        assert abs(wrap_angle(r.pose[2] - poses[k][2])) <= math.radians(1.0)


def test_evidence_must_be_a_fraction(office):
    path, _, _ = office
    for bad in (0.0, -0.5, 1.5):
        with pytest.raises(ValueError, match="evidence"):
            Localizer(path, evidence=bad)


@pytest.mark.parametrize("verify", [0, 4])
def test_a_wrong_global_match_is_dropped_by_the_revolutions_after_it(office, verify):
    import dataclasses

    path, world_to_map, second = office
    t0 = second.start_time + 22.0
    loc = Localizer(path, verify=verify)
    real = loc._global_match
    calls = []

    def first_one_wrong(seen):
        r = real(seen)
        calls.append(r)
        if len(calls) == 1:  # a place 1.5 m and 0.5 rad off, as a look-alike would give
            return dataclasses.replace(r, pose=r.pose + np.array([1.5, 0.0, 0.5]))
        return r

    loc._global_match = first_one_wrong
    # two gathers and two trials with the check; one gather and a little tracking without
    feed_recording(loc, second.between(t0, t0 + (5.0 if verify else 3.0)))
    t, x, y, th = loc.corrected[-1]
    true, _ = lookup_poses(second.truth.trajectory, [t], max_dt=0.2, interpolate=True)
    true = compose(world_to_map, true[0])
    err = math.hypot(x - true[0], y - true[1])
    assert loc.located
    if verify:
        assert loc.rejected_matches == 1 and loc.global_searches == 2
        assert err <= 0.05, f"{100 * err:.1f} cm from the truth"
    else:  # taken at once, the wrong match stays
        assert loc.global_searches == 1 and err > 0.5
