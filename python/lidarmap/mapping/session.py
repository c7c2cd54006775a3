"""Sessions: keep a mapping run and go on with it later.

:func:`save_session` writes ``session.lmsession`` beside ``map.*``: a NumPy ``.npz`` archive
(zip) holding the configuration (YAML), the trajectories, the keyframes -- their poses (after
loop closure when it ran), their own scans and their merged views -- and the revolutions
before the first keyframe. :func:`load_session` (also ``Mapper.load_session``) gives back a
mapper that continues from the session's last pose: its keyframes are in the loop search and
the local map, its map is redrawn from the views, and new data -- a new recording, whose
gyro and encoders start again -- extends it. ``close_loops()`` then closes loops between the
old part and the new.

>>> import tempfile
>>> from lidarmap.mapping.pipeline import feed_recording
>>> from lidarmap.sim import load_scenario
>>> rec = load_scenario("thesis-a").run(seed=0)
>>> first = Mapper()
>>> feed_recording(first, rec.between(0.0, 4.0)); _ = first.close_loops()
>>> path = save_session(first, tempfile.mkdtemp())
>>> later = load_session(path)
>>> len(later.corrected) == len(first.corrected)
True
"""

from __future__ import annotations

import io
import json
from pathlib import Path
from typing import Optional, Union

import numpy as np

from ..config import MapperConfig
from ..core.se2 import wrap_angle
from ..errors import LogFormatError
from .mapper import Mapper

__all__ = ["SESSION_FILE", "load_session", "save_session"]

SESSION_FILE = "session.lmsession"
_FORMAT = "lidarmap-session"
_VERSION = 1


def _keyframe_poses(mapper: Mapper) -> np.ndarray:
    """Keyframe poses (K, 3): the loop-closed ones when close_loops ran, else the EKF's."""
    kf = np.asarray(mapper.keyframes.revolutions, dtype=np.intp)
    traj = mapper.optimized if mapper.optimized is not None else mapper.corrected
    return traj[kf, 1:] if len(kf) else np.empty((0, 3))


def save_session(mapper: Mapper, out: Union[str, Path]) -> Path:
    """Write ``mapper``'s session to ``out`` (a folder: ``out/session.lmsession``; a path
    ending in ``.lmsession``: that file). Call after :meth:`Mapper.close_loops` to keep the
    loop-closed keyframe poses. Returns the file's path."""
    p = Path(out)
    if p.suffix != ".lmsession":
        p.mkdir(parents=True, exist_ok=True)
        p = p / SESSION_FILE
    else:
        p.parent.mkdir(parents=True, exist_ok=True)
    kfs = mapper.keyframes
    kfs.compact()
    poses = _keyframe_poses(mapper)
    scans = [np.asarray(s, dtype=np.float64).reshape(-1, 2) for s in kfs.scans]
    view_poses, view_points, view_keyframe = [], [], []
    counts = kfs.view_counts()  # views per keyframe, in the order views() yields them
    owners = np.repeat(np.arange(len(counts)), counts)
    for k, (pose, pts) in zip(owners, kfs.views(poses)):
        view_poses.append(pose)
        view_points.append(pts)
        view_keyframe.append(int(k))
    before = list(kfs.before_first())
    arrays = {
        "predicted": mapper.predicted,
        "corrected": mapper.corrected,
        "covariances": mapper.covariances.reshape(-1, 9),
        "optimized": mapper.optimized if mapper.optimized is not None else np.empty((0, 4)),
        "keyframe_revolutions": np.asarray(kfs.revolutions, dtype=np.int64),
        "keyframe_poses": poses,
        **_ragged("keyframe_scans", scans),
        "view_poses": np.asarray(view_poses, dtype=np.float64).reshape(-1, 3),
        "view_keyframe": np.asarray(view_keyframe, dtype=np.int64),
        **_ragged("view_points", view_points),
        "before_revolutions": np.asarray([r for r, _ in before], dtype=np.int64),
        **_ragged("before_points", [pts for _, pts in before]),
    }
    head = {"format": _FORMAT, "version": _VERSION, "config": mapper.config.to_yaml(), "ekf_P": mapper.ekf.P.tolist()}
    if mapper.calibration is not None:
        head["calibration"] = mapper.calibration.state()  # sessions without it load as before
    arrays["head"] = np.frombuffer(json.dumps(head).encode("utf-8"), dtype=np.uint8)
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    p.write_bytes(buf.getvalue())
    return p


def _ragged(name: str, parts) -> dict:
    """Point sets of different lengths as one (M, 2) array and offsets (K + 1,)."""
    parts = [np.asarray(a, dtype=np.float64).reshape(-1, 2) for a in parts]
    offsets = np.cumsum([0] + [len(a) for a in parts]).astype(np.int64)
    data = np.concatenate(parts) if parts else np.empty((0, 2))
    return {name: data, name + "_offsets": offsets}


