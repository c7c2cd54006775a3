"""Drawing the thesis's figures (:mod:`lidarmap.thesis.figures` computes what they show): the
three figures of a scenario, the configuration sheet, and the filter's NEES and NIS."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING, List, Union

import numpy as np

from ..mapping.mapper import Mapper

if TYPE_CHECKING:  # pragma: no cover
    from .figures import ScenarioResult

__all__ = ["plot_consistency", "write_figures"]


def write_figures(result: "ScenarioResult", out_dir: Union[str, Path], dpi: int = 120, size=None) -> List[Path]:
    """Write the three thesis figures of the scenario and the side-by-side comparison; returns the paths.

    Each figure's title names the configuration it shows (the published program's) and what
    to read in it: the ATE and the heading error at the end, with arrows of the trajectory's
    and the true heading at its last pose (in scenario B, which turns in place, only the
    heading tells the predicted from the corrected). ``size``: (width, height) in inches of
    the single figures. Drawn without pyplot: headless, pyplot's backend left alone."""
    from matplotlib.figure import Figure

    from ..plots import plot_map
    from .figures import CONFIGURATIONS, SCENARIOS, _figure_names

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    s = SCENARIOS[result.scenario]
    letter = s["letter"].upper()
    n = s["figures"]
    pub = result.mappers["published"]
    gt = result.groundtruth
    start = result.sensor_start
    names = _figure_names(result.scenario)
    where = f"the published program's configuration ({CONFIGURATIONS['published']})"
    heading = {k: _end_heading_error(getattr(pub, k), gt) for k in ("predicted", "corrected")}
    panels = [
        (
            names[0],
            result.still.grid,
            None,
            None,
            None,
            start,
            f"Fig. {n[0]} equivalent: scenario {letter} standing still\n{where}",
        ),
        (
            names[1],
            pub.grid,
            pub.predicted,
            None,
            gt,
            pub.predicted[-1, 1:3] if len(pub.predicted) else start,
            f"Fig. {n[1]} equivalent: scenario {letter}, predicted (dead reckoning)\n{where}; "
            f"ATE {result.ate_predicted_m['published'] * 1000:.1f} mm, heading off {heading['predicted']:.1f}° at the end",
        ),
        (
            names[2],
            pub.grid,
            None,
            pub.corrected,
            gt,
            None,
            f"Fig. {n[2]} equivalent: scenario {letter}, corrected (EKF)\n{where}; "
            f"ATE {result.ate_m['published'] * 1000:.1f} mm, heading off {heading['corrected']:.1f}° at the end",
        ),
    ]
    paths = []
    for name, grid, pred, corr, truth, robot, title in panels:
        fig = Figure(figsize=size or (6.4, 6.2))
        ax = fig.subplots()
        plot_map(grid, pred, corr, groundtruth=truth, robot=robot, title=title, ax=ax)
        ax.title.set_fontsize(9)
        traj = pred if pred is not None else corr
        if traj is not None and len(traj):  # the heading at the end: a turn in place shows only there
            _heading_arrows(ax, traj, gt, "k" if pred is not None else "limegreen")
        fig.savefig(out / name, dpi=dpi, bbox_inches="tight")
        paths.append(out / name)
    paths.append(_configuration_sheet(result, out, dpi))
    return paths


def _end_heading_error(trajectory, truth) -> float:
    """|heading error| at the last pose of a trajectory against the truth, degrees."""
    if trajectory is None or not len(trajectory):
        return float("nan")
    th = np.interp(trajectory[-1, 0], truth[:, 0], np.unwrap(truth[:, 3]))
    return abs(math.degrees(math.remainder(float(trajectory[-1, 3]) - th, 2 * math.pi)))


def _heading_arrows(ax, trajectory, truth, colour: str, length: float = 0.25) -> None:
    """Arrows of the last pose's heading: the trajectory's (``colour``) and the truth's (blue)."""
    x, y, th = trajectory[-1, 1:4]
    th_true = float(np.interp(trajectory[-1, 0], truth[:, 0], np.unwrap(truth[:, 3])))
    for angle, c, label in ((th_true, "tab:blue", "true heading"), (th, colour, "its heading")):
        ax.annotate(
            "",
            xy=(x + length * math.cos(angle), y + length * math.sin(angle)),
            xytext=(x, y),
            arrowprops=dict(arrowstyle="->", color=c, lw=1.8),
            zorder=7,
        )


