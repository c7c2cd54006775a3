"""The host side of the robot link: a TCP client for the thesis's text protocol and
lidarmap's framed protocol (``firmware/PROTOCOL.md``).

>>> with RobotLink("127.0.0.1", 8080, record="run.lmlog") as link:
...     link.command(1)                  # forward; heartbeats keep it alive
...     chunk = link.poll(0.5)           # a lidarmap.Recording of what arrived
...     link.stop()

Time bases. Framed protocol: every time is the robot's clock in seconds (its microsecond
clock / 1e6; if the robot's clock restarts -- a reboot -- the link shifts it so that times
keep increasing). Text protocol: the robot sends no time, so each sample is stamped when
its bytes arrive, in seconds of the host's monotonic clock since the link was created.
Commands the host sends appear in the ``commands`` stream on the same time base (in
framed mode through the clock offset measured with PING/PONG). Every chunk also carries a
``received`` row: when the link handed it on (the link's clock) and its rows per stream,
so that a recording replays in the chunks the live run had.

The class is in four parts: this module (options, state, the background thread),
:mod:`lidarmap.link._connection` (connecting, the protocol, dropping),
:mod:`lidarmap.link._send` (commands, heartbeats, pings) and :mod:`lidarmap.link._decode`
(bytes to rows, the robot's clock). What stays here, over 400 lines, is one class's
options, state and background thread: split further, RobotLink would be read in more places.
"""

from __future__ import annotations

import math
import select
import socket
import threading
import time
from collections import deque
from pathlib import Path
from typing import Any, Deque, Dict, List, Optional, Tuple, Union

import numpy as np

from . import wire as proto
from ..core._validate import positive
from ..errors import RobotUnreachable
from ..io.recording import Commands, Recording
from ._connection import Connection
from ._decode import Decoder
from ._outbox import PUBLISH_INTERVAL, Outbox, Streams
from ._send import HEARTBEAT_INTERVAL, LinkClosed, Sender, initial_seq, key_bytes
from .text import TextLineParser

__all__ = ["LinkClosed", "RobotLink", "parse_address"]

_PROTOCOLS = ("auto", "text", "framed")
_RECV_SIZE = 65536
_OFFSET_SAMPLES = 8  # PONGs kept for the clock offset (the one with the shortest round trip wins)
_COUNTERS = (
    "bytes_received",
    "connections",
    "disconnects",
    "failed_attempts",
    "lidar_samples",
    "gyro_readings",
    "encoder_readings",
    "text_lines",
    "bad_lines",
    "text_dropped_bytes",
    "frames",
    "crc_errors",
    "oversized",
    "bad_version",
    "malformed",
    "unknown",
    "frame_dropped_bytes",
    "truncated_bytes",
    "discarded_text_lines",
    "commands_sent",
    "heartbeats_sent",
    "pings_sent",
    "pongs",
    "unexpected_messages",
    "replay_jumps",
)
_key_bytes = key_bytes  # the name the server imports


def parse_address(text: str) -> Tuple[str, int]:
    """``"HOST:PORT"`` -> (host, port); raises ValueError naming what is wrong."""
    if not isinstance(text, str) or ":" not in text:
        raise ValueError(f"address must be HOST:PORT, got {text!r}")
    host, _, port = text.rpartition(":")
    host = host.strip("[]")
    if not host:
        raise ValueError(f"address must be HOST:PORT with a host, got {text!r}")
    try:
        number = int(port)
    except ValueError:
        raise ValueError(f"the port in {text!r} must be a number 1-65535") from None
    if not 1 <= number <= 65535:
        raise ValueError(f"the port in {text!r} must be 1-65535")
    return host, number


def _backoff(backoff) -> Tuple[float, float]:
    try:
        b0, b1 = (float(b) for b in backoff)
    except (TypeError, ValueError):
        raise ValueError(f"backoff must be (first delay, longest delay) in s, got {backoff!r}") from None
    if not (0 < b0 <= b1 and math.isfinite(b1)):
        raise ValueError(f"backoff must satisfy 0 < first <= longest (s), got {backoff!r}")
    return b0, b1


