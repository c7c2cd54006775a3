"""`lidarmap eval`'s ATE and RPE against evo itself (evo_ape / evo_rpe) on the same TUM files.

Three trajectories -- the EKF's prediction and correction of a virtual run, and an arc that
evo's SE(3) alignment turns over -- and their ground truths are written as TUM files; evo reads
them with its own reader and computes APE and RPE; ``lidarmap eval``'s numbers must equal
evo's to 1e-6 (m and deg).
"""

from __future__ import annotations

import copy
import json
import math
import shutil
import subprocess
import sys
import zipfile

import numpy as np
import pytest

evo = pytest.importorskip("evo", reason="evo is in the test extra: pip install -e .[test]")

from evo.core import metrics, sync  # noqa: E402
from evo.core.units import Unit  # noqa: E402
from evo.main_ape import ape  # noqa: E402
from evo.main_rpe import rpe  # noqa: E402
from evo.tools import file_interface  # noqa: E402

from lidarmap.accuracy.evo_compat import evo_ape, evo_associate, umeyama_se3  # noqa: E402
from lidarmap.accuracy.metrics import ate, evaluate, write_tum  # noqa: E402
from lidarmap.cli import main  # noqa: E402

TOL = 1e-6
STATS = ("rmse", "mean", "median", "std", "min", "max")


@pytest.fixture(scope="module")
def tum_files(tmp_path_factory):
    """ground truth and three estimates (TUM) of the thesis-a virtual run, and a mirrored arc."""
    from lidarmap.mapping.pipeline import run_scenario

    d = tmp_path_factory.mktemp("evo")
    run = run_scenario("thesis-a", seed=3)
    m = run.mapper
    files = {
        "groundtruth": d / "gt.tum",
        "predicted": d / "predicted.tum",
        "corrected": d / "corrected.tum",
        "mirrored": d / "mirrored.tum",
        "arc": d / "arc.tum",
    }
    write_tum(files["groundtruth"], run.groundtruth)
    write_tum(files["predicted"], m.predicted)
    write_tum(files["corrected"], m.corrected)
    # A quarter circle and its mirror image (y -> -y) with noise and stamps 3 ms late: the
    # best rigid 3-D fit turns it over, which an SE(2) alignment cannot.
    t = np.arange(200) * 0.1
    a = t / t[-1] * math.pi / 2
    arc = np.column_stack([t, 3.0 * np.sin(a), 3.0 * (1 - np.cos(a)), a])
    rng = np.random.default_rng(7)
    mir = arc.copy()
    mir[:, 0] += 0.003
    mir[:, 2:4] = -mir[:, 2:4]
    mir[:, 1:3] += rng.normal(0.0, 0.01, size=(len(mir), 2))
    write_tum(files["arc"], arc)
    write_tum(files["mirrored"], mir)
    return files


def _truth(name):
    return "arc" if name == "mirrored" else "groundtruth"


def _evo_pair(files, name):
    ref = file_interface.read_tum_trajectory_file(str(files[_truth(name)]))
    est = file_interface.read_tum_trajectory_file(str(files[name]))
    return sync.associate_trajectories(ref, est, max_diff=0.01)


@pytest.mark.parametrize("name", ["predicted", "corrected", "mirrored"])
@pytest.mark.parametrize("align", [True, False])
def test_ate_equals_evo_ape(tum_files, name, align):
    ref, est = _evo_pair(tum_files, name)
    theirs = ape(ref, est, metrics.PoseRelation.translation_part, align=align).stats
    ours = evaluate(tum_files[name], groundtruth=tum_files[_truth(name)], align=align)["ate"]
    assert ours["matched"] == ref.num_poses
    for k in STATS:
        assert ours[f"{k}_m"] == pytest.approx(theirs[k], abs=TOL), k
    assert "evo_ape" in ours["definition"]


@pytest.mark.parametrize("name", ["predicted", "corrected", "mirrored"])
@pytest.mark.parametrize(
    "delta,unit,all_pairs", [(1, "f", False), (4, "f", False), (4, "f", True), (0.1, "m", False), (0.1, "m", True)]
)
def test_rpe_equals_evo_rpe(tum_files, name, delta, unit, all_pairs):
    ref, est = _evo_pair(tum_files, name)
    ours = evaluate(
        tum_files[name], groundtruth=tum_files[_truth(name)], rpe_delta=delta, rpe_unit=unit, all_pairs=all_pairs
    )["rpe"]
    for relation, key, u in (
        (metrics.PoseRelation.translation_part, "translation", "m"),
        (metrics.PoseRelation.rotation_angle_deg, "rotation", "deg"),
    ):
        res = rpe(
            copy.deepcopy(ref),
            copy.deepcopy(est),
            relation,
            delta=delta,
            delta_unit=Unit.frames if unit == "f" else Unit.meters,
            all_pairs=all_pairs,
        )
        assert ours["pairs"] == len(res.np_arrays["error_array"])
        for k in STATS:
            assert ours[f"{key}_{k}_{u}"] == pytest.approx(res.stats[k], abs=TOL), (key, k)


