"""lidarmap figures: the six thesis figures and Tables 2-3 from one command, headless."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from lidarmap.config import MapperConfig
from lidarmap.cli import build_parser
from lidarmap.figures import (
    CONFIGURATIONS,
    SCENARIOS,
    configurations,
    standing_still_until,
    thesis_gains,
)
from lidarmap.recording import Commands, Recording

SIX = [
    "fig21_scenario_a_standing_still.png",
    "fig22_scenario_a_predicted.png",
    "fig23_scenario_a_corrected.png",
    "fig25_scenario_b_standing_still.png",
    "fig26_scenario_b_predicted.png",
    "fig27_scenario_b_corrected.png",
]


@pytest.fixture(scope="module")
def figures_dir(tmp_path_factory):
    """One run of ``lidarmap figures`` on shortened scenarios with a given tuned config."""
    out = tmp_path_factory.mktemp("figures")
    tuned = out / "tuned.yaml"
    MapperConfig.preset("default").to_yaml(tuned)
    args = build_parser().parse_args(
        ["figures", "--out", str(out), "--duration", "3.5", "--tuned", str(tuned), "--dpi", "40", "--no-progress"]
    )
    assert args.func(args) == 0
    return out


def test_writes_the_six_figures_and_both_tables(figures_dir):
    from matplotlib.image import imread

    for name in SIX + ["scenario_a_configurations.png", "scenario_b_configurations.png"]:
        data = (figures_dir / name).read_bytes()
        assert data[:8] == b"\x89PNG\r\n\x1a\n" and len(data) > 2000, name
    for stem in ("table2_scenario_a", "table3_scenario_b", "configurations"):
        assert (figures_dir / f"{stem}.csv").is_file() and (figures_dir / f"{stem}.md").is_file()
    # Each figure shows its own content: the standing-still map, the predicted and the corrected
    # trajectory differ pixel by pixel, and the comparison has one panel per configuration.
    for letter in "ab":
        images = [imread(figures_dir / name) for name in SIX if f"_scenario_{letter}_" in name]
        for i in range(3):
            for j in range(i):
                assert images[i].shape != images[j].shape or np.abs(images[i] - images[j]).max() > 0.1
        side = imread(figures_dir / f"scenario_{letter}_configurations.png")
        assert side.shape[1] / side.shape[0] > 0.75 * len(CONFIGURATIONS) * 4.0 / 3.6  # figsize (4 n, 3.6)


def read_csv(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.mark.parametrize("scenario, stem", [("thesis-a", "table2_scenario_a"), ("thesis-b", "table3_scenario_b")])
def test_tables_hold_the_thesis_numbers_and_ours(figures_dir, scenario, stem):
    rows = read_csv(figures_dir / f"{stem}.csv")
    thesis = SCENARIOS[scenario]
    boards, mae = rows[:-1], rows[-1]
    assert [r["obstacle"] for r in boards] == list(thesis["rows"]) and mae["obstacle"] == "MAE"
    for r in boards:
        hand, th_map = thesis["rows"][r["obstacle"]]
        assert float(r["true_mm"]) == pytest.approx(hand, abs=0.05)  # the world puts the boards there
        assert int(r["thesis_map_mm"]) == th_map and int(r["thesis_error_mm"]) == abs(hand - th_map)
        # Our map's distance and its error agree with each other, and the map is close to the truth
        # (the X4's typical error is 20 mm; a 40 mm cell adds up to 20 mm more).
        assert float(r["still_error_mm"]) == pytest.approx(abs(float(r["still_map_mm"]) - hand), abs=0.11)
        assert float(r["still_error_mm"]) < 45.0
    assert float(mae["thesis_error_mm"]) == pytest.approx(thesis["mae_mm"])
    errors = [float(r["still_error_mm"]) for r in boards]
    assert float(mae["still_error_mm"]) == pytest.approx(np.mean(errors), abs=0.06)
    for key in CONFIGURATIONS:
        assert f"{key}_map_mm" in rows[0]
    md = (figures_dir / f"{stem}.md").read_text()
    assert f"{thesis['mae_mm']:.2f}" in md and "measured by hand" in md


def test_configurations_table_has_an_ate_per_configuration(figures_dir):
    from lidarmap.evaluation import ate
    from lidarmap.mapper import Mapper
    from lidarmap.sim import load_scenario

    rows = read_csv(figures_dir / "configurations.csv")
    assert len(rows) == 2 * len(CONFIGURATIONS)
    for r in rows:
        assert 0.0 <= float(r["ate_corrected_m"]) < 1.0 and 0.0 <= float(r["ate_predicted_m"]) < 1.0
    bug = [r for r in rows if r["configuration"] == CONFIGURATIONS["published"]]
    assert all("bug" in r["observation"] for r in bug)
    by = {(r["scenario"], r["configuration"]): r for r in rows}
    for scenario in SCENARIOS:
        # The given tuned configuration is the default preset: its row is the default's.
        tuned, default = by[scenario, CONFIGURATIONS["tuned"]], by[scenario, CONFIGURATIONS["default"]]
        for col in ("ate_corrected_m", "ate_predicted_m", "mae_after_run_mm"):
            assert tuned[col] == default[col]
        # The published program's ATE, mapped and measured independently (lidarmap.evaluation.ate
        # with the truth's nearest sample, 100 Hz: within 5 ms).
        sc = load_scenario(scenario)
        rec = sc.run(seed=0).between(0.0, 3.5)
        m = Mapper(configurations(scenario)["published"], start=sc.start)
        m.feed(rec)
        m.finish()
        truth = np.column_stack([rec.truth.t, rec.truth.x, rec.truth.y, rec.truth.theta])
        expected = ate(m.corrected, truth, max_dt=0.006).translation.rmse
        assert float(by[scenario, CONFIGURATIONS["published"]]["ate_corrected_m"]) == pytest.approx(
            expected, rel=0.05, abs=1e-4
        )


def test_configurations_are_the_thesis_gains_in_si():
    a, b = thesis_gains("thesis-a"), thesis_gains("thesis-b")
    assert a["Q"] == a["R"] == pytest.approx([4e-4, 4e-4, 1e-3])  # balanced: Q = R
    assert b["Q"] == pytest.approx([1e-6, 1e-6, 1e-3]) and b["R"] == pytest.approx([4e-4, 4e-4, 1e-3])
    cfg = configurations("thesis-b")
    assert set(cfg) == {"published", "fixed", "default"}
    assert cfg["published"].ekf.observation_bug and not cfg["fixed"].ekf.observation_bug
    assert cfg["fixed"].ekf.Q == pytest.approx(b["Q"]) and cfg["fixed"].icp.mode == "scan_to_scan"
    with pytest.raises(ValueError, match="thesis-a"):
        thesis_gains("office-loop")
    with pytest.raises(TypeError, match="MapperConfig"):
        configurations("thesis-a", tuned="default")


def test_standing_still_ends_at_the_first_motion_command():
    rec = Recording(commands=Commands(t=[0.0, 2.0, 4.0], code=[0, 3, 0], v=[0, 0, 0], omega=[0, 0, 0]))
    assert standing_still_until(rec) == 2.0
    rec = Recording(commands=Commands(t=[0.0, 1.5], code=[-1, -1], v=[0.0, 0.2], omega=[0.0, 0.0]))
    assert standing_still_until(rec) == 1.5


def test_module_entry_point_has_the_command_s_options(capsys):
    from lidarmap.figures import main

    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for option in ("--out", "--seed", "--duration", "--tuned", "--no-tune", "--tune-budget", "--dpi"):
        assert option in text