class RobotLink(Connection, Sender, Decoder):
    """A connection to the robot (or to ``lidarmap sim-robot``) over TCP.

    Parameters
    ----------
    host, port : where the robot listens (the thesis's ESP32: port 80).
    protocol : ``"auto"`` (send one PING and use frames if the robot answers with frames,
        else text -- the original ESP32 program), ``"text"`` (never send a frame) or
        ``"framed"`` (lidarmap's protocol only).
    key : pre-shared key (1-64 bytes; a str is UTF-8) for motion commands and heartbeats in
        the framed protocol, or None for an open robot. Needs ``protocol`` auto or framed.
    record : path of a lidarmap log (:mod:`lidarmap.log`) to write as data arrives; it
        holds exactly what :meth:`poll` returns and reaches the disk within a second.
        An existing file is an error unless ``overwrite``.
    reconnect : after the connection drops, connect again (with back-off) and go on.
    backoff : (first delay, longest delay) between connection attempts, s; the delay
        doubles after each failed attempt and starts again after a success.
    connect_timeout : s for the first connection (made in the constructor, which raises
        :class:`lidarmap.errors.RobotUnreachable`, a LinkError and a ConnectionError, when
        the robot is not there) and for each later attempt.
    detect_timeout : in ``auto``, how long to wait for a framed answer to the first PING, s.
    ping_interval : s between PINGs (clock offset) in framed mode.
    robot : :class:`lidarmap.sim.RobotParams` whose nominal speeds of the discrete commands
        fill the ``v``, ``omega`` columns of the commands stream (default: the thesis's robot).
    meta : extra JSON metadata for the log header.

    The link is thread-safe: a background thread receives, decodes, sends heartbeats and
    pings and reconnects; any thread may call :meth:`command`, :meth:`drive`,
    :meth:`stop` and :meth:`poll`. Decoded data is held until :meth:`poll` takes it, so
    call it regularly. Use as a context manager or call :meth:`close` (which stops a
    moving robot first).
    """

    def __init__(
        self,
        host: str,
        port: int,
        *,
        protocol: str = "auto",
        key: Union[None, str, bytes] = None,
        record: Union[None, str, Path] = None,
        overwrite: bool = False,
        reconnect: bool = True,
        backoff: Tuple[float, float] = (0.05, 2.0),
        connect_timeout: float = 5.0,
        detect_timeout: float = 1.0,
        ping_interval: float = 1.0,
        robot=None,
        meta: Optional[Dict[str, Any]] = None,
    ):
        if not isinstance(host, str) or not host:
            raise ValueError(f"host must be a host name or address, got {host!r}")
        if isinstance(port, bool) or not isinstance(port, int) or not 1 <= port <= 65535:
            raise ValueError(f"port must be a whole number 1-65535, got {port!r}")
        if protocol not in _PROTOCOLS:
            raise ValueError(f"protocol must be one of {_PROTOCOLS}, got {protocol!r}")
        self._key = key_bytes(key)
        if self._key is not None and protocol == "text":
            raise ValueError("a key needs the framed protocol: text command lines carry no tag")
        self._backoff = _backoff(backoff)
        if robot is None:
            from ..sim.robot import RobotParams

            robot = RobotParams()
        self._robot = robot
        self.host, self.port, self.requested_protocol = host, port, protocol
        self._reconnect = bool(reconnect)
        self._connect_timeout = positive(connect_timeout, "connect_timeout", "s")
        self._detect_timeout = positive(detect_timeout, "detect_timeout", "s")
        self._ping_interval = positive(ping_interval, "ping_interval", "s")
        self._t0 = time.monotonic()
        self.meta: Dict[str, Any] = {
            "source": "lidarmap.link",
            "robot": f"{host}:{port}",
            "protocol": protocol,
            "time_base": {
                "framed": "robot clock, s",
                "text": "arrival, s of the host's monotonic clock since the link started",
                "received": "s of the link's clock (host) when a chunk was handed on",
            },
            "text_protocol": {
                "quality": "0 (the text protocol sends none)",
                "gyro_rate": "NaN (the text protocol sends only the yaw)",
            },
            **dict(meta or {}),
        }
        self._box = Outbox(record, self.meta, overwrite, clock=self.time)
        self._init_shared()
        self._init_socket()
        try:
            self._connect()
        except OSError as exc:
            self._box.close()
            raise RobotUnreachable(f"cannot connect to the robot at {host}:{port}: {exc}") from exc
        self._thread = threading.Thread(target=self._run, name=f"RobotLink {host}:{port}", daemon=True)
        self._thread.start()

    def _init_shared(self) -> None:
        """State shared by the threads under self._lock: decoded data, published chunks,
        counters, the clock offset."""
        self._lock = self._box.lock
        self._pending = self._box.pending
        self._provisional = Streams()  # text lines received before the protocol is settled
        self._pending_commands: List[Tuple[float, int, float, float]] = []  # host time, code, v, omega
        self._counts: Dict[str, int] = {k: 0 for k in _COUNTERS}
        self._acks: Dict[str, int] = {r: 0 for r in proto.ACK_RESULTS}
        self._pongs: Deque[Tuple[float, float]] = deque(maxlen=_OFFSET_SAMPLES)  # (round trip s, offset s)
        self._status: Optional[proto.Status] = None
        self._offset: Optional[float] = None  # robot clock minus link clock, s (kept across reconnections)
        self._time_base: Optional[str] = None  # "host" or "robot": fixed by the first protocol settled
        self._replayed: Optional[int] = None  # seq of a command the robot refused as a replay
        self._replay_streak = 0  # replays since the last accepted command
        self._refused_as_observer = False  # the last command was refused: another client drives
        self._last_reconnect_time: Optional[float] = None

    def _init_socket(self) -> None:
        """The socket's state (self._send_lock guards writes, the sequence number and the
        motion state) and the reader thread's."""
        self._send_lock = threading.RLock()
        self._sock: Optional[socket.socket] = None
        self._mode: Optional[str] = None  # "detect", "text" or "framed" on the current connection
        self._settled = threading.Event()
        self._seq = initial_seq()
        self._active: Optional[Tuple[str, tuple]] = None  # the motion command being kept alive
        self._last_motion: Optional[Tuple[Tuple[str, tuple], int]] = None  # the last command and its seq
        self._next_heartbeat = 0.0
        self._next_ping = 0.0
        self._connected_at = 0.0
        self._dropped_at: Optional[float] = None
        self._frames = proto.FrameDecoder()
        self._text = TextLineParser()
        self._epoch_us = 0  # added to the robot's clock after it restarted
        self._last_robot_us: Optional[int] = None
        self._check_epoch = False
        self._fresh = False  # no byte yet on this connection
        self.refusal: Optional[str] = None  # the robot's BUSY line, when it had no slot for this link
        self._closing = threading.Event()

    # ---------------------------------------------------------------- public state
    def time(self) -> float:
        """The link's clock: s of the host's monotonic clock since the link was created."""
        return time.monotonic() - self._t0

    @property
    def protocol(self) -> Optional[str]:
        """The protocol on the current connection: "detect" (waiting for the answer to the
        first PING), "text", "framed", or None while disconnected."""
        return self._mode

    @property
    def connected(self) -> bool:
        return self._sock is not None

    @property
    def clock_offset(self) -> Optional[float]:
        """Robot clock minus the link's clock, s (framed protocol; None before the first
        PONG): the PONG with the shortest round trip among the last 8 (NTP's rule)."""
        return self._offset

    @property
    def round_trip(self) -> Optional[float]:
        """Shortest PING/PONG round trip among the last 8, s (None before the first PONG)."""
        with self._lock:
            return min(self._pongs)[0] if self._pongs else None

    @property
    def status(self) -> Optional[proto.Status]:
        """The robot's last STATUS message (framed protocol), or None."""
        return self._status

    @property
    def observer(self) -> bool:
        """True when the robot says another client drives it (framed protocol: the STATUS
        flag, or a command refused as "not_driver"): this link gets the stream, its motion
        commands are refused (a stop is obeyed). See also :attr:`refusal`, the robot's
        BUSY line when it had no slot for this link at all."""
        status = self._status
        if status is not None and status.flags & proto.STATUS_OBSERVER:
            return True
        return self._refused_as_observer

    @property
    def last_reconnect_time(self) -> Optional[float]:
        """s from the last lost connection to the next established one (None before any)."""
        return self._last_reconnect_time

    def stats(self) -> Dict[str, Any]:
        """Counters since the link was created: bytes, samples, decoded frames and lines and
        everything dropped (garbage, bad CRC, oversized length fields, malformed payloads,
        bad text lines, bytes of frames or lines cut by a disconnection), connections,
        commands, heartbeats, pings and the robot's acknowledgements by result."""
        with self._lock:
            c = dict(self._counts)
            for name, value in self._decoder_counts().items():
                c[name] += value
            c["dropped_bytes"] = c["frame_dropped_bytes"] + c["text_dropped_bytes"] + c["truncated_bytes"]
            c["reconnects"] = max(0, c["connections"] - 1)
            c["acks"] = dict(self._acks)
            return c

    def _decoder_counts(self) -> Dict[str, int]:
        """The current connection's decoder counters, by their names in stats()."""
        f, t = self._frames, self._text
        return {
            "frames": f.frames,
            "crc_errors": f.crc_errors,
            "oversized": f.oversized,
            "bad_version": f.bad_version,
            "malformed": f.malformed,
            "unknown": f.unknown,
            "frame_dropped_bytes": f.dropped_bytes,
            "text_lines": t.lines,
            "bad_lines": t.bad_lines,
            "text_dropped_bytes": t.dropped_bytes,
        }

    def wait_settled(self, timeout: float) -> bool:
        """Wait until the protocol of the current connection is known; True if it is."""
        return self._settled.wait(timeout)

    # ---------------------------------------------------------------- commands
    # ---------------------------------------------------------------- data
    def poll(self, timeout: float = 0.0) -> Recording:
        """Everything received since the last call, as a :class:`~lidarmap.recording.Recording`
        (streams lidar, gyro, encoders, commands; possibly all empty). Waits up to
        ``timeout`` seconds for data when none is ready. Text protocol: lidar angle rad
        (counter-clockwise, converted from the X4's clockwise degrees), range m, quality 0
        (the text protocol sends none); gyro yaw rad, rate NaN (not sent)."""
        return self._box.poll(timeout, self._publish, self._closing)

    def _publish(self) -> None:
        """Move decoded rows to the poll queue and the log (caller holds self._lock)."""
        if self._time_base is None:
            return  # held until the first protocol (and so the time base) is known
        self._box.publish(self._take_commands())

    def _take_commands(self) -> Optional[Commands]:
        """The commands sent so far, on the data's time base; in framed mode they wait for
        the first clock offset."""
        if not self._pending_commands:
            return None
        shift = 0.0
        if self._time_base == "robot":
            if self._offset is None:
                return None
            shift = self._offset
        rows, self._pending_commands = self._pending_commands, []
        t, code, v, omega = (np.array(c) for c in zip(*rows))
        return Commands(t=t + shift, code=code, v=v, omega=omega)

    # ---------------------------------------------------------------- connection
    def _run(self) -> None:
        delay = self._backoff[0]
        while not self._closing.is_set():
            if self._sock is None:
                if not self._reconnect:
                    break
                if self._closing.wait(delay):
                    break
                try:
                    self._connect()
                    delay = self._backoff[0]
                except OSError:
                    with self._lock:
                        self._counts["failed_attempts"] += 1
                    delay = min(2.0 * delay, self._backoff[1])
                continue
            self._step()
        if self._sock is not None:
            self._drop_connection()
        with self._lock:
            self._box.ready.notify_all()

    def _step(self) -> None:
        """Wait for bytes (at most until the next periodic task), decode, do the tasks."""
        now = self.time()
        due = [now + PUBLISH_INTERVAL]
        if self._active is not None:
            due.append(self._next_heartbeat)
        if self._mode == "framed":
            due.append(self._next_ping)
        if self._mode == "detect":
            due.append(self._connected_at + self._detect_timeout)
        wait = max(0.0, min(due) - now)
        sock = self._sock
        try:
            ready, _, _ = select.select([sock], [], [], wait)
            data = sock.recv(_RECV_SIZE) if ready else None
        except (OSError, ValueError):
            data = b""
        if data == b"":
            self._drop_connection()
            return
        if data:
            self._receive(data, self.time())
        self._periodic(self.time())

    def _periodic(self, now: float) -> None:
        if self._mode == "detect" and now - self._connected_at >= self._detect_timeout:
            # No frame came back: the original program. It holds the PING as the start of a
            # line; a newline ends it (an invalid line for the UNO), so the next command is whole.
            self._write(b"\n")
            self._settle("text")
        with self._send_lock:
            if self._replayed is not None:
                self._after_replay()
            if self._active is not None and now >= self._next_heartbeat and self._sock is not None:
                self._heartbeat()
                self._next_heartbeat = now + HEARTBEAT_INTERVAL
            if self._mode == "framed" and now >= self._next_ping and self._sock is not None:
                self._ping()
        with self._lock:
            self._publish()

    # ---------------------------------------------------------------- closing
    def close(self) -> None:
        """Stop a moving robot, end the background thread, close the socket and the log
        (idempotent). Data not yet polled stays available to :meth:`poll`."""
        if self._closing.is_set():
            return
        with self._send_lock:
            if self._active is not None:
                self._send_motion(("discrete", (0,)))
                self._active = None
                with self._lock:
                    self._counts["commands_sent"] += 1
                    self._pending_commands.append((self.time(), 0, 0.0, 0.0))
        self._closing.set()
        self._thread.join(timeout=5.0)
        if self._sock is not None:
            self._drop_connection()
        with self._lock:
            self._publish()
            self._pending_commands.clear()  # framed commands never placed on the robot clock (no PONG came)
            self._box.close()

    def __enter__(self) -> "RobotLink":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"RobotLink({self.host}:{self.port}, protocol={self._mode}, connected={self.connected})"