def test_mirrored_run_is_turned_over_and_differs_from_se2(tum_files):
    """On the mirrored run evo's SE(3) fit turns it over; lidarmap's SE(2) ATE cannot, and is far larger."""
    from lidarmap.accuracy.metrics import read_tum

    est, gt = read_tum(tum_files["mirrored"]), read_tum(tum_files["arc"])
    out = evaluate(tum_files["mirrored"], groundtruth=tum_files["arc"])["ate"]
    assert out["turned_over"]
    assert ate(est, gt, max_dt=0.01).translation.rmse > 5 * out["rmse_m"]


def test_association_follows_evo(tum_files):
    """Nearest stamps within max_diff from the shorter trajectory; a reference pose may serve twice."""
    ref = np.array([[0.0, 0, 0, 0], [1.0, 1, 0, 0], [2.0, 2, 0, 0]])
    est = np.array([[0.996, 0, 0, 0], [1.004, 1, 0, 0], [1.5, 5, 0, 0], [2.009, 2, 0, 0], [3.5, 0, 0, 0]])
    e, r = evo_associate(est, ref, max_diff=0.01)
    np.testing.assert_array_equal(e[:, 0], [0.996, 2.009])  # ref 0 has nothing within 0.01 s
    np.testing.assert_array_equal(r[:, 0], [1.0, 2.0])
    e, r = evo_associate(est[:3], ref[:2], max_diff=0.01)  # 3 vs 2 poses: from the reference
    np.testing.assert_array_equal(e[:, 0], [0.996])
    with pytest.raises(ValueError, match="within"):
        evo_ape(est + [100.0, 0, 0, 0], ref)


def test_umeyama_on_a_line_is_refused():
    with pytest.raises(ValueError, match="line"):
        umeyama_se3(np.c_[np.arange(5.0), np.zeros(5)], np.c_[np.arange(5.0), np.zeros(5)])


def test_umeyama_recovers_a_planar_motion():
    rng = np.random.default_rng(1)
    src = rng.normal(size=(20, 2))
    phi = 0.7
    R = np.array([[math.cos(phi), -math.sin(phi)], [math.sin(phi), math.cos(phi)]])
    T = umeyama_se3(src, src @ R.T + [1.0, -2.0])
    np.testing.assert_allclose(T[:2, :2], R, atol=1e-12)
    np.testing.assert_allclose(T[:2, 3], [1.0, -2.0], atol=1e-12)


def test_eval_command_equals_the_evo_ape_command(tum_files, tmp_path, capsys, monkeypatch):
    """The real `evo_ape` command line, its saved results against `lidarmap eval`'s JSON."""
    exe = shutil.which("evo_ape") or str(__import__("pathlib").Path(sys.executable).parent / "evo_ape")
    monkeypatch.setenv("HOME", str(tmp_path))  # evo keeps its settings in ~/.evo
    zip_path = tmp_path / "ape.zip"
    subprocess.run(
        [
            exe,
            "tum",
            str(tum_files["groundtruth"]),
            str(tum_files["corrected"]),
            "--align",
            "--save_results",
            str(zip_path),
            "--no_warnings",
        ],
        check=True,
        capture_output=True,
        timeout=120,
    )
    with zipfile.ZipFile(zip_path) as z:
        theirs = json.loads(z.read("stats.json"))
    assert main(["eval", str(tum_files["corrected"]), "--groundtruth", str(tum_files["groundtruth"])]) == 0
    ours = json.loads(capsys.readouterr().out)["ate"]
    for k in STATS:
        assert ours[f"{k}_m"] == pytest.approx(theirs[k], abs=TOL), k


def test_eval_rejects_a_bad_delta_unit(tum_files, capsys):
    with pytest.raises(SystemExit):
        main(["eval", str(tum_files["corrected"]), "--groundtruth", str(tum_files["groundtruth"]), "--delta-unit", "s"])
    assert (
        main(["eval", str(tum_files["corrected"]), "--groundtruth", str(tum_files["groundtruth"]), "--delta", "0"]) == 2
    )
    assert "lidarmap eval: error: delta in frames" in capsys.readouterr().err
