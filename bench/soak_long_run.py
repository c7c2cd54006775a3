"""Long run through the link: the virtual robot at high speed, a live mapper behind it.

The virtual robot (this process, :class:`lidarmap.link.SimRobotServer` in the office world,
``--rate`` simulated seconds per second) serves a client in a second process: a
:class:`lidarmap.link.RobotLink` recording everything to an lmlog and a
:class:`lidarmap.Mapper` fed live, which drives the robot up and down the corridor (3.6 m
out, half a turn, back) for ``--sim-seconds`` of robot time. Every ``--every`` seconds the
table gets a row: wall and robot time, both processes' resident memory (MB), the mapper's
revolutions, keyframes, revisits (keyframes whose place the store held already: their
nodes kept, not their scans), the bytes its keyframe store holds and the map's observed
area (m^2 of cells with evidence). At the end: LiDAR
samples the robot's X4 produced, the client received, the recording holds and the mapper
consumed, and the client's memory growth after the first ``--settle`` s of robot time.

Run: python bench/soak_long_run.py [--sim-seconds 3600] [--rate 10] [--every 10]
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def rss_mb(pid: str = "self") -> float:
    """Resident memory of a process, MB (Linux /proc)."""
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) / 1024.0
    return float("nan")


def _drive(link, t: float) -> None:
    """Up and down the corridor: 12 s at 0.3 m/s, half a turn at 0.8 rad/s, and again."""
    period = 12.0 + math.pi / 0.8
    phase = t % period
    link.drive(0.3, 0.0) if phase < 12.0 else link.drive(0.0, 0.8)


def client(args) -> int:
    """The client process: link, recording, mapper; prints a JSON line per report."""
    from lidarmap import Mapper, MapperConfig
    from lidarmap.link import RobotLink

    mapper = Mapper(MapperConfig.preset("default"), start=(6.0, 3.9, 0.0))
    fed = 0
    with RobotLink("127.0.0.1", args.port, record=args.record, reconnect=False) as link:
        link.wait_settled(10.0)
        w0 = time.monotonic()
        next_report = 0.0
        t = 0.0
        while t < args.sim_seconds:
            chunk = link.poll(0.05)
            if len(chunk.lidar):
                t = float(chunk.lidar.t[-1])
            mapper.feed(chunk)
            fed += len(chunk.lidar)
            _drive(link, t)
            wall = time.monotonic() - w0
            if wall >= next_report:
                next_report += args.every
                _report(wall, t, mapper, fed, link)
        link.stop()
        time.sleep(0.5)
        chunk = link.poll(0.5)
        mapper.feed(chunk)
        fed += len(chunk.lidar)
        st = link.stats()
        received, discarded = st["lidar_samples"], st["discarded_text_lines"]
    mapper.finish()
    _report(time.monotonic() - w0, t, mapper, fed, None, final={"received": received, "discarded": discarded})
    return 0


def _report(wall, t, mapper, fed, link, final=None) -> None:
    mapper.keyframes.compact()
    row = {
        "wall": wall,
        "robot_t": t,
        "client_mb": rss_mb(),
        "revolutions": mapper.stats.revolutions,
        "keyframes": mapper.stats.keyframes,
        "revisits": mapper.keyframes.revisits,
        "store_mb": mapper.keyframes.nbytes / 1e6,
        "map_m2": int(np.count_nonzero(mapper.grid.log_odds)) * mapper.grid.resolution**2,
        "mapped": fed,
    }
    if final:
        row.update(final)
    print(json.dumps(row), flush=True)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sim-seconds", type=float, default=3600.0, help="robot time to run, s (default 3600)")
    ap.add_argument("--rate", type=float, default=10.0, help="simulated seconds per second (default 10)")
    ap.add_argument("--every", type=float, default=10.0, help="wall seconds between rows (default 10)")
    ap.add_argument("--settle", type=float, default=600.0, help="robot time before growth is counted, s (default 600)")
    ap.add_argument("--client", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--port", type=int, help=argparse.SUPPRESS)
    ap.add_argument("--record", type=Path, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.client:
        return client(args)

    from lidarmap.io.lmlog import read_log
    from lidarmap.link import SimRobotServer
    from lidarmap.sim import load_scenario

    produced = [0]

    class CountingServer(SimRobotServer):
        def _step_robot(self, rec):
            produced[0] += len(rec.lidar)
            super()._step_robot(rec)

    with tempfile.TemporaryDirectory() as tmp:
        record = Path(tmp) / "soak.lmlog"
        rows = []
        with CountingServer(load_scenario("office-loop").simulator(seed=0), port=0, rate=args.rate) as server:
            cmd = [
                sys.executable,
                __file__,
                "--client",
                "--port",
                str(server.port),
                "--record",
                str(record),
                "--sim-seconds",
                str(args.sim_seconds),
                "--every",
                str(args.every),
            ]
            proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True)
            print(
                "   wall s  robot s  server MB  client MB  revolutions  keyframes  revisits  store MB  map m2",
                flush=True,
            )
            for line in proc.stdout:
                row = json.loads(line)
                row["server_mb"] = rss_mb()
                rows.append(row)
                print(
                    f"{row['wall']:9.0f} {row['robot_t']:8.0f} {row['server_mb']:10.1f} {row['client_mb']:10.1f} "
                    f"{row['revolutions']:12d} {row['keyframes']:10d} {row['revisits']:9d} {row['store_mb']:9.2f} "
                    f"{row['map_m2']:7.1f}",
                    flush=True,
                )
            rc = proc.wait()
            sent = produced[0]
        recorded = len(read_log(record).lidar) if record.exists() else 0
    if rc != 0 or not rows:
        print(f"client failed (exit {rc})")
        return 1
    last = rows[-1]
    settled = [r for r in rows[:-1] if r["robot_t"] >= args.settle] or rows[-1:]
    base = settled[0]
    growth = 100.0 * (last["client_mb"] - base["client_mb"]) / base["client_mb"]
    kept = last["received"] - last["discarded"]
    print(
        f"LiDAR samples: produced {sent} (until the server stopped), received {last['received']} "
        f"({last['discarded']} of them text lines sent before the switch to frames, discarded by design), "
        f"recorded {recorded}, mapped {last['mapped']}; lost between received and recorded: {kept - recorded}"
    )
    print(
        f"client memory {base['client_mb']:.1f} MB at robot t = {base['robot_t']:.0f} s -> "
        f"{last['client_mb']:.1f} MB at {last['robot_t']:.0f} s ({growth:+.1f} %); keyframe store "
        f"{base['store_mb']:.2f} -> {last['store_mb']:.2f} MB; server {rows[0]['server_mb']:.1f} -> "
        f"{last['server_mb']:.1f} MB"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
