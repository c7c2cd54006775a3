"""Figures in the thesis's style (docs/theory.md section 3.6).

The map as an image with a reversed grey colour map (occupied dark), origin at the lower
left, a colour bar "occupancy probability" from 0 to 1 as tall as the map; the predicted
trajectory black dashed, the corrected one green dashed, the robot as a red dot; space
outside the grid grey, as unknown; the legend below the map.
"""

from __future__ import annotations

from typing import Optional

import numpy as np

__all__ = ["plot_map", "plot_trajectories", "native_size", "LiveView", "UNKNOWN_GREY"]


#: Grey of unknown space (probability 0.5 in the reversed grey map): also the axes' background,
#: so that what lies outside the grid reads as unknown, not as free.
UNKNOWN_GREY = (0.5, 0.5, 0.5)


def native_size(grid, *, dpi: float = 120.0, max_pixels: int = 4000, min_inches: float = 6.4):
    """(width, height) in inches of a figure whose map axes show one cell per pixel at
    ``dpi`` (the observed part of a growable grid), at most ``max_pixels`` on the longer
    side and at least ``min_inches`` wide, with room for the colour bar and the legend."""
    rows, cols = grid.shape
    box = grid.observed_box() if getattr(grid, "growable", False) else None
    if box is not None:
        m = 2 * int(np.ceil(1.0 / grid.resolution))
        rows, cols = box[1] - box[0] + m, box[3] - box[2] + m
    scale = min(1.0, max_pixels / max(rows, cols, 1))
    w = max(cols * scale / dpi, min_inches)
    h = max(rows * scale / dpi * w / max(cols * scale / dpi, 1e-9), 3.0)
    return (w / 0.78, h / 0.80 + 0.9)  # the axes take about 78 % x 80 %; a row for the legend


def plot_map(
    grid,
    predicted=None,
    corrected=None,
    *,
    groundtruth=None,
    optimized=None,
    robot=None,
    ax=None,
    title: str = "",
    colorbar: bool = True,
    figsize=None,
    legend: str = "below",
):
    """Draw ``grid`` with trajectories ((N, 4) [t, x, y, theta] or (N, >=2) [x, y]);
    ``optimized``: the loop-closed trajectory, drawn solid orange, wide and under the others.

    Returns the figure. ``robot``: (x, y) of the red dot (default: the last corrected pose).
    ``figsize``: (width, height) in inches of a new figure (default 6.4 x 5.6; see
    :func:`native_size` for one cell per pixel). Space outside the grid is drawn unknown
    (grey); the colour bar is as tall as the map; ``legend``: "below" the map (default),
    "inside" or "none" (see :func:`plot_trajectories`).
    """
    import matplotlib.pyplot as plt

    if ax is None:
        fig, ax = plt.subplots(figsize=figsize or (6.4, 5.6))
    else:
        fig = ax.figure
    ax.set_facecolor(UNKNOWN_GREY)
    # One image pixel per screen pixel at most (the axes' size at the figure's dpi; saving
    # at a higher dpi only enlarges them), so that matplotlib's resampling drops no wall.
    bbox = ax.get_window_extent()
    prob, extent = _observed(grid, max(int(bbox.width), 1), max(int(bbox.height), 1))
    im = ax.imshow(prob, cmap="gray_r", origin="lower", extent=extent, vmin=0.0, vmax=1.0, interpolation="nearest")
    if colorbar:
        from mpl_toolkits.axes_grid1 import make_axes_locatable

        cax = make_axes_locatable(ax).append_axes("right", size="4%", pad=0.08)
        fig.colorbar(im, cax=cax, label="occupancy probability")
    plot_trajectories(
        ax, predicted, corrected, groundtruth=groundtruth, optimized=optimized, robot=robot, legend=legend
    )
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    if title:
        ax.set_title(title)
    return fig


