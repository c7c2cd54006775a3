"""lidarmap.evaluation against hand-computed cases, known perturbations and the MIT relations."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from lidarmap.evaluation import (
    align_se2,
    as_trajectory,
    associate,
    ate,
    evaluate,
    lookup_poses,
    obstacle_table,
    read_relations,
    read_tum,
    relation_error,
    rpe,
    transform_trajectory,
    write_tum,
)
from lidarmap.io import LogFormatError, read_log
from lidarmap.se2 import inverse
from lidarmap._poses import between, chain, compose

from _shared_data import dataset


def wavy_trajectory(n=200, dt=0.1, t0=1000.0):
    """A smooth test path: t s, a curving unicycle motion."""
    rng = np.random.default_rng(7)
    steps = np.column_stack([np.full(n - 1, 0.1), np.zeros(n - 1), 0.05 * np.sin(np.arange(n - 1) / 9.0)])
    poses = chain([0.5, -1.0, 0.2], steps + 0.002 * rng.standard_normal(steps.shape))
    return np.column_stack([t0 + dt * np.arange(n), poses])


def relations_of(traj, pairs):
    """Exact relations [t1, t2, x, y, yaw] of a trajectory for index pairs."""
    i, j = np.asarray(pairs).T
    return np.column_stack([traj[i, 0], traj[j, 0], between(traj[i, 1:4], traj[j, 1:4])])


# ------------------------------------------------------------------ TUM files


def test_tum_round_trip_and_layout(tmp_path):
    traj = wavy_trajectory()
    traj[5, 3] = np.pi  # a heading at the wrap
    traj[6, 3] = -np.pi + 1e-9
    path = tmp_path / "t.tum"
    write_tum(path, traj)
    back = read_tum(path)
    np.testing.assert_allclose(back[:, :3], traj[:, :3], atol=1e-6)
    np.testing.assert_allclose(np.sin(back[:, 3] - traj[:, 3]), 0.0, atol=1e-8)
    np.testing.assert_allclose(np.cos(back[:, 3] - traj[:, 3]), 1.0, atol=1e-8)
    write_tum(path, [[1134864629.895182, 1.0, 2.0, np.pi / 2]])
    lines = path.read_text().splitlines()
    assert lines[0] == "# timestamp x y z qx qy qz qw"
    assert lines[1] == "1134864629.895182 1.000000 2.000000 0 0 0 0.707106781 0.707106781"


def test_read_tum_yaw_of_a_general_quaternion(tmp_path):
    """The yaw of a quaternion with roll and pitch is that of its rotation matrix's x axis."""
    rng = np.random.default_rng(1)
    q = rng.standard_normal((20, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    qx, qy, qz, qw = q.T
    r00 = 1 - 2 * (qy**2 + qz**2)
    r10 = 2 * (qx * qy + qw * qz)
    path = tmp_path / "q.tum"
    path.write_text("".join(f"{k} 0 0 0 {a} {b} {c} {d}\n" for k, (a, b, c, d) in enumerate(q)))
    np.testing.assert_allclose(read_tum(path)[:, 3], np.arctan2(r10, r00), atol=1e-12)


@pytest.mark.parametrize(
    "text, message",
    [
        ("1 2 3 0 0 0 0\n", r"t\.tum:1: a TUM line needs 8 values"),
        ("# c\n1 2 3 0 0 0 0 1\n1 2 x 0 0 0 0 1\n", r"t\.tum:3: TUM pose: token 3 \('x'\) is not a number"),
        ("1 2 3 0 0 0 0 0\n", r"t\.tum:1: the quaternion is zero"),
        ("# only a comment\n", r"t\.tum: no poses: empty TUM file"),
    ],
)
def test_read_tum_errors(tmp_path, text, message):
    path = tmp_path / "t.tum"
    path.write_text(text)
    with pytest.raises(LogFormatError, match=message):
        read_tum(path)


def test_as_trajectory_checks():
    with pytest.raises(ValueError, match=r"shape \(N, 4\)"):
        as_trajectory(np.zeros((3, 3)))
    with pytest.raises(ValueError, match="NaN or inf"):
        as_trajectory([[0, 0, 0, np.nan]])
    with pytest.raises(TypeError, match="numeric"):
        as_trajectory([["a", "b", "c", "d"]])
    with pytest.raises(ValueError, match="at least 2 pose"):
        as_trajectory(np.zeros((1, 4)), min_length=2)


# ------------------------------------------------------------------ association


def test_lookup_nearest_and_interpolated():
    traj = np.array([[0.0, 0.0, 0.0, 3.0], [1.0, 2.0, 4.0, -3.0], [2.0, 4.0, 0.0, -3.0]])
    poses, ok = lookup_poses(traj, [0.05, 0.5, 1.0, 2.2, -0.5], max_dt=0.1)
    np.testing.assert_array_equal(ok, [True, False, True, False, False])
    np.testing.assert_array_equal(poses[0], [0, 0, 3.0])
    poses, ok = lookup_poses(traj, [0.25, 1.0, 1.5, 2.0, 2.5], max_dt=1.0, interpolate=True)
    np.testing.assert_array_equal(ok, [True, True, True, True, False])
    np.testing.assert_allclose(poses[0, :2], [0.5, 1.0])
    # heading from 3 to -3 rad goes the short way through pi: a quarter of 2 pi - 6
    assert poses[0, 2] == pytest.approx(3.0 + 0.25 * (2 * np.pi - 6.0))
    np.testing.assert_allclose(poses[2], [3.0, 2.0, -3.0])
    _, ok = lookup_poses(traj, [0.25], max_dt=0.2, interpolate=True)  # neighbours 0.25 and 0.75 s away
    assert not ok[0]
    with pytest.raises(ValueError, match="max_dt must be"):
        lookup_poses(traj, [0.0], max_dt=-1)


def test_associate_uses_each_estimate_pose_once():
    ref = np.column_stack([np.arange(0, 1, 0.1), np.zeros((10, 3))])
    est = np.array([[0.11, 1, 0, 0], [0.52, 2, 0, 0]])
    e, r = associate(est, ref, max_dt=0.05)
    np.testing.assert_allclose(r[:, 0], [0.1, 0.5])  # 0.11 is nearest to 0.1; 0.52 to 0.5 (0.6 is 0.08 away)
    np.testing.assert_allclose(e[:, 1], [1, 2])
    np.testing.assert_allclose(e[:, 0], r[:, 0])


# ------------------------------------------------------------------ ATE


def test_align_se2_recovers_a_rigid_motion():
    rng = np.random.default_rng(2)
    src = rng.uniform(-5, 5, (50, 2))
    motion = np.array([1.5, -0.7, 2.5])
    c, s = math.cos(2.5), math.sin(2.5)
    dst = src @ np.array([[c, -s], [s, c]]).T + motion[:2]
    np.testing.assert_allclose(align_se2(src, dst), motion, atol=1e-12)
    # a mirror image has no exact rotation: the guard returns the best rotation, found here by brute force
    mirrored = src * [1, -1] + [0.3, 0.0]
    x, y, phi = align_se2(src, mirrored)
    sc, dc = src - src.mean(0), mirrored - mirrored.mean(0)
    grid = np.linspace(-np.pi, np.pi, 200001)
    cost = [
        np.sum((dc - sc @ np.array([[math.cos(g), -math.sin(g)], [math.sin(g), math.cos(g)]]).T) ** 2)
        for g in grid[::100]
    ]
    coarse = grid[::100][int(np.argmin(cost))]
    assert abs(math.remainder(phi - coarse, 2 * np.pi)) < 2 * np.pi / 2000
    c, s = math.cos(phi), math.sin(phi)
    np.testing.assert_allclose([x, y], mirrored.mean(0) - np.array([[c, -s], [s, c]]) @ src.mean(0), atol=1e-12)
    with pytest.raises(ValueError, match="at least 2"):
        align_se2(src[:1], dst[:1])


def test_ate_of_a_rigidly_moved_copy():
    ref = wavy_trajectory()
    moved = transform_trajectory([2.0, -3.0, 0.8], ref)
    aligned = ate(moved, ref)
    assert aligned.matched == len(ref)
    assert aligned.translation.rmse < 1e-9 and aligned.translation.max < 1e-9
    # without alignment the error of each pose is its displacement by the motion
    raw = ate(moved, ref, align=False)
    expected = np.hypot(moved[:, 1] - ref[:, 1], moved[:, 2] - ref[:, 2])
    np.testing.assert_allclose(raw.errors, expected)
    assert raw.translation.rmse == pytest.approx(np.sqrt(np.mean(expected**2)))
    # a pure shift by (0.3, -0.4): every error is 0.5 m
    shifted = ate(transform_trajectory([0.3, -0.4, 0.0], ref), ref, align=False)
    np.testing.assert_allclose(shifted.errors, 0.5)
    assert shifted.translation.median == pytest.approx(0.5) and shifted.translation.std == pytest.approx(0.0, abs=1e-12)


def test_ate_known_noise_and_no_match():
    ref = wavy_trajectory()
    est = ref.copy()
    est[::2, 1] += 0.1  # every other pose 10 cm off in x
    res = ate(est, ref, align=False)
    assert res.translation.mean == pytest.approx(0.05) and res.translation.max == pytest.approx(0.1)
    assert res.translation.rmse == pytest.approx(math.sqrt(0.005))
    later = ref.copy()
    later[:, 0] += 100.0
    with pytest.raises(ValueError, match="no poses of the estimate"):
        ate(later, ref)


# ------------------------------------------------------------------ RPE


def test_rpe_hand_computed():
    ref = np.array([[0, 0, 0, 0], [1, 1, 0, 0], [2, 2, 0, 0]], dtype=float)
    e1 = np.array([1.0, 0.0, 0.1])
    e2 = compose(e1, [1.0, 0.0, 0.0])
    est = np.array([[0, 0, 0, 0], [1, *e1], [2, *e2]])
    frames = rpe(est, ref, delta=1)
    assert frames.pairs == 2
    assert frames.translation.max == pytest.approx(0.0, abs=1e-12)
    assert frames.rotation.max == pytest.approx(math.degrees(0.1))
    assert frames.rotation.mean == pytest.approx(math.degrees(0.1) / 2)
    metres = rpe(est, ref, delta=2.0, unit="m")  # the single pair (0, 2)
    assert metres.pairs == 1
    assert metres.translation.rmse == pytest.approx(2 * math.sin(0.05))
    assert metres.rotation.rmse == pytest.approx(math.degrees(0.1))
    with pytest.raises(ValueError, match="whole number >= 1"):
        rpe(est, ref, delta=0)
    with pytest.raises(ValueError, match="unit must be"):
        rpe(est, ref, unit="seconds")
    with pytest.raises(ValueError, match="positive"):
        rpe(est, ref, delta=-1.0, unit="m")


# ------------------------------------------------------------------ relation error


def test_relation_error_zero_for_exact_relations_and_known_for_perturbed():
    traj = wavy_trajectory()
    rng = np.random.default_rng(5)
    pairs = np.column_stack([rng.integers(0, 150, 80), rng.integers(0, 50, 80)])
    pairs[:, 1] += pairs[:, 0] + 1
    rel = relations_of(traj, pairs)
    exact = relation_error(traj, rel)
    assert exact.matched == exact.total == 80
    assert exact.translation_mean_m < 1e-12 and exact.rotation_mean_deg < 1e-9
    # ground truth = our relation composed with a known error p: e = inv(delta * p) * delta = inv(p)
    p = np.column_stack([rng.uniform(-0.1, 0.1, 80), rng.uniform(-0.1, 0.1, 80), np.radians(rng.uniform(-5, 5, 80))])
    perturbed = rel.copy()
    perturbed[:, 2:5] = compose(rel[:, 2:5], p)
    res = relation_error(traj, perturbed)
    np.testing.assert_allclose(res.translation_errors_m, np.hypot(p[:, 0], p[:, 1]), atol=1e-12)
    np.testing.assert_allclose(res.rotation_errors_deg, np.degrees(np.abs(p[:, 2])), atol=1e-9)
    assert res.translation_mean_m == pytest.approx(np.hypot(p[:, 0], p[:, 1]).mean())
    assert res.translation_std_m == pytest.approx(np.hypot(p[:, 0], p[:, 1]).std())
    assert res.rotation_std_deg == pytest.approx(np.degrees(np.abs(p[:, 2])).std())
    assert "relations matched 80/80" in str(res)


def test_relation_matching_by_time():
    traj = wavy_trajectory()  # poses every 0.1 s
    rel = relations_of(traj, [(0, 10), (20, 30), (40, 50)])
    rel[1, 0] += 0.0005  # 0.5 ms off: still the nearest pose within 1 ms
    rel[2, 1] += 0.002  # 2 ms off: no pose
    res = relation_error(traj, rel)
    np.testing.assert_array_equal(res.matched_mask, [True, True, False])
    assert res.matched == 2 and res.total == 3 and res.translation_mean_m < 1e-12
    # a trajectory at half the rate, interpolated: relations between its poses still match
    sparse = traj[::2]
    mid = relations_of(traj, [(1, 11), (2, 12)])
    assert relation_error(sparse, mid).matched == 1  # index 1 and 11 are not in the sparse trajectory
    interp = relation_error(sparse, mid, max_dt=0.15, interpolate=True)
    assert interp.matched == 2 and interp.translation_mean_m < 2e-3


@pytest.mark.parametrize(
    "text, message",
    [
        ("1 2 0.1 0.2 0 0 0\n", r"r\.relations:1: a relation needs 8 values"),
        ("1 2 0.1 0.2 0.5 0 0 0.1\n", r"r\.relations:1: not a planar relation"),
        ("1 2 0.1 0.2 0 0 0 0.1\n1 2 a 0.2 0 0 0 0.1\n", r"r\.relations:2: relation: token 3"),
        ("\n", r"r\.relations: no relations"),
    ],
)
def test_read_relations_errors(tmp_path, text, message):
    path = tmp_path / "r.relations"
    path.write_text(text)
    with pytest.raises(LogFormatError, match=message):
        read_relations(path)


def test_mit_raw_odometry_relation_baseline():
    """Raw odometry of mit-csail.clf against its 1172 relations: 534 agree with odometry to
    < 1 mm (data README), so their translation error is ~0; the stored figures are the
    raw-odometry baseline quoted in the README."""
    log = read_log(dataset("mit-csail/mit-csail.clf.gz"))
    res = relation_error(log.odometry_trajectory(), dataset("mit-csail/mit-csail.relations"))
    assert res.matched == res.total == 1172
    assert np.count_nonzero(res.translation_errors_m < 1e-3) == 534
    assert res.translation_mean_m == pytest.approx(1.6815, abs=5e-4)
    assert res.translation_std_m == pytest.approx(5.2922, abs=5e-4)
    assert res.rotation_mean_deg == pytest.approx(5.072, abs=5e-3)
    assert res.rotation_std_deg == pytest.approx(8.241, abs=5e-3)


# ------------------------------------------------------------------ obstacle table

THESIS = {  # docs/theory.md section 4, Tables 2-3: measured by hand and from the map, mm
    "A": ({"A": 380, "B": 627, "C": 802}, {"A": 336, "B": 614, "C": 785}, 24.67),
    "B": (
        {"A": 972, "B": 380, "C": 470, "D": 520, "E": 982},
        {"A": 951, "B": 358, "C": 457, "D": 512, "E": 966},
        16.00,
    ),
}


@pytest.mark.parametrize("scenario", ["A", "B"])
def test_obstacle_table_reproduces_the_thesis(tmp_path, scenario):
    true_mm, map_mm, mae = THESIS[scenario]
    table = obstacle_table({k: v / 1000 for k, v in true_mm.items()}, {k: v / 1000 for k, v in map_mm.items()})
    assert table.mae_mm == pytest.approx(mae, abs=0.005) and table.missing == []
    path = tmp_path / "obstacles.csv"
    table.to_csv(path)
    lines = path.read_text().splitlines()
    assert lines[0] == "obstacle,true_mm,map_mm,error_mm"
    first = next(iter(true_mm))
    assert lines[1] == f"{first},{true_mm[first]:.1f},{map_mm[first]:.1f},{abs(true_mm[first] - map_mm[first]):.1f}"
    assert len(lines) == len(true_mm) + 1
    assert "MAE:" in str(table)


def test_obstacle_table_missing_and_bad_input(tmp_path):
    table = obstacle_table({"A": 0.380, "B": 0.627}, {"A": 0.336, "B": None})
    assert table.missing == ["B"] and table.mae_mm == pytest.approx(44.0)
    table.to_csv(tmp_path / "o.csv")
    assert (tmp_path / "o.csv").read_text().splitlines()[2] == "B,627.0,,"
    assert obstacle_table({"A": 0.38}, {}).mae_mm is None
    with pytest.raises(ValueError, match="does not"):
        obstacle_table({"A": 0.38}, {"Z": 0.3})
    with pytest.raises(ValueError, match="finite distance"):
        obstacle_table({"A": -0.38}, {"A": 0.3})
    with pytest.raises(TypeError, match="distance in m"):
        obstacle_table({"A": "380"}, {"A": 0.3})
    with pytest.raises(ValueError, match="at least one"):
        obstacle_table({}, {})


# ------------------------------------------------------------------ evaluate()


def test_evaluate_with_relations_and_groundtruth(tmp_path):
    traj = wavy_trajectory()
    path = tmp_path / "trajectory_corrected.tum"
    write_tum(path, transform_trajectory([1.0, 2.0, 0.5], traj))
    rel_path = tmp_path / "g.relations"
    rel = relations_of(traj, [(0, 10), (5, 100), (50, 199)])
    rel_path.write_text("".join(f"{a:.6f} {b:.6f} {x:.6f} {y:.6f} 0 0 0 {w:.6f}\n" for a, b, x, y, w in rel))
    gt_path = tmp_path / "gt.tum"
    write_tum(gt_path, traj)
    out = evaluate(path, relations=rel_path, groundtruth=gt_path)
    assert out["poses"] == 200
    assert out["relations"]["matched"] == 3 and out["relations"]["translation_mean_m"] < 1e-5
    assert out["ate"]["matched"] == 200 and out["ate"]["rmse_m"] < 1e-5
    np.testing.assert_allclose(out["ate"]["alignment"], inverse([1.0, 2.0, 0.5]), atol=1e-5)  # undoes the motion
    assert out["rpe"]["pairs"] == 199 and out["rpe"]["translation_rmse_m"] < 1e-5
    unaligned = evaluate(path, groundtruth=gt_path, align=False)
    assert unaligned["ate"]["rmse_m"] > 1.0 and "relations" not in unaligned


def test_evaluate_against_a_corrected_log(tmp_path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)
        log = read_log(dataset("aces/aces-corrected.log.gz"))
        path = tmp_path / "ref.tum"
        write_tum(path, log.reference_trajectory())
        out = evaluate(path, groundtruth=dataset("aces/aces-corrected.log.gz"))
    assert out["ate"]["matched"] == 440 and out["ate"]["rmse_m"] < 1e-5
