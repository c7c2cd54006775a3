"""A mapping run's files: the map for ROS map_server and for people, the trajectories for evo.

:func:`save_run` writes ``map.pgm`` + ``map.yaml`` (ROS map_server), ``map.png`` (the
thesis's style), one TUM file per trajectory (``trajectory_<name>.tum``: predicted,
corrected, optimized, groundtruth) and ``config.yaml``. Every input is checked before the
first file is written, so a bad argument leaves no partial output.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Dict, Mapping, Optional, Union

import numpy as np

__all__ = ["save_run"]


def save_run(
    out_dir: Union[str, Path],
    grid,
    trajectories: Mapping[str, Optional[np.ndarray]],
    config,
    *,
    title: str = "",
    dpi: int = 120,
    size=None,
) -> Dict[str, Path]:
    """Write a run's files to ``out_dir`` (created if needed); returns {file name: path}.

    Parameters
    ----------
    grid : the :class:`~lidarmap.OccupancyGrid`.
    trajectories : {name: (N, 4) [t s, x m, y m, theta rad] or None}; "predicted",
        "corrected", "optimized" and "groundtruth" are drawn on map.png.
    config : the :class:`~lidarmap.MapperConfig` the run used.
    title : map.png's title; dpi : its resolution, dots per inch; size : its (width,
        height) in inches, default: one cell per pixel at ``dpi`` (at most 4000 pixels a
        side; :func:`lidarmap.plots.native_size`).
    """
    from ..accuracy.metrics import as_trajectory, write_tum

    checked = {name: as_trajectory(t, name) for name, t in trajectories.items() if t is not None and len(t)}
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files: Dict[str, Path] = {}
    grid.save(out / "map")
    files["map.pgm"], files["map.yaml"] = out / "map.pgm", out / "map.yaml"
    for name, traj in checked.items():
        files[f"trajectory_{name}.tum"] = out / f"trajectory_{name}.tum"
        write_tum(files[f"trajectory_{name}.tum"], traj)
    config.to_yaml(out / "config.yaml")
    files["config.yaml"] = out / "config.yaml"
    files["map.png"] = _draw(out / "map.png", grid, checked, title, dpi, size)
    return files


def _draw(path: Path, grid, trajectories, title: str, dpi: int, size=None) -> Path:
    import matplotlib

    if matplotlib.get_backend().lower() not in ("agg", "pdf", "svg") and not _has_display():
        matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..plots import native_size, plot_map

    figsize = tuple(size) if size is not None else native_size(grid, dpi=dpi)
    fig = plt.figure(figsize=figsize, dpi=dpi)  # the axes' pixels decide how finely the map is drawn
    plot_map(
        grid,
        trajectories.get("predicted"),
        trajectories.get("corrected"),
        ax=fig.subplots(),
        groundtruth=trajectories.get("groundtruth"),
        optimized=trajectories.get("optimized"),
        title=title,
    )
    fig.savefig(path, dpi=dpi, bbox_inches="tight")
    plt.close(fig)
    return path


def _has_display() -> bool:
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
