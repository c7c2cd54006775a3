"""Decoding what the robot sends: text lines or frames into the pending streams, the
robot's clock (shifted on when it restarts) and the clock offset from PONGs. A part of
:class:`lidarmap.link.RobotLink`; the state it uses is set up there."""

from __future__ import annotations

import numpy as np

from . import wire as proto
from ._outbox import Streams
from .text import x4_to_bearing


#: The line a robot without a free client slot sends before it closes the connection.
BUSY_PREFIX = b"BUSY "


class Decoder:
    """RobotLink's reading side: bytes in, rows of the pending streams out."""

    def _receive(self, data: bytes, now: float) -> None:
        with self._lock:
            self._counts["bytes_received"] += len(data)
            if self._fresh:  # the first bytes of a connection: a robot with no slot for us says so
                self._fresh = False
                if data.startswith(BUSY_PREFIX):
                    self.refusal = data.split(b"\n", 1)[0].decode("ascii", errors="replace").strip()
                    return  # the robot closes the connection
            if self._mode == "detect":
                start = data.find(proto.SYNC[:1])  # text is ASCII: a 0xEB byte starts the frames
                if start < 0:
                    self._text_samples(data, now, self._provisional)
                    return
                self._text_samples(data[:start], now, self._provisional)
                self._settle("framed")
                data = data[start:]
            if self._mode == "text":
                self._text_samples(data, now, self._pending)
            elif self._mode == "framed":
                for msg in self._frames.feed(data):
                    self._message(msg, now)

    def _text_samples(self, data: bytes, now: float, into: Streams) -> None:
        angle_deg, distance_mm, yaw_deg = self._text.feed(data)
        n = len(angle_deg)
        if not n:
            return
        # On a robot time base (an earlier connection was framed) arrival times are moved to it.
        shift = (self._offset or 0.0) if self._time_base == "robot" else 0.0
        t = np.full(n, now + shift)
        rng = distance_mm / 1000.0
        into.lidar.append((t, x4_to_bearing(np.radians(angle_deg)), rng, np.zeros(n, dtype=np.uint8)))
        into.gyro.append((t.copy(), np.full(n, np.nan), np.mod(np.radians(yaw_deg), 2.0 * np.pi)))
        self._counts["lidar_samples"] += n
        self._counts["gyro_readings"] += n

    def _robot_seconds(self, time_us: int, now: float) -> float:
        """A robot time stamp as seconds, shifted if the robot's clock restarted."""
        if self._check_epoch:
            self._check_epoch = False
            if self._last_robot_us is not None and time_us + self._epoch_us < self._last_robot_us:
                gap_us = int((now - (self._dropped_at if self._dropped_at is not None else now)) * 1e6)
                self._epoch_us = self._last_robot_us + gap_us - time_us
        us = time_us + self._epoch_us
        if self._last_robot_us is None or us > self._last_robot_us:
            self._last_robot_us = us
        return us * 1e-6

    def _message(self, msg: proto.Message, now: float) -> None:
        t0 = self._robot_seconds(msg.time_us, now)
        if isinstance(msg, proto.LidarSamples):
            n = len(msg.angles)
            if n:
                t = t0 + np.arange(n) * (msg.sample_interval_us * 1e-6)
                self._robot_seconds(msg.time_us + (n - 1) * msg.sample_interval_us, now)
                self._pending.lidar.append(
                    (t, x4_to_bearing(msg.angles), msg.ranges.astype(np.float64), msg.quality.astype(np.uint8))
                )
                self._counts["lidar_samples"] += n
        elif isinstance(msg, proto.Gyro):
            self._pending.gyro.append((np.array([t0]), np.array([msg.rate]), np.array([msg.yaw])))
            self._counts["gyro_readings"] += 1
        elif isinstance(msg, proto.Encoders):
            self._pending.encoders.append((np.array([t0]), np.array([msg.left_ticks]), np.array([msg.right_ticks])))
            self._counts["encoder_readings"] += 1
        elif isinstance(msg, proto.Pong):
            host_us = int(now * 1e6)
            round_trip = (host_us - msg.host_send_us) - (msg.time_us - msg.robot_receive_us)
            self._pongs.append((round_trip * 1e-6, (msg.clock_offset_us(host_us) + self._epoch_us) * 1e-6))
            self._offset = min(self._pongs)[1]
            self._counts["pongs"] += 1
        elif isinstance(msg, proto.Status):
            self._status = msg
        elif isinstance(msg, proto.CommandAck):
            self._acks[msg.result] += 1
            if msg.result == "replay":
                # a refused heartbeat must not hide a refused command: that one is sent again
                last = self._last_motion
                if self._replayed is None or (last is not None and msg.acked_seq == last[1]):
                    self._replayed = msg.acked_seq
            elif msg.result == "accepted":
                self._replay_streak = 0
                self._refused_as_observer = False
            elif msg.result == "not_driver":
                self._refused_as_observer = True
        else:
            self._counts["unexpected_messages"] += 1
