"""The thesis's Tables 2-3 and the configurations table, as Markdown and CSV
(:mod:`lidarmap.thesis.figures` computes what they show, as for :mod:`.drawing`'s figures)."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import TYPE_CHECKING, List, Optional, Sequence, Tuple, Union

from ..accuracy.metrics import obstacle_table

if TYPE_CHECKING:  # pragma: no cover
    from .figures import ScenarioResult

__all__ = ["table_rows", "write_tables"]


def _mm(v: Optional[float]) -> str:
    return "" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.1f}"


def table_rows(result: "ScenarioResult") -> Tuple[List[str], List[List[str]]]:
    """The scenario's Table 2/3: header and rows (mm, the MAE last)."""
    from .figures import SCENARIOS

    thesis = SCENARIOS[result.scenario]
    still = obstacle_table(result.true_m, result.still_m)
    after = {k: obstacle_table(result.true_m, d) for k, d in result.after_m.items()}
    header = ["obstacle", "true_mm", "thesis_map_mm", "thesis_error_mm", "still_map_mm", "still_error_mm"]
    for k in after:
        header += [f"{k}_map_mm", f"{k}_error_mm"]
    rows = []
    for i, (name, true_mm, map_mm, err) in enumerate(still.rows):
        hand, th_map = thesis["rows"][name]
        row = [name, f"{true_mm:.1f}", f"{th_map}", f"{abs(hand - th_map)}", _mm(map_mm), _mm(err)]
        for t in after.values():
            row += [_mm(t.rows[i][2]), _mm(t.rows[i][3])]
        rows.append(row)
    mae = ["MAE", "", "", f"{thesis['mae_mm']:.2f}", "", _mm(still.mae_mm)]
    for t in after.values():
        mae += ["", _mm(t.mae_mm)]
    rows.append(mae)
    return header, rows


def _write_csv(path: Path, header: List[str], rows: List[List[str]]) -> None:
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(rows)


def _markdown(header: List[str], rows: List[List[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "|".join(" --- " for _ in header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def write_tables(results: Sequence["ScenarioResult"], out_dir: Union[str, Path]) -> List[Path]:
    """Tables 2-3 and the configurations table, as Markdown and CSV; returns the paths."""
    from .figures import CONFIGURATIONS, SCENARIOS

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    paths = []
    for r in results:
        s = SCENARIOS[r.scenario]
        header, rows = table_rows(r)
        stem = f"table{s['table']}_scenario_{s['letter']}"
        _write_csv(out / f"{stem}.csv", header, rows)
        # Two tables of at most 6 columns (the CSV keeps every column): the standing-still map
        # beside the thesis's, then each configuration's error after the run.
        still_labels = [
            "obstacle",
            "measured by hand (mm)",
            "thesis map (mm)",
            "thesis error (mm)",
            "lidarmap standing still (mm)",
            "error (mm)",
        ]
        after_labels = ["obstacle", "measured by hand (mm)"] + [f"{CONFIGURATIONS[k]}: error (mm)" for k in r.after_m]
        after_rows = [row[:2] + row[7::2] for row in rows]
        title = (
            f"Table {s['table']} - scenario {s['letter'].upper()} (seed {r.seed}): distance from the sensor at the "
            f"start to the middle of each board.\n\n**Standing still**: the thesis program's map over the "
            f"revolutions before the robot moves.\n\n"
        )
        after = (
            "\n**After the run**: the error of each configuration's map after the whole run (its distance in "
            f"{stem}.csv).\n\n"
        )
        (out / f"{stem}.md").write_text(
            title + _markdown(still_labels, [row[:6] for row in rows]) + after + _markdown(after_labels, after_rows),
            encoding="utf-8",
        )
        paths += [out / f"{stem}.csv", out / f"{stem}.md"]
    header = [
        "scenario",
        "configuration",
        "Q",
        "R",
        "gyro_variance",
        "observation",
        "ate_corrected_m",
        "ate_predicted_m",
        "mae_after_run_mm",
    ]
    rows = []
    for r in results:
        for k, m in r.mappers.items():
            e = r.configs[k].ekf
            R = "from ICP" if e.r_from_icp else _diag(e.R)
            obs = (
                "z = [0, 0, theta_gyro] (bug)"
                if e.observation_bug
                else ("z = [t_x, t_y, theta_gyro]" if e.heading_from == "gyro" else "ICP pose + gyro heading")
            )
            mae = obstacle_table(r.true_m, r.after_m[k]).mae_mm
            label = CONFIGURATIONS[k] + (
                f" (seeds {','.join(map(str, r.tuned_on))})" if k == "tuned" and r.tuned_on else ""
            )
            gyro = "" if e.gyro_variance is None or e.heading_from == "gyro" else f"{e.gyro_variance:.3g}"
            rows.append(
                [
                    r.scenario,
                    label,
                    _diag(e.Q),
                    R,
                    gyro,
                    obs,
                    f"{r.ate_m[k]:.4f}",
                    f"{r.ate_predicted_m[k]:.4f}",
                    _mm(mae),
                ]
            )
    _write_csv(out / "configurations.csv", header, rows)
    labels = [
        "scenario",
        "configuration",
        "Q (m^2/s, m^2/s, rad^2/s)",
        "R (m^2, m^2, rad^2)",
        "gyro (rad^2)",
        "observation",
        "ATE corrected (m)",
        "ATE predicted (m)",
        "MAE after the run (mm)",
    ]
    (out / "configurations.md").write_text(
        "ATE: RMSE of the SE(2)-aligned positions against the ground truth, one pose per revolution.\n\n"
        + _markdown(labels, rows),
        encoding="utf-8",
    )
    return paths + [out / "configurations.csv", out / "configurations.md"]


def _diag(values) -> str:
    return "diag(" + ", ".join(f"{float(v):.3g}" for v in values) + ")"
