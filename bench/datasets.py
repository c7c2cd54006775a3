"""The dataset benchmark: every public log mapped with one configuration, one table.

    python bench/datasets.py [--data DIR] [--out out/datasets] [--only NAME ...] [--jobs N]
                             [--scan-only] [--preset default] [--config FILE]

Replays every log under the data directory (default ``../shared/data`` beside the
repository, or ``$LIDARMAP_DATA``) through ``lidarmap.pipeline.replay`` with the same
configuration, and writes

- ``datasets.md``: one Markdown table -- scans, % aligned, real-time factor, ATE of the
  odometry / corrected / loop-closed trajectories against the log's reference poses
  (SE(2)-aligned RMSE, poses paired by scan order, so broken stamps do not matter), the
  Kümmerle relation error where a ``.relations`` file exists, and for logs without
  reference poses the map sharpness: distinct 5 cm cells hit by all returns placed with
  each trajectory (fewer is sharper);
- ``datasets.json``: the same figures, machine-readable;
- ``contact_sheet.png``: every map beside its reference map (``radish/*-corrected.png``).

``--scan-only`` drops the odometry of every log (the mapper then gets motion from
matching alone). It is the regression net of the mapper: run it before and after every
change to mapping.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
import traceback
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path
from typing import Dict, List, Optional

import numpy as np

REPO = Path(__file__).resolve().parents[1]


@dataclass(frozen=True)
class Dataset:
    name: str
    log: str  # path relative to the data directory
    relations: Optional[str] = None
    reference_map: Optional[str] = None
    x4: bool = False  # the thesis's sensor family: >= 90 % aligned is the target


DATASETS = [
    Dataset("mit-csail", "mit-csail/mit-csail.clf.gz", relations="mit-csail/mit-csail.relations"),
    Dataset("csail-corrected", "mit-csail/csail-corrected.log.gz"),
    Dataset("intel", "intel/intel-corrected.log.gz"),
    Dataset("aces", "aces/aces-corrected.log.gz"),
    Dataset("seattle", "radish/seattle-corrected.log.gz", reference_map="radish/seattle-corrected.png"),
    Dataset("acapulco", "radish/acapulco-corrected.log.gz", reference_map="radish/acapulco-corrected.png"),
    Dataset(
        "infinite-corridor",
        "radish/infinite-corridor-corrected.log.gz",
        reference_map="radish/infinite-corridor-corrected.png",
    ),
    Dataset(
        "freiburg-campus",
        "radish/freiburg-campus-corrected.log.gz",
        reference_map="radish/freiburg-campus-corrected.png",
    ),
    Dataset("orebro", "radish/orebro-corrected.log.gz", reference_map="radish/orebro-corrected.png"),
    Dataset("belgioioso", "radish/belgioioso-corrected.log.gz", reference_map="radish/belgioioso-corrected.png"),
    Dataset("breezyslam-exp2", "breezyslam/exp2.dat.gz"),
    Dataset("x4-19-38-28", "ydlidar_x4/ydlidar_x4_2019-05-03-19-38-28.dat.gz", x4=True),
    Dataset("x4-19-42-50", "ydlidar_x4/ydlidar_x4_2019-05-03-19-42-50.dat.gz", x4=True),
]


def data_dir(arg: Optional[str]) -> Path:
    if arg:
        return Path(arg)
    env = os.environ.get("LIDARMAP_DATA")
    return Path(env) if env else REPO.parent / "shared" / "data"


def ate_by_order(estimate: np.ndarray, reference: np.ndarray) -> float:
    """SE(2)-aligned RMSE (m) of (N, >=3) [.., x, y, ..] rows paired by index (broken stamps
    cannot pair them by time): lidarmap.accuracy.metrics.ate on trajectories stamped 0, 1, 2..."""
    from lidarmap.accuracy.metrics import ate

    n = min(len(estimate), len(reference))
    ok = np.isfinite(estimate[:n, 1:3]).all(axis=1) & np.isfinite(reference[:n, 1:3]).all(axis=1)
    if ok.sum() < 2:
        return float("nan")
    k = np.arange(n, dtype=np.float64)[ok]
    est = np.column_stack([k, estimate[:n, 1:3][ok], np.zeros(len(k))])
    ref = np.column_stack([k, reference[:n, 1:3][ok], np.zeros(len(k))])
    return float(ate(est, ref, align=True, max_dt=0.0).translation.rmse)


def distinct_cells(log, trajectory: np.ndarray, mapper_cfg, cell: float = 0.05) -> int:
    """Distinct cells of ``cell`` m hit by every return of the log placed with the
    trajectory's poses (one row per scan, [t, x, y, theta]): fewer is sharper."""
    from lidarmap import polar_to_cartesian, pose_to_matrix, transform_points

    keys = []
    for k in range(min(len(log), len(trajectory))):
        s = log[k]
        pts = polar_to_cartesian(
            s.ranges, s.angles, min_range=mapper_cfg.scan.min_range, max_range=mapper_cfg.scan.max_range
        )
        if len(pts) == 0:
            continue
        # the mapper's trajectory is the sensor's; place the points with it
        w = transform_points(pose_to_matrix(trajectory[k, 1:4]), pts)
        keys.append(np.floor(w / cell).astype(np.int64))
    if not keys:
        return 0
    allk = np.concatenate(keys)
    return int(np.unique(allk[:, 0] * 4_000_003 + allk[:, 1]).size)


