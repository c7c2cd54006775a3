"""The YDLiDAR X4 / X4 PRO straight on a USB-serial adapter (``lidarmap run --serial``).

The X4 talks at 128000 baud 8N1; ``A5 60`` starts scanning and ``A5 65`` stops it. Its
packets are decoded by :class:`lidarmap.x4.X4Decoder` (the firmware's decoder). The X4
sends no time: the samples of the bytes read at once are stamped back from their arrival,
one sample interval (1 / 5000 s) apart, on the host's monotonic clock since the source was
opened (never before the previous read's last sample, so times keep increasing).

>>> with X4Serial("/dev/ttyUSB0", record="x4.lmlog") as lidar:
...     chunk = lidar.poll(0.5)     # a lidarmap.Recording with a lidar stream
"""

from __future__ import annotations

import threading
import time
from pathlib import Path
from typing import Any, Dict, Optional, Union

import numpy as np

from ..core._validate import positive
from ..io.recording import Recording
from .x4 import X4_BAUD, X4_START_SCAN, X4_STOP, X4Decoder
from ._outbox import PUBLISH_INTERVAL, Outbox
from .text import x4_to_bearing

__all__ = ["X4Serial", "open_serial"]

_READ_SIZE = 4096
_READ_TIMEOUT = 0.05  # s


def open_serial(port: str, baudrate: int = X4_BAUD):
    """Open ``port`` with pyserial (8N1, short read timeout); a clear ImportError when
    pyserial is missing."""
    try:
        import serial
    except ImportError:
        raise ImportError(
            "reading an X4 from a serial port needs pyserial: pip install 'lidarmap[serial]' (or pip install pyserial)"
        ) from None
    return serial.Serial(port, baudrate, timeout=_READ_TIMEOUT)


class X4Serial:
    """LiDAR samples from an X4 on a serial port, as :class:`~lidarmap.recording.Recording`
    chunks (the same :meth:`poll` as :class:`~lidarmap.link.RobotLink`).

    Parameters
    ----------
    port : the serial device (``/dev/ttyUSB0``, ``COM3``).
    baudrate : 128000 for the X4.
    record : path of a lidarmap log holding exactly what :meth:`poll` returns.
    sample_rate : the X4's ranging rate, samples/s, for the time stamps.
    """

    def __init__(
        self,
        port: str,
        *,
        baudrate: int = X4_BAUD,
        record: Union[None, str, Path] = None,
        overwrite: bool = False,
        sample_rate: float = 5000.0,
        meta: Optional[Dict[str, Any]] = None,
    ):
        self._interval = 1.0 / positive(sample_rate, "sample_rate", "samples/s")
        self._serial = open_serial(port, baudrate)
        self.meta: Dict[str, Any] = {
            "source": "lidarmap.link.x4serial",
            "port": str(port),
            "baudrate": baudrate,
            "time_base": "arrival, s of the host's monotonic clock since the port opened",
            **dict(meta or {}),
        }
        self._box = Outbox(record, self.meta, overwrite, clock=lambda: time.monotonic() - self._t0)
        self._decoder = X4Decoder()
        self._t0 = time.monotonic()
        self._last_t = -np.inf
        self._counts = {"bytes_received": 0, "packets": 0, "lidar_samples": 0, "revolutions": 0}
        self.scan_rate: Optional[float] = None
        self._closing = threading.Event()
        self._serial.write(X4_START_SCAN)
        self._thread = threading.Thread(target=self._run, name=f"X4Serial {port}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        next_publish = time.monotonic() + PUBLISH_INTERVAL
        while not self._closing.is_set():
            try:
                data = self._serial.read(_READ_SIZE)
            except Exception:  # the adapter was unplugged: serial.SerialException, OSError
                break
            if data:
                self._receive(data, time.monotonic() - self._t0)
            if time.monotonic() >= next_publish:
                next_publish = time.monotonic() + PUBLISH_INTERVAL
                with self._box.lock:
                    self._box.publish()

    def _receive(self, data: bytes, now: float) -> None:
        packets = self._decoder.feed(data)
        with self._box.lock:
            self._counts["bytes_received"] += len(data)
            if not packets:
                return
            angles = np.concatenate([p.angles for p in packets])
            ranges = np.concatenate([p.ranges for p in packets])
            n = len(angles)
            start = max(now - (n - 1) * self._interval, self._last_t + self._interval)
            t = start + np.arange(n) * self._interval
            self._last_t = float(t[-1]) if n else self._last_t
            for p in packets:
                if p.zero:
                    self._counts["revolutions"] += 1
                    if p.scan_rate is not None:
                        self.scan_rate = p.scan_rate
            self._counts["packets"] += len(packets)
            self._counts["lidar_samples"] += n
            quality = np.where(ranges > 0, 255, 0).astype(np.uint8)  # the X4 reports no intensity
            self._box.pending.lidar.append((t, x4_to_bearing(angles), ranges.astype(np.float64), quality))

    def poll(self, timeout: float = 0.0) -> Recording:
        """Everything decoded since the last call (waits up to ``timeout`` s for data)."""
        return self._box.poll(timeout, self._box.publish, self._closing)

    def stats(self) -> Dict[str, Any]:
        """Bytes, packets, samples, zero packets, checksum errors and dropped bytes."""
        with self._box.lock:
            return {
                **self._counts,
                "checksum_errors": self._decoder.checksum_errors,
                "dropped_bytes": self._decoder.dropped_bytes,
                "scan_rate": self.scan_rate,
            }

    def close(self) -> None:
        """Stop the X4's scan, close the port and the log (idempotent)."""
        if self._closing.is_set():
            return
        self._closing.set()
        self._thread.join(timeout=2.0)
        try:
            self._serial.write(X4_STOP)
        except Exception:
            pass
        self._serial.close()
        with self._box.lock:
            self._box.publish()
            self._box.close()

    def __enter__(self) -> "X4Serial":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()
