"""A mapping run in the Rerun viewer (PyPI ``rerun-sdk``, the optional extra ``viewer``).

``--viewer rerun`` on ``demo`` and ``replay`` logs, on a timeline ``time`` (the run's
seconds): each scan's returns in the world frame at its corrected pose (``world/scan``; for
a live run without a recording, the keyframes' scans at theirs), the
predicted, corrected and loop-closed trajectories and the ground truth
(``world/trajectory/*``), the loop edges (``world/loops``), the map's occupied cells
(``world/map``) and the EKF's standard deviations over time (``ekf/sigma_x``, ``sigma_y`` in
m, ``sigma_theta`` in deg). With ``--save-rrd F`` it goes to a file that ``rerun F`` opens;
without, a viewer is spawned. ``demo`` and ``replay`` log the run when it has been mapped;
``run`` logs as it maps (:class:`LiveRerun`).
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Optional

import numpy as np

from ..errors import MissingExtraError

__all__ = ["INSTALL_HINT", "LiveRerun", "log_run"]

INSTALL_HINT = "the Rerun viewer needs the rerun-sdk package: pip install 'lidarmap[viewer]'"


def _rerun():
    try:
        import rerun as rr
    except ImportError:
        raise MissingExtraError(INSTALL_HINT) from None
    return rr


def _scans(run):
    """Each revolution's (ranges m, angles rad), in the order of the mapper's poses, or None."""
    rec = run.info.get("recording")
    if rec is not None and len(rec.lidar):
        from ..mapping.assembly import RevolutionAssembler

        asm = RevolutionAssembler()
        revs = asm.take(rec.lidar)
        last = asm.finish()
        return [(r.range, r.angle) for r in revs + ([last] if last is not None else [])]
    log = run.info.get("log")
    if log is not None:
        return [(log.ranges[k], log.angles[k]) for k in range(len(log))]
    return None


def _keyframe_scans(m):
    """{revolution index: points (N, 2) in the sensor frame} of the mapper's keyframes, for a
    run whose revolutions are not at hand (a live run without a recording), or None."""
    store = getattr(m, "keyframes", None)
    if store is None or not len(store):
        return None
    return dict(zip(store.revolutions, store.scans))


def _placed(pose, pts: np.ndarray) -> np.ndarray:
    x, y, th = pose
    c, s = math.cos(th), math.sin(th)
    return np.column_stack([x + c * pts[:, 0] - s * pts[:, 1], y + s * pts[:, 0] + c * pts[:, 1]])


def _world_points(pose, ranges, angles, min_range: float, max_range: float) -> np.ndarray:
    ok = (ranges > min_range) & (ranges <= max_range)
    r, a = ranges[ok], angles[ok]
    x, y, th = pose
    return np.column_stack([x + r * np.cos(a + th), y + r * np.sin(a + th)])


def log_run(run, *, save: Optional[str] = None, spawn: bool = True, app_id: str = "lidarmap") -> Optional[Path]:
    """Log a :class:`~lidarmap.mapping.pipeline.MappingRun` to Rerun; see the module docstring.

    ``save``: an ``.rrd`` file to write (else a viewer is spawned when ``spawn``). Returns the
    file written, or None. Raises MissingExtraError without ``rerun-sdk``.
    """
    rr = _rerun()
    m = run.mapper
    rr.init(app_id, spawn=False)
    if save is not None:
        rr.save(str(save))
    elif spawn:
        rr.spawn()
    corrected, cov = m.corrected, m.covariances
    scans = _scans(run)
    keyframe_scans = None if scans is not None else _keyframe_scans(m)
    sc = m.config.scan
    for k, (t, x, y, th) in enumerate(corrected):
        rr.set_time("time", duration=float(t))
        rr.log("world/robot", rr.Points2D([[x, y]], radii=0.05, colors=[[220, 30, 30]]))
        pts = None
        if scans is not None and k < len(scans):
            pts = _world_points((x, y, th), *scans[k], sc.min_range, sc.max_range)
        elif keyframe_scans is not None and k in keyframe_scans:
            pts = _placed((x, y, th), keyframe_scans[k])
        if pts is not None:
            rr.log("world/scan", rr.Points2D(pts, radii=0.01, colors=[[30, 120, 220]]))
        if k < len(cov):
            s = np.sqrt(np.clip(np.diag(cov[k]), 0.0, None))
            rr.log("ekf/sigma_x", rr.Scalars(float(s[0])))
            rr.log("ekf/sigma_y", rr.Scalars(float(s[1])))
            rr.log("ekf/sigma_theta", rr.Scalars(math.degrees(float(s[2]))))
    _log_summary(rr, run)
    if save is not None:
        rr.disconnect()
        return Path(save)
    return None


def _log_summary(rr, run) -> None:
    """The whole trajectories, the loop edges and the map, as they are at the end of the run."""
    m = run.mapper
    trajectories = {
        "predicted": (m.predicted, [0, 0, 0]),
        "corrected": (m.corrected, [0, 160, 0]),
        "optimized": (m.optimized, [255, 140, 0]),
        "groundtruth": (run.groundtruth, [120, 120, 120]),
    }
    for name, (traj, colour) in trajectories.items():
        if traj is not None and len(traj) > 1:
            rr.log(
                f"world/trajectory/{name}", rr.LineStrips2D([np.asarray(traj)[:, 1:3]], colors=[colour]), static=True
            )
    _log_loops(rr, m)
    _log_map(rr, m.grid)


class LiveRerun:
    """A live run in Rerun while it maps (``lidarmap run --viewer rerun``): :meth:`update`,
    called between polls, logs at most every ``interval`` s (wall clock) the revolutions
    mapped since -- the robot's pose and the EKF's standard deviations on the timeline
    ``time``, each new keyframe's scan at its pose -- and
    every ``map_interval`` s the map's occupied cells; :meth:`finish` logs what
    :func:`log_run` ends with (trajectories, loop edges, map) into the same recording.
    ``save``: an ``.rrd`` file (else a viewer is spawned when ``spawn``)."""

    def __init__(
        self,
        mapper,
        *,
        save: Optional[str] = None,
        spawn: bool = True,
        interval: float = 0.5,
        map_interval: float = 5.0,
        app_id: str = "lidarmap",
    ):
        import time

        self._rr = rr = _rerun()
        rr.init(app_id, spawn=False)
        if save is not None:
            rr.save(str(save))
        elif spawn:
            rr.spawn()
        self.save, self.mapper = save, mapper
        self.interval, self.map_interval = float(interval), float(map_interval)
        self.open = True  # map_live's view protocol
        self._clock = time.monotonic
        self._next = self._next_map = -math.inf
        self._rows = 0  # revolutions logged
        self._keyframes = 0  # keyframe scans logged

    def update(self, force: bool = False) -> None:
        now = self._clock()
        if not force and now < self._next:
            return
        self._next = now + self.interval
        rr, m = self._rr, self.mapper
        corrected, cov = m.corrected, m.covariances
        for k in range(self._rows, len(corrected)):
            t, x, y, _ = corrected[k]
            rr.set_time("time", duration=float(t))
            rr.log("world/robot", rr.Points2D([[x, y]], radii=0.05, colors=[[220, 30, 30]]))
            if k < len(cov):
                s = np.sqrt(np.clip(np.diag(cov[k]), 0.0, None))
                rr.log("ekf/sigma_x", rr.Scalars(float(s[0])))
                rr.log("ekf/sigma_y", rr.Scalars(float(s[1])))
                rr.log("ekf/sigma_theta", rr.Scalars(math.degrees(float(s[2]))))
        self._rows = len(corrected)
        store = getattr(m, "keyframes", None)
        if store is not None:
            for r, pts in zip(store.revolutions[self._keyframes :], store.scans[self._keyframes :]):
                if r < len(corrected):
                    rr.set_time("time", duration=float(corrected[r, 0]))
                    rr.log(
                        "world/scan", rr.Points2D(_placed(corrected[r, 1:], pts), radii=0.01, colors=[[30, 120, 220]])
                    )
                    self._keyframes += 1
        if force or now >= self._next_map:
            self._next_map = now + self.map_interval
            _log_map(self._rr, m.grid)

    def finish(self, run) -> Optional[Path]:
        """Log the end of ``run`` (a :class:`~lidarmap.mapping.pipeline.MappingRun` of this
        mapper) and close a saved file; returns it, or None."""
        self.update(force=True)
        _log_summary(self._rr, run)
        if self.save is not None:
            self._rr.disconnect()
            return Path(self.save)
        return None


def _log_loops(rr, m) -> None:
    kf = getattr(getattr(m, "keyframes", None), "revolutions", None)  # keyframe -> its revolution
    kf = list(getattr(m, "_keyframe_revolution", []) if kf is None else kf)
    res = m.loop_result
    if res is None or not res.closures or m.optimized is None:
        return
    opt = m.optimized[:, 1:3]
    edges = [[opt[kf[c.old]], opt[kf[c.new]]] for c in res.closures if c.old < len(kf) and c.new < len(kf)]
    if edges:
        rr.log("world/loops", rr.LineStrips2D(edges, colors=[[200, 0, 200]]), static=True)


def _log_map(rr, grid) -> None:
    """The occupied cells (p > 0.65) as points at their centres, m."""
    p = grid.probability()
    i, j = np.nonzero(p > 0.65)
    ox, oy = grid.origin
    res = grid.resolution
    pts = np.column_stack([ox + (j + 0.5) * res, oy + (i + 0.5) * res])
    rr.log("world/map", rr.Points2D(pts, radii=res / 2, colors=[[20, 20, 20]]), static=True)