def _observed(grid, width: int = 800, height: int = 800, margin: float = 1.0):
    """The probability image shrunk by :func:`_pooled` to at most ``width`` x ``height``
    pixels, and its extent (m): a growable grid cropped to the cells it has observed plus
    ``margin`` m (its long rays grow it far beyond the mapped area); a fixed grid whole, as
    the thesis drew it. The margin may reach past the growable grid's box (which ends at the
    last cell updated): it is drawn unknown there. A large growable (tiled) map is read in
    blocks of rows, so that no dense copy of it is made."""
    rows, cols = grid.shape
    i0, i1, j0, j1 = 0, rows, 0, cols
    box = grid.observed_box() if getattr(grid, "growable", False) else None
    if box is not None:
        m = int(np.ceil(margin / grid.resolution))
        i0, i1, j0, j1 = box[0] - m, box[1] + m, box[2] - m, box[3] + m
    x0, y0 = grid.origin
    c = grid.resolution
    extent = (x0 + j0 * c, x0 + j1 * c, y0 + i0 * c, y0 + i1 * c)
    if box is None:
        return _pooled(grid.probability(), width, height), extent
    k = int(np.ceil(max((j1 - j0) / width, (i1 - i0) / height)))
    if k <= 1:
        return grid.probability_window(i0, i1, j0, j1), extent
    # _pooled block by block: whole k-row strips, as many as fit 2^22 cells at a time.
    n_rows, n_cols = ((i1 - i0) // k) * k, ((j1 - j0) // k) * k
    step = max(1, (1 << 22) // (n_cols * k)) * k
    strips = [
        _pooled_blocks(grid.probability_window(i0 + r, i0 + min(r + step, n_rows), j0, j0 + n_cols), k)
        for r in range(0, n_rows, step)
    ]
    return np.concatenate(strips, axis=0), extent


def _pooled_blocks(p: np.ndarray, k: int) -> np.ndarray:
    """k x k blocks of ``p`` (whose sides are multiples of k): the highest probability of a
    block holding an occupied cell, else its lowest."""
    b = p.reshape(p.shape[0] // k, k, p.shape[1] // k, k)
    hi, lo = b.max(axis=(1, 3)), b.min(axis=(1, 3))
    return np.where(hi > 0.5, hi, lo)


def _pooled(p: np.ndarray, width: int = 800, height: int = 800) -> np.ndarray:
    """A large map shrunk for display by blocks to at most ``width`` x ``height`` pixels: a
    block shows its highest probability when it holds an occupied cell, else its lowest, so
    that one-cell walls stay visible (plain resampling averages them away)."""
    k = int(np.ceil(max(p.shape[1] / width, p.shape[0] / height)))
    if k <= 1:
        return p
    rows, cols = (p.shape[0] // k) * k, (p.shape[1] // k) * k
    return _pooled_blocks(p[:rows, :cols], k)


def _xy(traj) -> Optional[np.ndarray]:
    if traj is None:
        return None
    a = np.asarray(traj, dtype=float)
    if a.ndim != 2 or len(a) == 0:
        return None
    return a[:, 1:3] if a.shape[1] >= 4 else a[:, :2]


def plot_trajectories(
    ax, predicted=None, corrected=None, *, groundtruth=None, optimized=None, robot=None, legend: str = "below"
) -> None:
    """Add the thesis's trajectory lines and the robot's red dot to ``ax``: the loop-closed
    trajectory (when given) wide, solid orange and underneath, the ground truth thin blue,
    the predicted black dashed and the corrected green dashed on top, so that each stays
    visible where they overlap. ``legend``: "below" the axes (outside the map), "inside",
    or "none"."""
    p, c, g, o = _xy(predicted), _xy(corrected), _xy(groundtruth), _xy(optimized)
    if o is not None:
        ax.plot(o[:, 0], o[:, 1], "-", color="tab:orange", lw=3.0, alpha=0.8, zorder=2, label="loop-closed")
    if g is not None:
        ax.plot(g[:, 0], g[:, 1], color="tab:blue", lw=1.0, alpha=0.8, zorder=3, label="ground truth")
    if p is not None:
        ax.plot(p[:, 0], p[:, 1], "k--", lw=1.2, zorder=4, label="predicted")
    if c is not None:
        ax.plot(c[:, 0], c[:, 1], "--", color="limegreen", lw=1.4, dashes=(4, 2), zorder=5, label="corrected")
    last = o if o is not None else c
    dot = robot if robot is not None else (last[-1] if last is not None else None)
    if dot is not None:
        ax.plot([dot[0]], [dot[1]], "o", color="red", ms=6, zorder=6, label="robot")
    if legend == "none" or not any(x is not None for x in (p, c, g, o)):
        return
    if legend == "inside":
        ax.legend(loc="upper right", fontsize=8)
    else:
        n = len(ax.get_legend_handles_labels()[0])
        ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.11), ncol=min(n, 5), fontsize=8, frameon=False)


class LiveView:
    """A matplotlib window refreshed at most ``rate`` times a second (the thesis: about 30)."""

    def __init__(self, rate: float = 30.0, title: str = "lidarmap"):
        import matplotlib.pyplot as plt
        import time

        self._plt, self._time = plt, time
        plt.ion()
        self.fig, self.ax = plt.subplots(figsize=(6.4, 5.6))
        self.fig.canvas.manager.set_window_title(title) if getattr(self.fig.canvas, "manager", None) else None
        self._period = 1.0 / rate
        self._title = title
        self._last = 0.0
        self._cbar = False

    def update(self, mapper, force: bool = False) -> None:
        now = self._time.monotonic()
        if not force and now - self._last < self._period:
            return
        self._last = now
        self.ax.clear()
        title = f"{self._title}: {mapper.stats.revolutions} revolutions, {mapper.stats.aligned} aligned"
        plot_map(mapper.grid, mapper.predicted, mapper.corrected, ax=self.ax, colorbar=not self._cbar, title=title)
        self._cbar = True
        self.fig.canvas.draw_idle()
        self._plt.pause(0.001)

    def close(self) -> None:
        self._plt.close(self.fig)


class PngRedraw:
    """PNG images of a figure whose few changing artists are redrawn over a cached background
    (blitting), for a figure updated many times, as the tuning notebook's is at every slider
    step. The axes, ticks, labels and legends are drawn once: keep the axes' limits fixed.

    ``dynamic``: the artists that change (images, lines, titles); they are left out of the
    background and drawn on it at every :meth:`png`.
    """

    def __init__(self, fig, dynamic, dpi: float = 72.0):
        from matplotlib.backends.backend_agg import FigureCanvasAgg

        self.fig, self.dynamic = fig, list(dynamic)
        fig.set_dpi(dpi)
        self.canvas = FigureCanvasAgg(fig)
        for a in self.dynamic:
            a.set_visible(False)
        self.canvas.draw()
        self.background = self.canvas.copy_from_bbox(fig.bbox)
        for a in self.dynamic:
            a.set_visible(True)

    def png(self) -> bytes:
        """The figure now, as PNG bytes (fast zlib level)."""
        import io

        from PIL import Image

        self.canvas.restore_region(self.background)
        renderer = self.canvas.get_renderer()
        for a in self.dynamic:
            a.draw(renderer)
        buf = io.BytesIO()
        Image.frombuffer("RGBA", self.canvas.get_width_height(), self.canvas.buffer_rgba(), "raw", "RGBA", 0, 1).save(
            buf, format="png", compress_level=1
        )
        return buf.getvalue()