def _unragged(data, name: str):
    pts, off = data[name], data[name + "_offsets"]
    return [pts[off[k] : off[k + 1]] for k in range(len(off) - 1)]


def _read(path: Path):
    try:
        data = dict(np.load(path, allow_pickle=False))
        head = json.loads(bytes(data.pop("head")).decode("utf-8"))
    except (OSError, ValueError, KeyError) as exc:
        raise LogFormatError(path, None, f"not a lidarmap session ({exc})") from None
    if head.get("format") != _FORMAT or not isinstance(head.get("version"), int):
        raise LogFormatError(path, None, "not a lidarmap session (no lidarmap-session header)")
    if head["version"] > _VERSION:
        raise LogFormatError(path, None, f"session version {head['version']} is newer than this reader's ({_VERSION})")
    return head, data


class ContinuedMapper(Mapper):
    """A :class:`Mapper` that goes on from a saved session (see :func:`load_session`). The
    new data's gyro yaw is counted from its first reading: a new session's robot starts its
    yaw again, and it starts where the saved session ended."""

    _yaw0: Optional[float] = None

    def feed(self, recording) -> int:
        if self._yaw0 is None and len(recording.gyro):
            self._yaw0 = float(recording.gyro.yaw[0])
        return super().feed(recording)

    def _gyro_heading(self, t: float) -> Optional[float]:
        yaw = self.motion.gyro_yaw_at(t)
        if yaw is None or self._yaw0 is None:
            return None
        return float(wrap_angle(self.start[2] + yaw - self._yaw0))


def open_session(path: Union[str, Path], config: Optional[MapperConfig] = None):
    """(file, header, arrays, configuration) of the session at ``path`` (a folder holding
    ``session.lmsession``, or the file); the configuration is ``config`` when given, else the
    session's own."""
    p = Path(path)
    if p.is_dir():
        p = p / SESSION_FILE
    if not p.is_file():
        raise FileNotFoundError(f"{p}: no session file (lidarmap saves one as {SESSION_FILE} beside map.*)")
    head, d = _read(p)
    if config is None:
        import yaml

        config = MapperConfig.from_dict(yaml.safe_load(head["config"]), where=f"{p}: config")
    return p, head, d, config


def load_session(path: Union[str, Path], config: Optional[MapperConfig] = None) -> Mapper:
    """A mapper that continues the session at ``path`` (a folder holding ``session.lmsession``,
    or the file): from its last pose (loop-closed when it was saved so), with its keyframes,
    trajectories and map. ``config``: the session's own by default. New revolutions are
    numbered on after the saved ones; :meth:`Mapper.close_loops` searches loops over all
    keyframes. Raises LogFormatError for a file that is not a session."""
    _, head, d, config = open_session(path, config)
    corrected, optimized = d["corrected"], d["optimized"]
    last = optimized if len(optimized) else corrected
    start = last[-1, 1:] if len(last) else np.zeros(3)
    m = ContinuedMapper(config, start=start)
    m.ekf.reset(start, np.asarray(head["ekf_P"], dtype=np.float64))
    if m.calibration is not None and isinstance(head.get("calibration"), dict):
        try:
            m.calibration.restore(head["calibration"])
        except (KeyError, TypeError, ValueError) as exc:
            raise LogFormatError(path, None, f"session's odometry calibration: {exc}") from None
    for row in d["predicted"]:
        m._predicted.append(row)
    for row in optimized if len(optimized) else corrected:
        m._corrected.append(row)
    for row in d["covariances"]:
        m._covariances.append(row)
    _restore_keyframes(m, d)
    return m


def _restore_keyframes(m: Mapper, d) -> None:
    """Keyframes into the loop search and the local map; the map drawn from their views."""
    poses, revs = d["keyframe_poses"], d["keyframe_revolutions"]
    scans, views = _unragged(d, "keyframe_scans"), _unragged(d, "view_points")
    for r, pts in zip(d["before_revolutions"], _unragged(d, "before_points")):
        m.keyframes.add_revolution(int(r), m.corrected[int(r), 1:], pts)
        m.grid.insert(m.corrected[int(r), 1:], pts)
    view_kf = d["view_keyframe"]
    for k in range(len(revs)):
        own = np.flatnonzero(view_kf == k)
        # A revisit's keyframe (an empty scan and no views) stays one: its node, no scan.
        m.keyframes.add_keyframe(int(revs[k]), poses[k], scans[k], keep=bool(len(scans[k]) or len(own)))
        for v in own:
            m.keyframes.add_revolution(int(revs[k]), d["view_poses"][v], views[v])
            m.grid.insert(d["view_poses"][v], views[v])
    kept = [k for k in range(len(revs)) if len(scans[k])]  # revisits' keyframes hold no scan
    for k in kept[-m.config.icp.local_map_keyframes :]:
        m.local_map.add(poses[k], scans[k])
    m.stats.keyframes = len(revs)