def run_one(ds: Dataset, root: Path, out: Path, preset: str, config: Optional[str], scan_only: bool) -> Dict:
    import warnings

    from lidarmap import MapperConfig
    from lidarmap.pipeline import replay

    row: Dict = {"name": ds.name, "log": ds.log}
    path = root / ds.log
    if not path.is_file():
        row["error"] = "missing"
        return row
    cfg = MapperConfig.from_yaml(config) if config else MapperConfig.preset(preset)
    if scan_only:
        cfg.robot.odometry = False
    t0 = time.perf_counter()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            run = replay(path, config=cfg)
        except Exception as exc:  # the benchmark reports every failure as a row
            row["error"] = f"{type(exc).__name__}: {exc}"
            row["traceback"] = traceback.format_exc()
            return row
    row["warnings"] = [str(w.message) for w in caught]
    wall = time.perf_counter() - t0
    m = run.mapper
    st = m.stats
    n = st.revolutions
    row.update(
        scans=n,
        aligned=st.aligned,
        rejected=st.rejected,
        keyframes=st.keyframes,
        closures=st.loop_closures,
        relocalisations=st.relocalisations,
        wall_s=wall,
        duration_s=float(run.info.get("duration_s", 0.0)),
    )
    row["aligned_pct"] = 100.0 * st.aligned_fraction
    clock = run.info.get("clock")
    row["stamps"] = "order" if clock is not None and not clock.trusted else "log"
    # Timed from the scan order, a log's duration is nominal: no real-time factor then.
    row["rtf"] = row["duration_s"] / wall if wall > 0 and row["stamps"] == "log" else float("nan")
    trajectories = {"odometry": m.predicted, "corrected": m.corrected}
    if m.optimized is not None:
        trajectories["loop-closed"] = m.optimized
    gt = run.groundtruth
    if gt is not None and len(gt) > 1:
        for k, tr in trajectories.items():
            row[f"ate_{k}"] = ate_by_order(tr, gt)
    if ds.relations:
        from lidarmap.evaluation import read_relations, relation_error

        rel = read_relations(root / ds.relations)
        for k, tr in trajectories.items():
            if k == "odometry":
                continue
            try:
                r = relation_error(tr, rel)
                row[f"rel_{k}"] = float(r.translation_mean_m)
                row[f"rel_{k}_deg"] = float(r.rotation_mean_deg)
                row[f"rel_{k}_matched"] = r.matched
            except ValueError as exc:
                row[f"rel_{k}"] = f"{exc}"
    log = run.info.get("log")
    if log is not None and gt is None:
        for k, tr in trajectories.items():
            row[f"cells_{k}"] = distinct_cells(log, tr, m.config)
    # The map, for the contact sheet.
    d = out / "maps" / ds.name
    d.mkdir(parents=True, exist_ok=True)
    prob = m.grid.probability()
    np.save(d / "probability.npy", prob.astype(np.float16))
    meta = {
        "origin": list(m.grid.origin),
        "resolution": m.grid.resolution,
        "trajectory": (m.optimized if m.optimized is not None else m.corrected)[:, 1:3].tolist(),
        "groundtruth": None if gt is None else gt[:, 1:3].tolist(),
    }
    (d / "meta.json").write_text(json.dumps(meta))
    return row


def _fmt(v, digits=3):
    if v is None:
        return "–"
    if isinstance(v, str):
        return v
    if isinstance(v, float) and not math.isfinite(v):
        return "–"
    return f"{v:.{digits}f}"


def table(rows: List[Dict]) -> str:
    head = (
        "| log | scans | aligned | real time | ATE odometry | ATE corrected | ATE loop-closed | "
        "relations corrected / loop-closed | cells odometry / corrected / loop-closed | note |"
    )
    lines = [head, "| --- | ---: | ---: | ---: | ---: | ---: | ---: | --- | --- | --- |"]
    for r in rows:
        if "error" in r:
            lines.append(f"| {r['name']} | | | | | | | | | error: {r['error'][:120]} |")
            continue
        rel = ""
        if "rel_corrected" in r:
            rel = f"{_fmt(r.get('rel_corrected'))} / {_fmt(r.get('rel_loop-closed'))} m"
        cells = ""
        if "cells_corrected" in r:
            cells = f"{r.get('cells_odometry', 0)} / {r.get('cells_corrected', 0)} / {r.get('cells_loop-closed', '–')}"
        note = f"{r['closures']} closures"
        if r.get("relocalisations"):
            note += f", {r['relocalisations']} relocalisations"
        if r.get("warnings"):
            note += f", {len(r['warnings'])} warning(s)"
        lines.append(
            f"| {r['name']} | {r['scans']} | {r['aligned_pct']:.1f} % | {_fmt(r['rtf'], 0) + ('x' if math.isfinite(r['rtf']) else '')} | "
            f"{_fmt(r.get('ate_odometry'))} | {_fmt(r.get('ate_corrected'))} | {_fmt(r.get('ate_loop-closed'))} | "
            f"{rel} | {cells} | {note} |"
        )
    return "\n".join(lines) + "\n"


