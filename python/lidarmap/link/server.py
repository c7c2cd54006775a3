"""The virtual robot behind a real TCP server: ``lidarmap sim-robot``.

:class:`SimRobotServer` runs a :class:`lidarmap.sim.Simulator` in real time (times a rate)
behind the robot's own firmware. The server is only an adapter:

- the simulator's LiDAR samples become the bytes an X4 sends (packets whose FSA/LSA and
  triangulation correction give back every beam's angle within 1/64 degree), its gyro
  readings the MPU6050's raw register values (with the start-up readings the firmware
  calibrates on), its wheel rotations LM393 pulses;
- those go into the firmware's code (``firmware/lib``, through ``lidarmap._core``): the
  ESP32's ``Bridge`` and the UNO's ``Robot`` joined by a UART, exactly as on the robot;
- the bytes the ESP32 writes go to the client, the client's bytes go to the ESP32, and
  the UNO's H-bridge outputs drive the simulator.

So every rule of the robot -- the text/frame switch, the 500 ms watchdogs, a stop always
obeyed, acknowledgements, the pre-shared key and the protocol's speed limits -- is the
firmware's, once (``firmware/PROTOCOL.md``). Two ESP32 programs can be served:

- ``protocol="framed"``: lidarmap's ESP32 (``Bridge``): text lines until the client sends
  a valid frame, then only frames.
- ``protocol="text"``: the thesis's original ESP32 program: lines for the samples at most
  1000 mm away, the angle truncated to 1/64 degree; command lines trimmed and sent on
  to the UNO; it never switches to frames.

Both run lidarmap's UNO. The robot's clock is the simulator's; at ``rate`` r its watchdog
is ``watchdog * r`` seconds of robot time, i.e. ``watchdog`` seconds of wall-clock time.

**One driver, many observers** (the framed ESP32, the firmware's rule): up to four clients
at once; the first to send a motion command drives, the others get the same stream and
their motion commands are refused (COMMAND_ACK ``not_driver``; a stop is obeyed from
anyone). A fifth connection gets one line, ``BUSY robot held by HOST:PORT ...``, and is
closed. The thesis's text program serves one client; a second gets the BUSY line.

**No client can take the robot down.** Sockets are non-blocking: the simulator and the watchdog keep running whatever a
client does. Every error while serving a client ends that client's connection (logged),
never the server. A client is dropped when it closes or resets, when its output has not
drained for ``send_timeout`` seconds (2 by default: a client that stopped reading, a peer
that vanished),
or when more than ``MAX_OUTBOX`` bytes wait for it; a drop stops the motors at once, as
the ESP32 does.

>>> from lidarmap.sim import load_scenario
>>> with SimRobotServer(load_scenario("thesis-a").simulator(seed=0), port=0) as server:
...     print(server.port)        # the port the system chose

About 400 lines with this docstring, and one concern (the adapter's loop: simulator to
firmware to sockets); its client connections are in :mod:`lidarmap.link._server_clients`.
"""

from __future__ import annotations

import logging
import numbers
import select
import socket
import threading
import time
from typing import Any, Dict, List, Optional, Union

import numpy as np

from .. import _core
from ..core._validate import positive
from ..io.recording import Recording
from ..sim import Simulator
from ._server_clients import MAX_OUTBOX, ClientSockets, _Client
from .client import _key_bytes
from .text import bearing_to_x4

__all__ = ["CommandLineParser", "MAX_OUTBOX", "MAX_RATE", "MIN_RATE", "SimRobotServer"]

_log = logging.getLogger(__name__)

#: The fastest and slowest a virtual robot runs, simulated seconds per wall-clock second.
#: Above MAX_RATE one core cannot simulate 5000 LiDAR samples per simulated second in time.
MIN_RATE, MAX_RATE = 0.01, 20.0
_WATCHDOG: float = _core.ROBOT_DEFAULTS["watchdog"]  # s, the firmware's (PROTOCOL.md)
_MAX_WATCHDOG = 60.0  # s
_SEND_TIMEOUT = 2.0  # s a client's output may stay blocked