def _configuration_sheet(result: "ScenarioResult", out: Path, dpi: int) -> Path:
    """Every configuration's map of the same run side by side, one legend below them all."""
    from matplotlib.figure import Figure

    from ..plots import plot_map
    from .figures import CONFIGURATIONS, SCENARIOS

    s = SCENARIOS[result.scenario]
    keys = list(result.mappers)
    fig = Figure(figsize=(4.2 * len(keys), 4.6), layout="constrained")
    axes = fig.subplots(1, len(keys), squeeze=False)
    for ax, key in zip(axes[0], keys):
        m = result.mappers[key]
        plot_map(
            m.grid,
            m.predicted,
            m.corrected,
            groundtruth=result.groundtruth,
            ax=ax,
            colorbar=False,
            title=f"{CONFIGURATIONS[key]}\nATE corrected {result.ate_m[key] * 1000:.1f} mm, "
            f"predicted {result.ate_predicted_m[key] * 1000:.1f} mm",
            legend="none",
        )
        ax.title.set_fontsize(9)
        ax.set_xlim(*s["view"][0])
        ax.set_ylim(*s["view"][1])
    handles, labels = axes[0][0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncol=len(labels), fontsize=9, frameon=False)
    fig.suptitle(f"Scenario {s['letter'].upper()} (seed {result.seed}): the same run, mapped by each configuration")
    name = out / f"scenario_{s['letter']}_configurations.png"
    fig.savefig(name, dpi=dpi)
    return name


def plot_consistency(mapper: Mapper, groundtruth=None, *, axes=None, confidence: float = 0.95):
    """Plot the filter's NEES (needs ``groundtruth``, (N, 4)) and NIS over time with their
    two-sided chi-square ``confidence`` bands (dof 3 for NEES and pose updates, 1 for gyro
    updates). Returns the figure."""
    import matplotlib.pyplot as plt
    from matplotlib.ticker import FuncFormatter, NullFormatter
    from scipy.stats import chi2

    from .tuning import nees

    if axes is None:
        fig, axes = plt.subplots(1, 2, figsize=(10, 3.2))
    fig = axes[0].figure
    lo, hi = (1.0 - confidence) / 2.0, (1.0 + confidence) / 2.0
    ax = axes[0]
    if groundtruth is not None:
        ne = nees(mapper, groundtruth)
        ax.semilogy(ne[:, 0], ne[:, 1], ".", ms=3, color="tab:blue", label="NEES")
        for q in (lo, hi):
            ax.axhline(chi2.ppf(q, 3), color="k", ls=":", lw=1)
        ax.axhline(3.0, color="k", lw=0.8, label="dof 3")
        ax.set_title(f"NEES (mean {ne[:, 1].mean():.2f}, consistent: 3)" if len(ne) else "NEES")
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=8)
    ax = axes[1]
    nis = mapper.nis
    for dof, colour in ((3, "tab:green"), (1, "tab:orange")):
        sel = nis[:, 2] == dof
        if sel.any():
            ax.semilogy(
                nis[sel, 0],
                nis[sel, 1],
                ".",
                ms=3,
                color=colour,
                label=f"NIS, {'pose' if dof == 3 else 'gyro'} (dof {dof}, mean {nis[sel, 1].mean():.2f})",
            )
            ax.axhline(chi2.ppf(hi, dof), color=colour, ls=":", lw=1)
    ax.set_title("NIS with the upper chi-square bound")
    ax.set_xlabel("t (s)")
    ax.legend(fontsize=8)
    for ax in axes:  # plain tick labels: log-scale mathtext labels cost most of a redraw
        ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _: f"{v:g}"))
        ax.yaxis.set_minor_formatter(NullFormatter())
    return fig
