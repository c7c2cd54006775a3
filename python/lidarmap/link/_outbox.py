"""Decoded data on its way to ``poll()`` and to the log, shared by the live sources."""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, Callable, Dict, List, Optional, Tuple, Union

import numpy as np

from ..io.lmlog import LogWriter
from ..io.recording import Commands, EncoderTicks, GyroReadings, LidarSamples, Received, Recording

PUBLISH_INTERVAL = 0.1  # s between moves of decoded data to poll() and the log
LOG_FLUSH_INTERVAL = 0.5  # s; with the publish interval, data is on disk within 0.6 s


class Streams:
    """Decoded rows waiting to be published, per stream, as lists of column tuples."""

    def __init__(self) -> None:
        self.lidar: List[Tuple[np.ndarray, ...]] = []  # t, angle, range, quality
        self.gyro: List[Tuple[np.ndarray, ...]] = []  # t, rate, yaw
        self.encoders: List[Tuple[np.ndarray, ...]] = []  # t, left, right

    def samples(self) -> int:
        """LiDAR samples held."""
        return sum(len(p[0]) for p in self.lidar)

    def take(self) -> Dict[str, Any]:
        """The held rows as stream objects (absent streams left out); empties the holder."""
        out: Dict[str, Any] = {}
        for name, cls in (("lidar", LidarSamples), ("gyro", GyroReadings), ("encoders", EncoderTicks)):
            parts = getattr(self, name)
            if parts:
                cols = [c.name for c in cls.COLUMNS]
                out[name] = cls(**{c: np.concatenate([p[i] for p in parts]) for i, c in enumerate(cols)})
            setattr(self, name, [])
        return out


class Outbox:
    """Published chunks for ``poll()``, each also appended to the log (so the log holds
    exactly what ``poll()`` returns, in the same order)."""

    def __init__(
        self,
        record: Union[None, str, Path],
        meta: Dict[str, Any],
        overwrite: bool,
        clock: Callable[[], float] = time.monotonic,
    ):
        self.clock = clock  # the link's clock, s: the time each chunk is stamped as received
        self.lock = threading.RLock()
        self.ready = threading.Condition(self.lock)
        self.pending = Streams()
        self._chunks: List[Recording] = []
        self._log = (
            None if record is None else LogWriter(record, meta, flush_interval=LOG_FLUSH_INTERVAL, overwrite=overwrite)
        )

    def publish(self, commands: Optional[Commands] = None) -> None:
        """Move the pending rows (and ``commands``) out as one chunk (caller holds the lock)."""
        streams = self.pending.take()
        if commands is not None and len(commands):
            streams["commands"] = commands
        if not streams:
            return
        counts = {n: [len(streams[n]) if n in streams else 0] for n in Received.COUNTED}
        streams["received"] = Received(t=[self.clock()], **counts)  # a replay cuts the same chunks
        chunk = Recording(**streams)
        if self._log is not None:
            self._log.write(chunk)
        self._chunks.append(chunk)
        self.ready.notify_all()

    def poll(self, timeout: float, publish: Callable[[], None], closed: threading.Event) -> Recording:
        """Everything published so far (after ``publish()``), waiting up to ``timeout`` s."""
        if isinstance(timeout, bool) or not isinstance(timeout, (int, float)) or not timeout >= 0:
            raise ValueError(f"timeout must be a number of seconds >= 0, got {timeout!r}")
        deadline = time.monotonic() + timeout
        with self.ready:
            publish()
            while not self._chunks:
                left = deadline - time.monotonic()
                if left <= 0 or closed.is_set():
                    break
                self.ready.wait(min(left, PUBLISH_INTERVAL))
                publish()
            parts, self._chunks = self._chunks, []
        if not parts:
            return Recording()
        return parts[0] if len(parts) == 1 else Recording.concatenate(parts, meta={})

    def close(self) -> None:
        with self.lock:
            if self._log is not None:
                self._log.close()
