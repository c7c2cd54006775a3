"""The core from Python: ICP against Open3D, the EKF against the thesis's Algorithm 2, SE(2), bad input."""

from __future__ import annotations

import numpy as np
import pytest

import lidarmap
from lidarmap import EKF, EkfParams
from lidarmap._validate import as_points
from lidarmap.ekf import motion_jacobian, motion_model
from lidarmap.synthetic import scan_sequence


@pytest.fixture(scope="module")
def pairs():
    return scan_sequence(12, n=600, noise=0.01, seed=3)


def test_point_to_point_equals_open3d(pairs):
    o3d = pytest.importorskip("open3d")
    reg = o3d.pipelines.registration
    scans, _ = pairs

    def cloud(p):
        c = o3d.geometry.PointCloud()
        c.points = o3d.utility.Vector3dVector(np.c_[p, np.zeros(len(p))])
        return c

    for k in range(len(scans) - 1):
        r = reg.registration_icp(
            cloud(scans[k + 1]),
            cloud(scans[k]),
            0.04,
            np.eye(4),
            reg.TransformationEstimationPointToPoint(),
            reg.ICPConvergenceCriteria(max_iteration=500),
        )
        ours = lidarmap.icp(scans[k + 1], scans[k])
        T = np.asarray(r.transformation)
        np.testing.assert_allclose(ours.matrix[:2, 2], T[:2, 3], atol=1e-6)
        assert ours.pose[2] == pytest.approx(np.arctan2(T[1, 0], T[0, 0]), abs=1e-6)
        assert ours.fitness == pytest.approx(r.fitness, abs=1e-9)
        assert ours.rmse == pytest.approx(r.inlier_rmse, abs=1e-9)


def test_icp_recovers_motion_and_point_to_line_needs_fewer_iterations(pairs):
    scans, motions = pairs
    it_pp, it_pl = [], []
    for k in range(len(motions)):
        for method, its in (("point_to_point", it_pp), ("point_to_line", it_pl)):
            r = lidarmap.icp(scans[k + 1], scans[k], method=method)
            assert r.converged
            assert np.hypot(*(r.pose[:2] - motions[k][:2])) < 0.006
            assert abs(lidarmap.wrap_angle(r.pose[2] - motions[k][2])) < 0.006
            its.append(r.iterations)
    assert np.median(it_pl) * 3 <= np.median(it_pp)


def test_icp_exact_correspondences_and_matcher_reuse(pairs):
    scans, _ = pairs
    truth = np.array([0.012, -0.008, 0.03])
    src = lidarmap.transform_points(lidarmap.inverse(truth), scans[0])
    r = lidarmap.icp(src, scans[0], tolerance=1e-12)
    np.testing.assert_allclose(r.pose, truth, atol=1e-6)
    m = lidarmap.IcpMatcher(scans[0])
    for init in (None, (0.01, 0.0, 0.02), np.eye(3), np.eye(4)):
        a = m.align(src, init=init, method="point_to_line")
        b = lidarmap.icp(src, scans[0], init=init, method="point_to_line")
        np.testing.assert_array_equal(a.matrix, b.matrix)


def test_icp_layouts_and_zero_copy(pairs):
    scans, _ = pairs
    a, b = scans[1], scans[0]
    assert as_points(a, "a") is a
    ref = lidarmap.icp(a, b)
    for variant in (np.asfortranarray(a), a.astype(np.float32), a.tolist()):
        got = lidarmap.icp(variant, b)
        np.testing.assert_allclose(got.matrix, lidarmap.icp(np.asarray(variant, dtype=np.float64), b).matrix)
    np.testing.assert_allclose(lidarmap.icp(np.asfortranarray(a), b).matrix, ref.matrix)


