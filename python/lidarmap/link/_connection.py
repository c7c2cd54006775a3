"""The connection's lifecycle: connect (and pick the protocol), settle it, drop it. A part
of :class:`lidarmap.link.RobotLink`; the state it uses is set up there."""

from __future__ import annotations

import socket

from . import wire as proto
from ._outbox import Streams
from .text import TextLineParser


class Connection:
    """RobotLink's connecting and disconnecting."""

    def _connect(self) -> None:
        sock = socket.create_connection((self.host, self.port), timeout=self._connect_timeout)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(2.0)  # a robot that stops reading makes sendall fail instead of hang
        now = self.time()
        with self._send_lock:
            self._sock = sock
            self._connected_at = now
            self._check_epoch = True
            self._fresh = True
            with self._lock:
                self._frames = proto.FrameDecoder()
                self._text = TextLineParser()
                self._counts["connections"] += 1
                self._pongs.clear()  # a new connection may be a rebooted robot
                if self._dropped_at is not None:
                    self._last_reconnect_time = now - self._dropped_at
            self._settled.clear()
            if self.requested_protocol == "text" or self._time_base == "host":
                self._settle("text")
            else:
                if self.requested_protocol == "framed":
                    self._settle("framed")
                else:
                    self._mode = "detect"
                self._ping(first=True)

    def _settle(self, mode: str) -> None:
        self._mode = mode
        with self._lock:
            if self._time_base is None:
                self._time_base = "host" if mode == "text" else "robot"
            held = self._provisional
            self._provisional = Streams()
            if mode == "text":
                self._pending.lidar += held.lidar
                self._pending.gyro += held.gyro
            else:  # lines lidarmap's ESP32 sent before it switched: host-clock times, discarded
                self._counts["discarded_text_lines"] += held.samples()
        self._settled.set()

    def _drop_connection(self) -> None:
        """The robot is gone: count what was cut, record the stop its watchdog makes."""
        now = self.time()
        with self._send_lock:
            if self._sock is not None:
                try:
                    self._sock.close()
                except OSError:
                    pass
            was_moving = self._active is not None
            self._active = None
            with self._lock:
                self._counts["disconnects"] += 1
                self._dropped_at = now
                self._text.reset()
                self._counts["truncated_bytes"] += self._frames.pending_bytes
                for name, value in self._decoder_counts().items():
                    self._counts[name] += value
                self._frames = proto.FrameDecoder()
                self._text = TextLineParser()
                self._counts["discarded_text_lines"] += self._provisional.samples()
                self._provisional = Streams()  # the protocol of that connection was never known
                if was_moving:  # the robot stops when the PC disconnects (PROTOCOL.md, watchdog)
                    self._pending_commands.append((now, 0, 0.0, 0.0))
                self._publish()
                self._mode = None
                self._sock = None  # last: once disconnected shows, the counts above are in
        self._settled.clear()
