"""Live mapping: chunks from a live source (a robot link or an X4 on a serial port) into the
Mapper, with an optional window that redraws the map as it grows, keys that drive the
robot, and a watch on the link (a robot that went away, a robot that serves someone else).

Every chunk goes to the mapper through :func:`lidarmap.mapping.pipeline.feed_chunk`, the
function a replay of the run's recording uses too, and :func:`map_live` closes the source
and maps what was still on its way before it finishes: so the recording holds exactly what
was mapped, and replaying it gives the same trajectory and map.
"""

from __future__ import annotations

import threading
import time
from typing import Any, Callable, Dict, Optional

from .. import plots
from ..mapping.pipeline import feed_chunk

__all__ = ["LinkWatch", "LiveView", "map_live"]


class LiveView(plots.LiveView):
    """The demo's map window (:class:`lidarmap.plots.LiveView`: the occupancy probability,
    the predicted and corrected trajectories and the robot) bound to ``mapper``, redrawn at
    most ``fps`` times a second, with a line of ``caption()`` (link health, the last command)
    above the map. ``on_key(name)`` gets every key pressed in the window (matplotlib's key
    names: "up", "w", " ", "escape", ...); the keys it may use are taken off matplotlib's
    own shortcuts."""

    def __init__(
        self,
        mapper,
        fps: float = 5.0,
        *,
        caption: Optional[Callable[[], str]] = None,
        on_key: Optional[Callable[[str], None]] = None,
    ):
        if on_key is not None:
            _free_keys()
        super().__init__(rate=fps, title="lidarmap run")
        self._mapper = mapper
        self._caption = caption
        if on_key is not None:
            self.fig.canvas.mpl_connect("key_press_event", lambda event: event.key and on_key(event.key))

    @property
    def open(self) -> bool:
        """False once the user has closed the window."""
        return self._plt.fignum_exists(self.fig.number)

    def update(self, force: bool = False) -> None:  # type: ignore[override]
        if self._caption is not None:
            self.fig.suptitle(self._caption(), fontsize=9)
        super().update(self._mapper, force)


def _free_keys() -> None:
    """Take the driving keys off matplotlib's default shortcuts (s saves, left goes back...)."""
    import matplotlib

    from .drive import KEY_CODES

    for name, keys in matplotlib.rcParams.items():
        if name.startswith("keymap.") and isinstance(keys, list):
            matplotlib.rcParams[name] = [k for k in keys if k not in KEY_CODES and k != "q"]


class LinkWatch:
    """Watches a live source between polls: tells when the robot went away and came back
    (``status(line)``), and ends the run when it stayed away ``give_up`` s, or when a
    connected robot has sent nothing for ``busy_after`` s (it serves another client).

    A source without ``connected`` (a serial port) is never given up on."""

    def __init__(
        self,
        source,
        *,
        give_up: Optional[float] = None,
        busy_after: Optional[float] = None,
        status: Optional[Callable[[str], None]] = None,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.source, self.give_up, self.busy_after = source, give_up, busy_after
        self._status = status or (lambda line: None)
        self._clock = clock
        self._lost_at: Optional[float] = None
        self._since = clock()
        self.reason = ""  # why the run should end, in words ("" while it goes on)

    def check(self) -> Optional[str]:
        """None while the run goes on, else "gone" or "busy" (and :attr:`reason` says why)."""
        connected = getattr(self.source, "connected", None)
        if connected is None:
            return None
        now = self._clock()
        if getattr(self.source, "refusal", None):
            connected = True  # closed by a robot that had no slot: said below, not a robot gone
        if not connected:
            if self._lost_at is None:
                self._lost_at = now
                wait = "" if self.give_up is None else f"; giving up after {self.give_up:g} s"
                self._status(f"the robot is gone: reconnecting{wait}")
            elif self.give_up is not None and now - self._lost_at >= self.give_up:
                self.reason = f"the robot has been gone for {now - self._lost_at:.0f} s"
                return "gone"
            return None
        refusal = getattr(self.source, "refusal", None)
        if refusal:
            self.reason = f"the robot refused the connection: {refusal}"
            return "busy"
        if self._lost_at is not None:
            self._status(f"reconnected after {now - self._lost_at:.1f} s")
            self._lost_at = None
        stats = self.source.stats() if hasattr(self.source, "stats") else {}
        if self.busy_after is not None and stats.get("bytes_received", 1) == 0 and now - self._since >= self.busy_after:
            self.reason = (
                f"the robot accepted the connection but has sent nothing for {now - self._since:.0f} s: "
                "another client holds it"
            )
            return "busy"
        return None


def map_live(
    source,
    mapper,
    *,
    duration: Optional[float] = None,
    view: Optional[LiveView] = None,
    poll_timeout: float = 0.1,
    on_chunk: Optional[Callable[[Any], None]] = None,
    stop: Optional[threading.Event] = None,
    watch: Optional[LinkWatch] = None,
    on_step: Optional[Callable[[], None]] = None,
) -> Dict[str, Any]:
    """Feed ``mapper`` with ``source.poll()`` chunks until ``duration`` s have passed (None:
    until Ctrl-C, ``stop`` is set, the window is closed or ``watch`` ends the run); then
    close the source (when it has ``close``), map what it still held, ``mapper.finish()``
    and ``mapper.close_loops()``. ``on_step()`` runs between polls (keys to read). Returns a
    summary: seconds, revolutions, lidar_samples, chunks, interrupted (Ctrl-C), stopped
    (``stop``), ended (the watch's "gone" or "busy", else "") and reason."""
    start = time.monotonic()
    summary: Dict[str, Any] = {
        "seconds": 0.0,
        "revolutions": 0,
        "lidar_samples": 0,
        "chunks": 0,
        "interrupted": False,
        "stopped": False,
        "ended": "",
        "reason": "",
    }
    try:
        while duration is None or time.monotonic() - start < duration:
            if stop is not None and stop.is_set():
                summary["stopped"] = True
                break
            _take(summary, mapper, source.poll(poll_timeout), on_chunk)
            if on_step is not None:
                on_step()
            ended = watch.check() if watch is not None else None
            if ended:
                summary["ended"], summary["reason"] = ended, watch.reason
                break
            if view is not None:
                if not view.open:
                    break
                view.update()
    except KeyboardInterrupt:
        summary["interrupted"] = True
    if hasattr(source, "close"):
        source.close()  # the rest of what arrived is published, and the recording ends with it
        _take(summary, mapper, source.poll(0.0), on_chunk)
    summary["revolutions"] += mapper.finish()
    mapper.close_loops()
    summary["seconds"] = time.monotonic() - start
    if view is not None and view.open:
        view.update(force=True)
    return summary


def _take(summary: Dict[str, Any], mapper, chunk, on_chunk) -> None:
    if len(chunk.lidar) or len(chunk.gyro) or len(chunk.encoders) or len(chunk.commands):
        summary["revolutions"] += feed_chunk(mapper, chunk)
        summary["lidar_samples"] += len(chunk.lidar)
        summary["chunks"] += 1
        if on_chunk is not None:
            on_chunk(chunk)