def test_icp_bad_input(pairs):
    scans, _ = pairs
    a = scans[0]
    with pytest.raises(ValueError, match="source"):
        lidarmap.icp(np.c_[a, a[:, :1]], a)
    with pytest.raises(ValueError, match="target"):
        lidarmap.icp(a, a[:, 0])
    with pytest.raises(TypeError, match="source"):
        lidarmap.icp(np.array([["a", "b"]]), a)
    bad = a.copy()
    bad[3, 0] = np.nan
    with pytest.raises(ValueError, match="source.*NaN"):
        lidarmap.icp(bad, a)
    with pytest.raises(ValueError, match="max_distance"):
        lidarmap.icp(a, a, max_distance=0)
    with pytest.raises(ValueError, match="method"):
        lidarmap.icp(a, a, method="plane")
    with pytest.raises(ValueError, match="kernel"):
        lidarmap.icp(a, a, kernel="gauss")
    with pytest.raises(ValueError, match="trim_fraction"):
        lidarmap.icp(a, a, trim_fraction=1.5)
    empty = lidarmap.icp(np.zeros((0, 2)), a)
    assert not empty.converged and empty.fitness == 0.0
    # Non-finite coordinates are found by the core, for either argument, with a count.
    bad_t = a.copy()
    bad_t[[1, 5], 1] = [np.inf, -np.inf]
    with pytest.raises(ValueError, match=r"target has 2 row\(s\) with NaN or inf"):
        lidarmap.icp(a, bad_t)
    with pytest.raises(ValueError, match="target.*NaN"):
        lidarmap.IcpMatcher(bad_t)
    with pytest.raises(ValueError, match=r"source has 1 row\(s\)"):
        lidarmap.IcpMatcher(a).align(bad, method="point_to_line")
    for name, value in (("coarse_stride", -1), ("coarse_stride", 2.5), ("max_iterations", True), ("tolerance", -1.0)):
        with pytest.raises(ValueError, match=name):
            lidarmap.icp(a, a, **{name: value})
    with pytest.raises(TypeError, match="kernel_scale"):
        lidarmap.icp(a, a, kernel_scale="wide")


def test_icp_coarse_start_and_step_tolerance(pairs):
    scans, motions = pairs
    for k in range(len(motions)):
        full = lidarmap.icp(scans[k + 1], scans[k], method="point_to_line", coarse_stride=0)
        coarse = lidarmap.icp(scans[k + 1], scans[k], method="point_to_line")  # 600 points: every 8th first
        assert full.converged and coarse.converged
        assert np.hypot(*(full.pose[:2] - coarse.pose[:2])) < 1e-4  # 0.1 mm, against ~1 mm errors
        assert abs(full.pose[2] - coarse.pose[2]) < 1e-4
    # icp() forwards step_tolerance: one step when any step is small enough.
    loose = lidarmap.icp(scans[1], scans[0], method="point_to_line", coarse_stride=0, step_tolerance=1.0)
    tight = lidarmap.icp(scans[1], scans[0], method="point_to_line", coarse_stride=0)
    assert loose.iterations == 1 < tight.iterations


def _algorithm2(x, P, Q, R, controls, observations, dt=1.0):
    """The thesis's Algorithm 2 transcribed in NumPy (docs/theory.md 3.3), H = I3."""
    out = []
    for (v, w), z in zip(controls, observations):
        th = x[2]
        x = np.array([x[0] + v * dt * np.cos(th), x[1] + v * dt * np.sin(th), th + w * dt])
        F = np.array([[1, 0, -v * np.sin(th) * dt], [0, 1, v * np.cos(th) * dt], [0, 0, 1]])
        P = F @ P @ F.T + Q
        S = P + R
        K = P @ np.linalg.inv(S)
        x = x + K @ (z - x)
        P = (np.eye(3) - K) @ P
        out.append((x.copy(), P.copy()))
    return out


def test_ekf_matches_algorithm_2_with_the_thesis_matrices():
    p = EkfParams.thesis()
    rng = np.random.default_rng(0)
    controls = [(0.44, 0.0), (0.0, 0.3), (0.44, -0.1), (0.2, 0.05), (0.0, 0.0)] * 4
    truth = np.zeros(3)
    obs = []
    for v, w in controls:
        truth = motion_model(truth, v, w, 1.0)
        obs.append(truth + rng.normal(0, [0.02, 0.02, 0.03]))
    ref = _algorithm2(np.zeros(3), p.P0, p.Q, p.R, controls, obs)
    f = EKF.thesis()
    for (v, w), z, (xr, Pr) in zip(controls, obs, ref):
        f.predict(v, w, 1.0)
        f.update(z)
        np.testing.assert_allclose(f.x, xr, atol=1e-9)
        np.testing.assert_allclose(f.P, Pr, atol=1e-9)