def contact_sheet(rows: List[Dict], root: Path, out: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [r["name"] for r in rows if "error" not in r]
    refs = {d.name: d.reference_map for d in DATASETS}
    ncol = 2
    fig, axes = plt.subplots(len(names), ncol, figsize=(10, 4.6 * max(len(names), 1)), squeeze=False)
    for ax_row, name in zip(axes, names):
        d = out / "maps" / name
        prob = np.load(d / "probability.npy").astype(np.float32)
        meta = json.loads((d / "meta.json").read_text())
        x0, y0 = meta["origin"]
        res = meta["resolution"]
        seen = prob != 0.5
        rws, cls = np.nonzero(seen.any(axis=1))[0], np.nonzero(seen.any(axis=0))[0]
        if len(rws):
            prob = prob[rws[0] : rws[-1] + 1, cls[0] : cls[-1] + 1]
            x0, y0 = x0 + cls[0] * res, y0 + rws[0] * res
        ext = (x0, x0 + prob.shape[1] * res, y0, y0 + prob.shape[0] * res)
        ax = ax_row[0]
        ax.imshow(prob, cmap="gray_r", origin="lower", extent=ext, vmin=0, vmax=1, interpolation="nearest")
        tr = np.asarray(meta["trajectory"])
        if len(tr):
            ax.plot(tr[:, 0], tr[:, 1], "-", color="tab:orange", lw=0.6)
        ax.set_title(f"{name}: lidarmap")
        ax.set_aspect("equal")
        ax = ax_row[1]
        ref = refs.get(name)
        if ref and (root / ref).is_file():
            ax.imshow(plt.imread(root / ref), cmap="gray")
            ax.set_title(f"{name}: reference map")
        elif meta["groundtruth"]:
            gt = np.asarray(meta["groundtruth"])
            ax.plot(gt[:, 0], gt[:, 1], "k-", lw=0.6)
            ax.set_aspect("equal")
            ax.set_title(f"{name}: reference poses")
        else:
            ax.set_title(f"{name}: no reference")
        ax.set_xticks([])
        ax.set_yticks([])
    fig.tight_layout()
    path = out / "contact_sheet.png"
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--data", help="the data directory (default: ../shared/data or $LIDARMAP_DATA)")
    ap.add_argument("--out", default="out/datasets", help="output directory (default: %(default)s)")
    ap.add_argument("--only", nargs="*", help="names of the logs to run (default: all)")
    ap.add_argument("--jobs", type=int, default=os.cpu_count() or 1, help="processes (default: all cores)")
    ap.add_argument("--preset", default="default")
    ap.add_argument("--config")
    ap.add_argument("--scan-only", action="store_true", help="drop the odometry of every log")
    ap.add_argument("--no-sheet", action="store_true", help="skip the contact sheet")
    args = ap.parse_args(argv)
    if args.jobs < 1:
        ap.error("--jobs must be at least 1")
    root = data_dir(args.data)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    by_name = {d.name: d for d in DATASETS}
    unknown = [n for n in args.only or [] if n not in by_name]
    if unknown:
        ap.error(f"unknown log(s) {unknown}; known: {sorted(by_name)}")
    chosen = [by_name[n] for n in args.only] if args.only else list(DATASETS)
    t0 = time.perf_counter()
    done: Dict[str, Dict] = {}

    def keep(row: Dict) -> None:  # each log's row as soon as it is done: a long run can be read early
        done[row["name"]] = row
        print(f"{row['name']}: done", flush=True)
        (out / "datasets.partial.json").write_text(json.dumps(list(done.values()), indent=1, default=float))

    if args.jobs == 1:
        for d in chosen:
            keep(run_one(d, root, out, args.preset, args.config, args.scan_only))
    else:
        with ProcessPoolExecutor(args.jobs) as pool:
            futs = [pool.submit(run_one, d, root, out, args.preset, args.config, args.scan_only) for d in chosen]
            for f in as_completed(futs):
                keep(f.result())
    rows = [done[d.name] for d in chosen]
    md = table(rows)
    (out / "datasets.md").write_text(md)
    (out / "datasets.json").write_text(json.dumps(rows, indent=1, default=float))
    print(md)
    for r in rows:
        if "traceback" in r:
            print(f"--- {r['name']}\n{r['traceback']}", file=sys.stderr)
    if not args.no_sheet:
        print(f"contact sheet: {contact_sheet(rows, root, out)}")
    print(f"total {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
