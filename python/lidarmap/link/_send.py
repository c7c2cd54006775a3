"""Sending to the robot: motion commands, heartbeats that keep them alive, PINGs, and
the sequence numbers a keyed robot checks (``firmware/PROTOCOL.md``). A part of
:class:`lidarmap.link.RobotLink`; the state it uses is set up there."""

from __future__ import annotations

import math
import socket
import time
from typing import Optional, Tuple, Union

import numpy as np

from . import wire as proto
from ..errors import LinkError
from ..io.recording import VELOCITY_COMMAND
from .text import command_code, command_line

HEARTBEAT_INTERVAL = 0.1  # s; PROTOCOL.md: at least every 200 ms while a motion command is active
_SEQ_EPOCH = 1704067200  # 2024-01-01 UTC, s
_SEQ_PER_SECOND = 16  # frames per second of wall clock that the starting sequence number allows
_REPLAY_JUMP = 1 << 16  # sequence numbers first skipped when the robot reports a replay


class LinkClosed(LinkError, ConnectionError):
    """The link is closed or the robot has gone and reconnection is off."""


def key_bytes(key: Union[None, str, bytes, bytearray]) -> Optional[bytes]:
    """A pre-shared key as bytes (a str is UTF-8), or None; raises ValueError unless 1-64 bytes."""
    if key is None:
        return None
    if isinstance(key, str):
        key = key.encode("utf-8")
    if not isinstance(key, (bytes, bytearray)) or not 1 <= len(key) <= 64:
        raise ValueError("key must be 1 to 64 bytes (a str is taken as UTF-8), or None for an open robot")
    return bytes(key)


def initial_seq() -> int:
    """A first sequence number above those of earlier sessions: a keyed robot refuses
    commands whose number is not above the last one it accepted, and it remembers that
    number until it reboots. 16 per second of wall clock since 2024 (wraps in 2032)."""
    return max(1, int((time.time() - _SEQ_EPOCH) * _SEQ_PER_SECOND)) & 0xFFFFFFFF


class Sender:
    """RobotLink's commands and what it sends on its own (heartbeats, pings)."""

    def command(self, code: int) -> bool:
        """Send a thesis command (0 stop, 1 forward, 2 backward, 3 left, 4 right).

        A motion command is kept alive with heartbeats (framed) or by repeating its line
        (text) every 100 ms until the next command; the robot's watchdog stops it 500 ms
        after they stop. Returns False when the robot is not connected (nothing was sent).
        """
        code = command_code(code)
        v, omega = self._robot.command_velocity(code)
        return self._send_command(("discrete", (code,)), code, v, omega)

    def drive(self, v: float, omega: float) -> bool:
        """Send a (v m/s, omega rad/s counter-clockwise) command; framed protocol only."""
        for name, value in (("v", v), ("omega", omega)):
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating)) or not math.isfinite(value):
                raise ValueError(f"{name} must be a finite number, got {value!r}")
        if self._sock is not None:
            self._settled.wait(self._detect_timeout + 1.0)
        if self._mode == "text":
            raise ValueError("the text protocol has only the commands 0-4; (v, omega) needs the framed protocol")
        return self._send_command(("velocity", (float(v), float(omega))), VELOCITY_COMMAND, float(v), float(omega))

    def stop(self) -> bool:
        """Send a stop (command 0)."""
        return self.command(0)

    def _send_command(self, kind: Tuple[str, tuple], code: int, v: float, omega: float) -> bool:
        if self._closing.is_set():
            raise LinkClosed("the link is closed")
        if self._sock is None:
            return False
        # Before the protocol is known, wait for it: a keyed robot needs the tagged frame.
        self._settled.wait(self._detect_timeout + 1.0)
        with self._send_lock:
            moving = kind[1] not in ((0,), (0.0, 0.0))  # a discrete 0 or v = omega = 0 is a stop
            if not self._send_motion(kind):
                return False
            self._last_motion = (kind, (self._seq - 1) & 0xFFFFFFFF)
            self._active = kind if moving else None
            self._next_heartbeat = self.time() + HEARTBEAT_INTERVAL
            with self._lock:
                self._counts["commands_sent"] += 1
                self._pending_commands.append((self.time(), code, v, omega))
        return True

    def _send_motion(self, kind: Tuple[str, tuple]) -> bool:
        """The command's frame or line; the caller holds the send lock."""
        if self._mode == "framed":
            if kind[0] == "discrete":
                return self._send_frame(lambda s, t: proto.encode_discrete_command(s, t, kind[1][0], key=self._key))
            return self._send_frame(lambda s, t: proto.encode_velocity_command(s, t, *kind[1], key=self._key))
        if kind[0] != "discrete":
            return False
        return self._write(command_line(kind[1][0]))

    def _send_frame(self, build) -> bool:
        with self._send_lock:
            frame = build(self._seq, self._host_us())
            if not self._write(frame):
                return False
            self._seq = (self._seq + 1) & 0xFFFFFFFF
            return True

    def _write(self, data: bytes) -> bool:
        with self._send_lock:
            sock = self._sock
            if sock is None:
                return False
            try:
                sock.sendall(data)
                return True
            except OSError:  # gone, or not reading for 2 s: a frame may be cut, so end the connection
                try:
                    sock.shutdown(socket.SHUT_RDWR)  # the reader thread sees it and reconnects
                except OSError:
                    pass
                return False

    def _host_us(self) -> int:
        return int(self.time() * 1e6)

    def _ping(self, first: bool = False) -> None:
        """Send a PING. The first one of a connection in ``auto`` has no 0x0A byte, so that
        the original ESP32 program (which cuts what it receives at newlines) forwards it to
        the UNO as one line that is not a command."""
        with self._send_lock:
            t = self._host_us()
            if first and self._mode == "detect":
                while b"\n" in proto.encode_ping(self._seq, t):
                    if b"\n" in self._seq.to_bytes(4, "little"):
                        self._seq = (self._seq + 1) & 0xFFFFFFFF
                    else:
                        t += 1
            if self._send_frame(lambda s, _t: proto.encode_ping(s, t)):
                with self._lock:
                    self._counts["pings_sent"] += 1
            self._next_ping = self.time() + self._ping_interval

    def _after_replay(self) -> None:
        """The robot refused a frame as a replay: it remembers a higher sequence number from
        an earlier session (it keeps it until it reboots). Jump past it and, if the refused
        frame was the last command, send that command again (caller holds the send lock)."""
        refused, self._replayed = self._replayed, None
        # 2^16 numbers, doubling while the refusals go on: any gap is passed in at most 16 jumps
        self._seq = (self._seq + (_REPLAY_JUMP << min(self._replay_streak, 15))) & 0xFFFFFFFF
        self._replay_streak += 1
        with self._lock:
            self._counts["replay_jumps"] += 1
        if self._last_motion is not None and self._last_motion[1] == refused and self._mode == "framed":
            kind = self._last_motion[0]
            if self._send_motion(kind):
                self._last_motion = (kind, (self._seq - 1) & 0xFFFFFFFF)

    def _heartbeat(self) -> None:
        """Keep the active motion command alive: a HEARTBEAT frame, or in text mode the
        command line again (the text protocol has no heartbeat; PROTOCOL.md)."""
        if self._mode == "framed":
            sent = self._send_frame(lambda s, t: proto.encode_heartbeat(s, t, key=self._key))
        else:
            sent = self._send_motion(self._active)
        if sent:
            with self._lock:
                self._counts["heartbeats_sent"] += 1