def test_ekf_heading_wrap_jacobian_and_bad_input():
    f = EKF(x0=(0, 0, np.radians(359.0) - 2 * np.pi), P0=[1e-4] * 3, Q=[0, 0, 0], R=[1e-4] * 3)
    f.update_heading(np.radians(1.0), 1e-4)  # gyro across 0/360: a 2 degree innovation, not 358
    assert f.innovation[0] == pytest.approx(np.radians(2.0), abs=1e-12)
    x, h = np.array([0.3, -0.2, 0.7]), 1e-6
    F = motion_jacobian(x, 0.4, 0.2, 0.1)
    Fn = np.column_stack(
        [(motion_model(x + e, 0.4, 0.2, 0.1) - motion_model(x - e, 0.4, 0.2, 0.1)) / (2 * h) for e in np.eye(3) * h]
    )
    np.testing.assert_allclose(F, Fn, atol=1e-8)
    with pytest.raises(ValueError, match="dt"):
        f.predict(0.1, 0.0, -1.0)
    with pytest.raises(ValueError, match="R"):
        EKF(R=[1e-4, 0.0, 1e-4])
    with pytest.raises(ValueError, match="Q"):
        EKF(Q=[[1, 0.5, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(ValueError, match="z"):
        f.update([0.0, 0.0])


def test_se2_helpers():
    a, b = np.array([1.0, -2.0, 0.7]), np.array([-0.3, 0.5, -2.9])
    np.testing.assert_allclose(
        lidarmap.pose_to_matrix(lidarmap.compose(a, b)),
        lidarmap.pose_to_matrix(a) @ lidarmap.pose_to_matrix(b),
        atol=1e-12,
    )
    np.testing.assert_allclose(lidarmap.compose(a, lidarmap.inverse(a)), 0.0, atol=1e-12)
    np.testing.assert_allclose(lidarmap.matrix_to_pose(lidarmap.pose_to_matrix(a)), a)
    w = lidarmap.wrap_angle(np.array([np.pi, -np.pi, 3 * np.pi / 2, 7.0]))
    np.testing.assert_allclose(w, [np.pi, np.pi, -np.pi / 2, 7.0 - 2 * np.pi])
    pts, kept = lidarmap.polar_to_cartesian(
        [1.0, 0.0, np.nan, 0.05, 2.0, np.inf],
        [0, 0.1, 0.2, 0.3, np.pi / 2, 0.5],
        min_range=0.12,
        max_range=10.0,
        return_index=True,
    )
    np.testing.assert_array_equal(kept, [0, 4])
    np.testing.assert_allclose(pts, [[1.0, 0.0], [0.0, 2.0]], atol=1e-15)


def test_voxel_downsample_against_numpy_and_bad_input():
    rng = np.random.default_rng(2)
    pts = rng.uniform(-5, 5, (3000, 2))
    got = lidarmap.voxel_downsample(pts, 0.3)
    keys = np.floor(pts / 0.3)
    _, first = np.unique(keys, axis=0, return_index=True)
    np.testing.assert_array_equal(got, pts[np.sort(first)])  # the first point of each voxel, in order
    assert lidarmap.voxel_downsample(np.zeros((0, 2)), 0.1).shape == (0, 2)
    with pytest.raises(ValueError, match="size must be a positive"):
        lidarmap.voxel_downsample(pts, 0.0)
    with pytest.raises(ValueError, match="points"):
        lidarmap.voxel_downsample(np.array([[0.0, np.nan]]), 0.1)
    with pytest.raises(ValueError, match=r"points must have shape \(N, 2\)"):
        lidarmap.voxel_downsample(np.zeros((4, 3)), 0.1)


def test_every_public_name_is_reachable_from_the_package():
    import lidarmap

    for name in lidarmap.__all__:
        assert getattr(lidarmap, name) is not None, name
    assert lidarmap.loops.close_loops is not None  # a lazy submodule, as the README uses it


def test_single_pose_se2_is_the_array_forms_bit_for_bit():
    """compose, between and wrap_angle take a plain-float path for one pose (the mapper's
    calls); it must give exactly what the NumPy path gives for the same poses as rows."""
    from lidarmap.core._poses import between, compose, wrap_angle

    rng = np.random.default_rng(3)
    a = np.column_stack([rng.normal(0, 50, 3000), rng.normal(0, 50, 3000), rng.uniform(-7, 7, 3000)])
    b = np.column_stack([rng.normal(0, 2, 3000), rng.normal(0, 2, 3000), rng.uniform(-7, 7, 3000)])
    a[:4, 2], b[:4, 2] = [np.pi, -np.pi, 0.0, 3 * np.pi], [np.pi, np.pi, -np.pi, -np.pi]  # wrap edges
    rows_c, rows_b = compose(a, b), between(a, b)
    for k in range(len(a)):
        assert np.array_equal(compose(a[k], b[k]), rows_c[k])
        assert np.array_equal(compose(tuple(a[k]), list(b[k])), rows_c[k])
        assert np.array_equal(between(a[k], b[k]), rows_b[k])
    angles = np.concatenate([a[:, 2] + b[:, 2], [np.pi, -np.pi, 3 * np.pi, -3 * np.pi, 0.0, 1e-300]])
    wrapped = wrap_angle(angles)
    assert all(wrap_angle(float(v)) == w for v, w in zip(angles, wrapped))
    assert wrap_angle(-np.pi) == np.pi and isinstance(wrap_angle(np.float64(1.0)), float)
