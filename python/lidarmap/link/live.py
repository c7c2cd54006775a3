"""Live mapping: chunks from a live source (a robot link or an X4 on a serial port) into the
Mapper, with an optional window that redraws the map as it grows."""
from __future__ import annotations

import time
from typing import Any, Callable, Dict, Optional

__all__ = ["LiveView", "map_live"]


class LiveView:
    """A matplotlib window with the occupancy probability (occupied dark, as the thesis
    shows it), the predicted (black dashed) and corrected (green dashed) trajectories and
    the robot (red dot), redrawn at most ``fps`` times a second."""

    def __init__(self, mapper, fps: float = 5.0):
        import matplotlib.pyplot as plt

        self._plt = plt
        self._mapper = mapper
        self._period = 1.0 / fps
        self._next = 0.0
        plt.ion()
        self.fig, self.ax = plt.subplots(figsize=(7, 7))
        self._image = None
        (self._predicted,) = self.ax.plot([], [], "k--", lw=1, label="predicted")
        (self._corrected,) = self.ax.plot([], [], "g--", lw=1, label="corrected")
        (self._robot,) = self.ax.plot([], [], "ro", ms=5)
        self.ax.set_xlabel("x (m)")
        self.ax.set_ylabel("y (m)")
        self.ax.legend(loc="upper right")

    @property
    def open(self) -> bool:
        """False once the user has closed the window."""
        return self._plt.fignum_exists(self.fig.number)

    def update(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now < self._next:
            return
        self._next = now + self._period
        grid = self._mapper.grid
        p = grid.probability()
        if self._image is None or self._image.get_array().shape != p.shape:
            if self._image is not None:
                self._image.remove()
            self._image = self.ax.imshow(p, cmap="gray_r", origin="lower", extent=grid.extent, vmin=0, vmax=1)
        else:
            self._image.set_data(p)
            self._image.set_extent(grid.extent)
        for line, traj in ((self._predicted, self._mapper.predicted), (self._corrected, self._mapper.corrected)):
            if len(traj):
                line.set_data(traj[:, 1], traj[:, 2])
        if len(self._mapper.corrected):
            self._robot.set_data([self._mapper.corrected[-1, 1]], [self._mapper.corrected[-1, 2]])
        self.fig.canvas.draw_idle()
        self._plt.pause(0.001)


def map_live(source, mapper, *, duration: Optional[float] = None, view: Optional[LiveView] = None,
             poll_timeout: float = 0.1, on_chunk: Optional[Callable[[Any], None]] = None) -> Dict[str, Any]:
    """Feed ``mapper`` with ``source.poll()`` chunks until ``duration`` s have passed (None:
    until Ctrl-C or the window is closed); then ``mapper.finish()`` and ``mapper.close_loops()``. Returns a summary:
    seconds, revolutions, samples, chunks and whether it was interrupted."""
    start = time.monotonic()
    summary = {"seconds": 0.0, "revolutions": 0, "lidar_samples": 0, "chunks": 0, "interrupted": False}
    try:
        while duration is None or time.monotonic() - start < duration:
            chunk = source.poll(poll_timeout)
            if len(chunk.lidar) or len(chunk.gyro) or len(chunk.encoders) or len(chunk.commands):
                summary["revolutions"] += int(mapper.feed(chunk))
                summary["lidar_samples"] += len(chunk.lidar)
                summary["chunks"] += 1
                if on_chunk is not None:
                    on_chunk(chunk)
            if view is not None:
                if not view.open:
                    break
                view.update()
    except KeyboardInterrupt:
        summary["interrupted"] = True
    flushed = mapper.finish()
    if isinstance(flushed, int):
        summary["revolutions"] += flushed
    mapper.close_loops()
    summary["seconds"] = time.monotonic() - start
    if view is not None and view.open:
        view.update(force=True)
    return summary
