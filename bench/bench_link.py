"""How fast the robot link decodes, how long it takes to reconnect, and its round trip.

    python bench/bench_link.py [--samples N] [--repeat N]

1. Throughput over a loopback socket: a scripted robot writes N LiDAR samples as fast as
   it can, as the thesis's text lines and as lidarmap's frames; RobotLink decodes them.
   Samples per second for each (best of --repeat), the framed/text ratio measured in this
   run, and the headroom over the X4's 5000 samples/s.
2. Reconnection: the virtual robot's server stops and comes back 0.5 s later on the same
   port; time from its return to the link receiving data again, and from the drop to the
   new connection (the back-off is (0.05 s, 2 s), doubling).
3. PING/PONG round trip and command latency (link.command() to the virtual robot obeying).
4. Writing the text lines (the virtual robot's text mode): format_sample_lines against the
   per-sample f-string join it replaced, on the same samples, best of --repeat.
"""

from __future__ import annotations

import argparse
import socket
import statistics
import threading
import time

import numpy as np

from lidarmap import protocol as proto
from lidarmap.link import RobotLink, SimRobotServer
from lidarmap.link.text import format_sample_lines
from lidarmap.sim import load_scenario

X4_RATE = 5000.0  # samples/s


def stream(kind: str, n: int) -> bytes:
    rng = np.random.default_rng(0)
    deg = np.mod(np.arange(n) * 0.576, 360.0)
    mm = np.round(rng.uniform(120, 1000, n) * 4) / 4
    if kind == "text":
        return format_sample_lines(deg, mm, np.full(n, 12.5), truncate_angle=False)
    out = []
    for i in range(0, n, 170):
        k = min(170, n - i)
        out.append(
            proto.encode_lidar_samples(
                i // 170, 200 * i, np.radians(deg[i : i + k]), mm[i : i + k] / 1000.0, sample_interval_us=200
            )
        )
    return b"".join(out)


def throughput(kind: str, blob: bytes, n: int) -> float:
    """Samples/s from the first byte sent to the last sample polled."""
    listener = socket.socket()
    listener.bind(("127.0.0.1", 0))
    listener.listen(1)
    port = listener.getsockname()[1]
    start = {}

    def robot():
        sock, _ = listener.accept()
        start["t"] = time.perf_counter()
        sock.sendall(blob)
        time.sleep(0.5)
        sock.close()

    threading.Thread(target=robot, daemon=True).start()
    got = 0
    with RobotLink("127.0.0.1", port, protocol=kind, reconnect=False) as link:
        deadline = time.monotonic() + 60
        while got < n and time.monotonic() < deadline:
            got += len(link.poll(0.05).lidar)
        end = time.perf_counter()
    listener.close()
    if got != n:
        raise RuntimeError(f"{kind}: {got} of {n} samples arrived")
    return n / (end - start["t"])


def _wait(predicate, what: str, timeout: float = 10.0, period: float = 0.0) -> None:
    """Poll ``predicate`` until it is true; a RuntimeError after ``timeout`` s instead of a hang."""
    deadline = time.monotonic() + timeout
    while not predicate():
        if time.monotonic() > deadline:
            raise RuntimeError(f"{what} did not happen within {timeout} s")
        if period:
            time.sleep(period)


def reconnect_once() -> tuple:
    sim = load_scenario("thesis-a").simulator(seed=0)
    server = SimRobotServer(sim, protocol="framed").start()
    port = server.port
    with RobotLink("127.0.0.1", server.port) as link:
        _wait(lambda: len(link.poll(0.1).lidar), "the first data")
        server.stop()
        _wait(lambda: not link.connected, "the disconnection", period=0.001)
        time.sleep(0.5)
        link.poll()  # what came before the drop
        server = SimRobotServer(sim, protocol="framed", port=port).start()
        back = time.perf_counter()
        _wait(lambda: len(link.poll(0.01).lidar), "data after the reconnection")
        data_again = time.perf_counter() - back
        dropped_to_connected = link.last_reconnect_time
    server.stop()
    return data_again, dropped_to_connected


def latency() -> tuple:
    sim = load_scenario("thesis-a").simulator(seed=0)
    with SimRobotServer(sim, protocol="framed") as server, RobotLink("127.0.0.1", server.port) as link:
        time.sleep(1.2)  # two PINGs
        rtt = link.round_trip
        lags = []
        for code in (1, 0) * 5:
            t0 = time.perf_counter()
            link.command(code)
            _wait(lambda: server.moving == (code == 1), f"command {code}", period=0.0002)
            lags.append(time.perf_counter() - t0)
    return rtt, statistics.median(lags)


def format_lines() -> tuple:
    """Seconds to write 100 000 sample lines: format_sample_lines and the per-sample loop."""
    rng = np.random.default_rng(1)
    a, d, y = rng.uniform(0, 360, 100_000), rng.uniform(0, 1000, 100_000), rng.uniform(0, 360, 100_000)
    t0 = time.perf_counter()
    fast = format_sample_lines(a, d, y, truncate_angle=False)
    t1 = time.perf_counter()
    slow = "".join(f"{ai:.5f},{di:.5f},{yi:.5f}\n" for ai, di, yi in zip(a, d, y)).encode("ascii")
    t2 = time.perf_counter()
    if fast != slow:
        raise RuntimeError("format_sample_lines differs from the per-sample lines")
    return t1 - t0, t2 - t1


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=200_000, help="samples per throughput run")
    ap.add_argument("--repeat", type=int, default=3, help="runs per measurement (best/median reported)")
    args = ap.parse_args()

    print(f"throughput over 127.0.0.1, {args.samples} samples, best of {args.repeat}")
    rates = {}
    for kind in ("text", "framed"):
        blob = stream(kind, args.samples)
        rates[kind] = max(throughput(kind, blob, args.samples) for _ in range(args.repeat))
        print(
            f"  {kind:7s} {rates[kind]:>12,.0f} samples/s  {len(blob) / args.samples:5.1f} bytes/sample  "
            f"{rates[kind] / X4_RATE:6.0f}x the X4's 5000/s"
        )
    print(f"  framed / text: {rates['framed'] / rates['text']:.1f}x")

    runs = [reconnect_once() for _ in range(args.repeat)]
    print(
        f"reconnection (median of {args.repeat}): data again {statistics.median(r[0] for r in runs) * 1000:.0f} ms "
        f"after the robot is back; drop to new connection {statistics.median(r[1] for r in runs):.2f} s "
        "(robot away 0.5 s)"
    )
    rtt, lag = latency()
    print(f"PING/PONG round trip {rtt * 1000:.2f} ms; command to robot obeying {lag * 1000:.2f} ms (median)")
    runs = [format_lines() for _ in range(args.repeat)]
    fast, slow = min(r[0] for r in runs), min(r[1] for r in runs)
    print(
        f"text lines, 100000 samples: {fast * 1000:.1f} ms (per-sample loop {slow * 1000:.1f} ms, "
        f"{slow / fast:.1f}x faster)"
    )


if __name__ == "__main__":
    main()
