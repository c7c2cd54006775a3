"""Soak test of the virtual robot's server: many hostile sessions of every kind, then a
legitimate client.

Kinds (tests/test_link_hostile.py): ordinary (PING, command, heartbeat, stop, FIN), reset
(a text line, then RST), half-closed (a command, then FIN while still reading), never-reading
(a 2 KiB receive buffer, a command, gone), garbage (random bytes with false syncs), oversized
(an impossible frame length, a 100 kB line without end, huge, NaN and unknown frames). Each
kind is run N times, one session after another, against one server; then a RobotLink measures
the sample rate it gets (samples per second over a few seconds) and that a command is
accepted. Prints the sessions, the server deaths (0 or 1) and the legitimate client's rate.

Run: python bench/soak_sim_robot.py [--sessions N] [--seconds S]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))
from _link_helpers import collect, wait_until  # noqa: E402
from test_link_hostile import KINDS, _server  # noqa: E402

from lidarmap.link import RobotLink  # noqa: E402


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sessions", type=int, default=500, help="sessions of each kind (default 500)")
    ap.add_argument("--seconds", type=float, default=5.0, help="the legitimate client's run, s (default 5)")
    args = ap.parse_args()
    with _server(watchdog=0.2) as server:
        t0 = time.monotonic()
        n = 0
        for kind, session in KINDS.items():
            k0 = time.monotonic()
            for i in range(args.sessions):
                session(server.port, i)
                n += 1
                if not wait_until(lambda: server.stats()["clients"] >= n - 4, 10.0):
                    print(f"{kind} #{i}: not served within 10 s")
                    return 1
            print(f"{args.sessions} {kind} sessions in {time.monotonic() - k0:.1f} s", flush=True)
        wait_until(lambda: server.stats()["clients"] == n and not server.connected, 10.0)
        elapsed = time.monotonic() - t0
        s = server.stats()
        deaths = 0 if server.alive else 1
        with RobotLink("127.0.0.1", server.port, reconnect=False) as link:
            link.wait_settled(2.0)
            w0 = time.monotonic()
            got = collect(link, args.seconds)
            rate = len(got.lidar) / (time.monotonic() - w0)
            link.command(1)
            accepted = wait_until(lambda: link.stats()["acks"]["accepted"] >= 1, 2.0)
    print(
        f"{n} hostile sessions ({args.sessions} of each of {len(KINDS)} kinds) in {elapsed:.1f} s; "
        f"server deaths: {deaths}; server errors: {s['server_errors']}, client errors: {s['client_errors']}, "
        f"stalled clients dropped: {s['stalled_clients']}"
    )
    print(
        f"legitimate client afterwards: {rate:.0f} LiDAR samples/s over {args.seconds:g} s "
        f"(the X4: 5000), command {'accepted' if accepted else 'NOT accepted'}"
    )
    return 0 if deaths == 0 and accepted else 1


if __name__ == "__main__":
    sys.exit(main())
