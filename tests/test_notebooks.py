"""The notebooks run top to bottom, headless, and are committed without outputs.

Each notebook's cell tagged ``parameters`` gets a few overrides appended (shorter searches,
output in a temporary directory) before nbclient executes it on the ``python3`` kernel
(jupyter_client starts it with this interpreter). The widgets' callbacks are driven by the
notebooks' own cells, so their outputs are checked here.
"""

from __future__ import annotations

import csv
import os
import re
from pathlib import Path

import pytest

nbformat = pytest.importorskip("nbformat")
nbclient = pytest.importorskip("nbclient")
pytest.importorskip("ipykernel")
pytest.importorskip("ipywidgets")

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"


def execute(name: str, overrides: str, cwd: Path, timeout: int = 180):
    """The executed notebook and all its stream output as one string."""
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    params = [c for c in nb.cells if "parameters" in c.metadata.get("tags", [])]
    assert len(params) == 1, "each notebook has one cell tagged 'parameters'"
    params[0].source += "\n" + overrides
    old = os.environ.get("MPLBACKEND")
    os.environ["MPLBACKEND"] = "Agg"  # inherited by the kernel
    try:
        nbclient.NotebookClient(
            nb, timeout=timeout, kernel_name="python3", resources={"metadata": {"path": str(cwd)}}
        ).execute()
    finally:
        if old is None:
            os.environ.pop("MPLBACKEND", None)
        else:
            os.environ["MPLBACKEND"] = old
    text = "".join(o["text"] for c in nb.cells for o in c.get("outputs", []) if o.get("output_type") == "stream")
    return nb, text


def png_outputs(nb) -> int:
    """How many outputs of the executed notebook hold a PNG image."""
    return sum("image/png" in o.get("data", {}) for c in nb.cells for o in c.get("outputs", []))


def test_ekf_tuning_notebook_reruns_from_its_widgets(tmp_path):
    nb, text = execute("ekf_tuning.ipynb", "TUNE_BUDGET = 5.0\nTUNE_EVALS = 8", tmp_path)
    ates = {k: float(v) for k, v in re.findall(r"(control input|observation|bug): +ATE ([0-9.]+) mm", text)}
    assert set(ates) == {"control input", "observation", "bug"}, text
    # The sliders and the check box changed the run: the published bug wrecks scenario A.
    assert ates["bug"] > 5 * max(ates["control input"], ates["observation"])
    m = re.search(r"median rerun: (\d+) ms, of which the mapper (\d+) ms and the redraw (\d+) ms", text)
    assert m, text
    assert int(m.group(2)) < int(m.group(1)) < 10000
    # The redraw updates artists over a cached background: a generous bound for a loaded
    # machine (about 100 ms on two busy cores; the full figure took over a second).
    assert int(m.group(3)) < 1000
    assert "evaluations in" in text and "ATE" in text  # the tune button's handler ran
    # The figure reached the Image widget: its PNG is in the stored widget state.
    state = nb.metadata["widgets"]["application/vnd.jupyter.widget-state+json"]["state"]
    assert any(w["model_name"] == "ImageModel" for w in state.values())
    # The figure is also stored as PNG outputs, which a reader of the file sees without a kernel.
    assert png_outputs(nb) >= 6
    # On the office loop the filter beats dead reckoning and both extremes of trust.
    office = {
        k: (float(c), float(p))
        for k, c, p in re.findall(
            r"office, ([a-z ()]+?): ATE corrected ([0-9.]+) mm, predicted \(dead reckoning\) ([0-9.]+) mm", text
        )
    }
    assert len(office) == 3, text
    best = office["default (noise from the error model)"]
    assert best[0] < 0.5 * best[1]
    assert best[0] < min(office["trusting the control input"][0], office["trusting the observation"][0])


def test_thesis_notebook_regenerates_the_figures_and_tables(tmp_path):
    out = tmp_path / "figures"
    nb, text = execute("thesis.ipynb", f"OUT = {str(out)!r}\nTUNE = False\nDURATION = 4.0", tmp_path)
    assert "forward: v = 439.8 mm/s" in text and "no 2 pi jump" in text
    for name in (
        "fig21_scenario_a_standing_still.png",
        "fig27_scenario_b_corrected.png",
        "table2_scenario_a.md",
        "table3_scenario_b.csv",
        "configurations.md",
    ):
        assert (out / name).is_file(), name
    # The tables hold the boards' hand-measured distances, and without TUNE no tuned configuration.
    from lidarmap.figures import CONFIGURATIONS, SCENARIOS

    for scenario, stem in (("thesis-a", "table2_scenario_a"), ("thesis-b", "table3_scenario_b")):
        with open(out / f"{stem}.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
        hand = {k: v[0] for k, v in SCENARIOS[scenario]["rows"].items()}
        assert {r["obstacle"]: float(r["true_mm"]) for r in rows[:-1]} == pytest.approx(hand, abs=0.05)
    with open(out / "configurations.csv", newline="") as fh:
        labels = [r["configuration"] for r in csv.DictReader(fh)]
    assert labels == [CONFIGURATIONS[k] for k in ("published", "fixed", "default")] * 2
    assert png_outputs(nb) >= 8  # its figures are stored in the file


@pytest.mark.parametrize("name", ["ekf_tuning.ipynb", "thesis.ipynb"])
def test_committed_without_outputs(name):
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    for cell in nb.cells:
        if cell.cell_type == "code":
            assert cell.outputs == [] and cell.execution_count is None, f"{name}: clear the outputs before committing"
    assert "widgets" not in nb.metadata
