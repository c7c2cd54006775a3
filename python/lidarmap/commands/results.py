"""What a mapping command does with its run: the files it writes, the numbers it prints
(ATE, heading RMSE, the obstacle table) and the window or viewer it shows."""

from __future__ import annotations

import time
from pathlib import Path
from typing import Optional


def _write_obstacles(run, out: Path) -> Optional[float]:
    """For scenarios with reference boards: obstacles.csv (the thesis's Tables 2-3) and the MAE (mm)."""
    from ..accuracy.metrics import obstacle_table
    from ..accuracy.obstacles import map_obstacle_distances

    sc = run.info.get("scenario")
    if sc is None or not sc.reference_distances:
        return None
    mids = sc.world.landmark_midpoints(sc.sensor_start)
    measured = map_obstacle_distances(run.mapper.grid, sc.sensor_start, mids)
    table = obstacle_table(sc.obstacle_distances(), measured)
    out.mkdir(parents=True, exist_ok=True)
    table.to_csv(out / "obstacles.csv")
    return table.mae_mm


def _finish(run, out: Path, title: str, t0: float, args=None) -> None:
    from ..accuracy.metrics import trajectory_ate

    from ..mapping.session import save_session

    files = run.mapper.save(
        out, groundtruth=run.groundtruth, title=title, dpi=getattr(args, "dpi", 120), size=getattr(args, "size", None)
    )
    files["session"] = save_session(run.mapper, out)  # for --continue and localisation later
    m = run.mapper
    print(
        f"{m.stats.revolutions} revolutions/scans, {m.stats.aligned} aligned, {m.stats.rejected} rejected; "
        f"wall {time.perf_counter() - t0:.2f} s"
    )
    print("health: " + m.stats.health())
    if m.calibration is not None and m.calibration.updates:
        print("odometry calibration: " + m.calibration.summary())
    if run.groundtruth is not None and len(m.corrected) > 1:
        trajectories = [("predicted", m.predicted), ("corrected", m.corrected)]
        if m.optimized is not None and m.loop_result is not None and m.loop_result.closures:
            trajectories.append(("loop-closed", m.optimized))
        for name, traj in trajectories:
            try:
                a = trajectory_ate(traj, run.groundtruth)
                print(
                    f"ATE {name} (SE(2)-aligned RMSE): {a.translation.rmse:.4f} m, max {a.translation.max:.4f} m, "
                    f"{a.matched} poses"
                )
            except ValueError as exc:
                print(f"ATE {name}: {exc}")
        # A turn in place barely moves the centre: only the heading tells the two apart.
        print(
            f"heading RMSE predicted: {_heading_rmse(m.predicted, run.groundtruth):.1f} deg, "
            f"corrected: {_heading_rmse(m.corrected, run.groundtruth):.1f} deg"
        )
    mae = _write_obstacles(run, out)
    if mae is not None:
        print((out / "obstacles.csv").read_text().rstrip())
        print(f"obstacle distance MAE: {mae:.2f} mm")
    print(
        "wrote "
        + ", ".join(sorted(p.name for p in files.values()) + (["obstacles.csv"] if mae is not None else []))
        + f" in {out}"
    )


def _heading_rmse(trajectory, truth) -> float:
    """RMSE (deg) of a trajectory's heading against the truth interpolated at its times."""
    import numpy as np

    th = np.interp(trajectory[:, 0], truth[:, 0], np.unwrap(truth[:, 3]))
    return float(np.degrees(np.sqrt(np.mean((np.unwrap(trajectory[:, 3]) - th) ** 2))))


def _check_viewer(args) -> None:
    """The install hint before minutes of mapping, when the Rerun viewer is asked for and missing."""
    if args.viewer == "rerun" or args.save_rrd:
        from ..viz.rerun import _rerun

        _rerun()


def _show(run, enabled: bool, args=None) -> None:
    if args is not None and (args.viewer == "rerun" or args.save_rrd):
        from ..viz.rerun import log_run

        path = log_run(run, save=args.save_rrd, spawn=enabled)
        if path is not None:
            print(f"wrote {path} (open it with: rerun {path})")
        return
    if not enabled:
        return
    from ..plots import LiveView

    view = LiveView()
    view.update(run.mapper, force=True)
    import matplotlib.pyplot as plt

    plt.ioff()
    plt.show()
