"""Live mapping: chunks from a live source (a robot link or an X4 on a serial port) into the
Mapper, with an optional window that redraws the map as it grows."""
from __future__ import annotations

import time
from typing import Any, Callable, Dict, Optional

from .. import plots

__all__ = ["LiveView", "map_live"]


class LiveView(plots.LiveView):
    """The demo's map window (:class:`lidarmap.plots.LiveView`: the occupancy probability,
    the predicted and corrected trajectories and the robot) bound to ``mapper``, redrawn at
    most ``fps`` times a second."""

    def __init__(self, mapper, fps: float = 5.0):
        super().__init__(rate=fps, title="lidarmap run")
        self._mapper = mapper

    @property
    def open(self) -> bool:
        """False once the user has closed the window."""
        return self._plt.fignum_exists(self.fig.number)

    def update(self, force: bool = False) -> None:  # type: ignore[override]
        super().update(self._mapper, force)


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
    summary["revolutions"] += mapper.finish()
    mapper.close_loops()
    summary["seconds"] = time.monotonic() - start
    if view is not None and view.open:
        view.update(force=True)
    return summary