class CommandLineParser:
    """Text command lines, read by the firmware's own ``LineCommandParser``: one digit
    ``0``-``4`` per line, ``\\r``, spaces and tabs around it ignored, empty lines ignored;
    any other line, or one longer than 16 bytes, is invalid and counted."""

    def __init__(self) -> None:
        self._p = _core.LineCommandParser()

    @property
    def idle(self) -> bool:
        """No partial line is held."""
        return self._p.idle

    @property
    def invalid_lines(self) -> int:
        """Invalid lines seen."""
        return self._p.invalid_lines

    def push(self, byte: int) -> Optional[int]:
        """Feed one byte (0-255); returns the command 0-4 when it completes a valid line."""
        if isinstance(byte, bool) or not isinstance(byte, numbers.Integral) or not 0 <= byte <= 255:
            raise ValueError(f"byte must be a whole number 0-255, got {byte!r}")
        return self._p.push(int(byte))


class SimRobotServer(ClientSockets):
    """A virtual robot on a TCP port, running the robot's firmware.

    Parameters
    ----------
    simulator : the :class:`~lidarmap.sim.Simulator` to drive (the server owns it while
        running: read it through :meth:`pose`, :meth:`call`).
    host : address to bind, 127.0.0.1 by default (only this machine can connect).
    port : TCP port; 0 lets the system choose (read :attr:`port` after :meth:`start`).
    protocol : ``"text"`` (the thesis's ESP32 program) or ``"framed"`` (lidarmap's ESP32).
    rate : simulated seconds per wall-clock second, in [MIN_RATE, MAX_RATE] = [0.01, 20].
    key : pre-shared key (1-64 bytes, a str is UTF-8) that motion commands must be tagged
        with; None for an open robot.
    watchdog : s of wall-clock silence after which a moving robot stops (0 < watchdog <= 60).
    tick : s between the server's steps of the simulator.
    send_timeout : s a client's output may stay blocked before the client is dropped
        (default 2: a client busy for a moment keeps its stream; the motors stop after the
        watchdog all the same, for the server never waits for a client).
    keep : keep every Recording the simulator produced in :attr:`history` (for tests).
    """

    def __init__(
        self,
        simulator: Simulator,
        *,
        host: str = "127.0.0.1",
        port: int = 0,
        protocol: str = "framed",
        rate: float = 1.0,
        key: Union[None, str, bytes] = None,
        watchdog: float = _WATCHDOG,
        tick: float = 0.01,
        send_timeout: Optional[float] = None,
        keep: bool = False,
    ):
        if not isinstance(simulator, Simulator):
            raise TypeError(f"simulator must be a lidarmap.sim.Simulator, got {type(simulator).__name__}")
        if protocol not in ("text", "framed"):
            raise ValueError(f"protocol must be 'text' or 'framed', got {protocol!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 0 <= port <= 65535:
            raise ValueError(f"port must be a whole number 0-65535 (0: any free port), got {port!r}")
        self.sim = simulator
        self.host, self._requested_port, self.protocol = host, port, protocol
        self.rate = positive(rate, "rate", "simulated s per s")
        if not MIN_RATE <= self.rate <= MAX_RATE:
            raise ValueError(f"rate must be in [{MIN_RATE}, {MAX_RATE}] simulated s per s, got {rate!r}")
        self.watchdog, self.tick = positive(watchdog, "watchdog", "s"), positive(tick, "tick", "s")
        if self.watchdog > _MAX_WATCHDOG:
            raise ValueError(f"watchdog must be at most {_MAX_WATCHDOG} s, got {watchdog!r}")
        if self.tick > 1.0:
            raise ValueError(f"tick must be at most 1 s, got {tick!r}")
        self.send_timeout = _SEND_TIMEOUT if send_timeout is None else positive(send_timeout, "send_timeout", "s")
        self.key = _key_bytes(key)
        self.history: Optional[List[Recording]] = [] if keep else None
        self._robot = self._make_robot()
        self._lock = threading.RLock()
        self._stopping = threading.Event()
        self._listener: Optional[socket.socket] = None
        self._clients: Dict[int, _Client] = {}  # by slot
        self._thread: Optional[threading.Thread] = None
        self._wall = 0.0  # wall-clock time the simulator was last advanced to
        self._counts: Dict[str, int] = {
            k: 0
            for k in (
                "clients",
                "bytes_sent",
                "dropped_clients",
                "client_errors",
                "stalled_clients",
                "server_errors",
                "busy_refusals",
            )
        }

    def _make_robot(self):
        p = self.sim.params
        c = _core.VirtualRobotConfig()
        c.framed = self.protocol == "framed"
        c.key = self.key
        c.watchdog_s = self.watchdog * self.rate
        interval = 1e6 / p.lidar.sample_rate
        if abs(interval - round(interval)) > 1e-6 or not 1 <= round(interval) <= 65535:
            raise ValueError(
                f"the simulator's LiDAR sample rate must give a whole number of microseconds between "
                f"samples (the X4: 5000 Hz, 200 us), got {p.lidar.sample_rate} Hz"
            )
        c.sample_interval_us = int(round(interval))
        c.scan_decihertz = min(127, int(round(p.lidar.scan_rate * 10)))
        c.max_wheel_speed = p.robot.forward_speed
        c.wheel_base = p.robot.track
        c.pulses_per_revolution = p.encoders.slots
        g = p.gyro
        if not 1 <= g.calibration_samples <= 65535:
            raise ValueError(
                f"the gyro's calibration_samples must be 1-65535 for the firmware, got {g.calibration_samples}"
            )
        c.calibration_samples = g.calibration_samples
        robot = _core.VirtualRobot(c)
        gyro = self.sim._gyro
        self._gyro_sensitivity = g.sensitivity
        self._gyro_bias = gyro.bias_estimate
        robot.calibrate(
            np.asarray(gyro.calibration_raw, dtype=np.int16),
            int(round(self.sim.time * 1e6)),
            int(round(1e6 / g.sample_rate)),
        )
        return robot

    # ---------------------------------------------------------------- lifetime
    def start(self) -> "SimRobotServer":
        """Bind, listen and start serving in a background thread; returns self."""
        if self._thread is not None:
            raise RuntimeError("the server is already started")
        listener = socket.socket(socket.AF_INET6 if ":" in self.host else socket.AF_INET, socket.SOCK_STREAM)
        listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            listener.bind((self.host, self._requested_port))
            listener.listen(8)
            listener.setblocking(False)
        except OSError:
            listener.close()
            raise
        self._listener = listener
        self._wall = time.monotonic()
        self._thread = threading.Thread(target=self._run, name=f"SimRobotServer :{self.port}", daemon=True)
        self._thread.start()
        return self

    @property
    def port(self) -> int:
        """The bound TCP port."""
        if self._listener is None:
            raise RuntimeError("the server is not started")
        return self._port

    @property
    def _port(self) -> int:
        if not hasattr(self, "_bound_port"):
            self._bound_port = self._listener.getsockname()[1]
        return self._bound_port

    @property
    def address(self) -> str:
        """``host:port`` of the server."""
        return f"{self.host}:{self.port}"

    @property
    def alive(self) -> bool:
        """The server's thread is serving."""
        return self._thread is not None and self._thread.is_alive()

    def stop(self) -> None:
        """Stop serving: the client is disconnected and the port closed (idempotent)."""
        self._stopping.set()
        if self._thread is not None:
            self._thread.join(timeout=5.0)

    def __enter__(self) -> "SimRobotServer":
        return self.start() if self._thread is None else self

    def __exit__(self, *exc: Any) -> None:
        self.stop()

    # ---------------------------------------------------------------- inspection
    def pose(self) -> np.ndarray:
        """The virtual robot's true pose now (x m, y m, theta rad)."""
        with self._lock:
            return self.sim.pose.copy()

    def call(self, fn):
        """Run ``fn(simulator)`` in step with the server (under its lock); returns its result."""
        with self._lock:
            return fn(self.sim)

    @property
    def moving(self) -> bool:
        """The UNO drives at least one wheel (a motion command in force, not yet stopped)."""
        return self._robot.moving

    @property
    def connected(self) -> bool:
        """A client is connected."""
        return bool(self._clients)

    @property
    def clients(self) -> int:
        """Clients connected now."""
        return len(self._clients)

    @property
    def driver(self) -> Optional[str]:
        """The address of the client that drives, or None."""
        with self._lock:
            c = self._clients.get(self._robot.driver())
            return None if c is None else c.name

    def stats(self) -> Dict[str, int]:
        """Counters since start: clients served and dropped (stalled, after an error), bytes
        both ways, and the firmware's own: frames received, CRC errors and bytes dropped by the
        ESP32's frame decoder, text commands, commands accepted and refused by the UNO,
        heartbeats, pings, watchdog trips, text motion lines ignored (keyed robot),
        authentication failures, invalid command lines."""
        with self._lock:
            c = dict(self._counts)
            c.update(self._robot.counters())
            return c

    def drop_client(self) -> None:
        """Close every connection, as a Wi-Fi drop would."""
        with self._lock:
            for client in list(self._clients.values()):
                self._drop(client, "dropped by the server")

    # ---------------------------------------------------------------- loop
    def _run(self) -> None:
        next_tick = time.monotonic()
        try:
            while not self._stopping.is_set():
                try:
                    next_tick = self._cycle(next_tick)
                except Exception:  # never the listener: log, drop whoever was being served, go on
                    _log.exception("virtual robot: unexpected error")
                    with self._lock:
                        self._counts["server_errors"] += 1
                        for client in list(self._clients.values()):
                            self._drop(client, "server error")
                    time.sleep(self.tick)
        finally:
            with self._lock:
                for client in list(self._clients.values()):
                    self._drop(client, "server stopping")
                self._listener.close()

    def _cycle(self, next_tick: float) -> float:
        clients = list(self._clients.values())
        readers = [self._listener] + [c.sock for c in clients]
        writers = [c.sock for c in clients if c.outbox]
        try:
            ready, writable, _ = select.select(
                readers, writers, [], max(0.0, min(next_tick - time.monotonic(), self.tick))
            )
        except (OSError, ValueError):  # a client's socket was closed under us
            ready, writable = [], []
        if self._listener in ready:
            self._accept()
        for client in clients:
            self._serve(client, client.sock in ready, client.sock in writable)
        now = time.monotonic()
        if now >= next_tick:
            with self._lock:
                self._advance()
                for client in list(self._clients.values()):
                    self._flush(client)
            next_tick = max(next_tick + self.tick, now - self.tick)
        return next_tick

    # ---------------------------------------------------------------- the robot
    def _robot_us(self) -> int:
        """The robot's clock, us: the instant before the simulator's readings at its time."""
        return int(round(self.sim.time * 1e6)) - 1

    def _advance(self) -> None:
        """Move the simulator to now through the firmware, in steps short enough (one tick)
        while the robot moves that a watchdog stop lands within a tick of its time."""
        now = time.monotonic()
        remaining = max(0.0, (now - self._wall) * self.rate)
        self._wall = now
        piece = self.tick * self.rate
        while True:
            step = min(remaining, piece) if self._robot.moving else remaining
            rec = self.sim.advance(step)
            remaining -= step
            if self.history is not None:
                self.history.append(rec)
            self._step_robot(rec)
            self._apply_motion()
            if remaining <= 1e-12:
                break
        self._collect_output()

    def _step_robot(self, rec: Recording) -> None:
        lid, g, e = rec.lidar, rec.gyro, rec.encoders
        raw = np.clip(np.round((g.rate + self._gyro_bias) * self._gyro_sensitivity), -32768, 32767)
        self._robot.step(
            int(round(self.sim.time * 1e6)),
            np.round(lid.t * 1e6).astype(np.int64),
            np.degrees(bearing_to_x4(lid.angle)),
            np.clip(np.round(lid.range * 4000.0), 0, 65535).astype(np.uint16),
            np.round(g.t * 1e6).astype(np.int64),
            raw.astype(np.int16),
            np.round(e.t * 1e6).astype(np.int64),
            np.asarray(e.left, dtype=np.int64),
            np.asarray(e.right, dtype=np.int64),
        )

    def _apply_motion(self) -> None:
        """What the UNO set its H-bridge to, applied to the simulator (now: commands are
        applied when they arrive, watchdog stops within a tick)."""
        for _, code, v, omega in self._robot.take_motion():
            if code >= 0:
                self.sim.command(int(code))
            else:
                self.sim.drive(float(v), float(omega))
