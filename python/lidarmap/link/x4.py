"""YDLiDAR X4 / X4 PRO straight from its serial port (128000 baud, 8N1).

The decoder is the robot firmware's own (``firmware/lib/src/x4.cpp``): packets with header
``AA 55``, the zero-packet bit and scan frequency in CT, FSA/LSA with their check bits, the XOR
checksum, distances ``Si / 4`` mm and the triangulation angle correction
``atan(21.8 (155.3 - d) / (155.3 d))``. The X4 speaks millimetres and degrees; this API
returns metres and radians.

>>> dec = X4Decoder()
>>> for packet in dec.feed(port.read(4096)):   # any chunking
...     if packet.zero: print("new revolution at", packet.scan_rate, "Hz")
...     use(packet.angles, packet.ranges)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import List, Optional

import numpy as np

from .. import _core

__all__ = ["X4Decoder", "X4Packet", "X4_START_SCAN", "X4_STOP", "X4_BAUD", "angle_correction"]

#: Command bytes that start and stop scanning (write them to the serial port).
X4_START_SCAN: bytes = _core.X4_START_SCAN
X4_STOP: bytes = _core.X4_STOP
#: The X4's serial speed, baud.
X4_BAUD = 128000


@dataclass(frozen=True)
class X4Packet:
    """One checksum-valid packet.

    Attributes
    ----------
    zero : True for the zero packet that starts a revolution.
    angles : (N,) corrected sample angles, rad in [0, 2 pi), in the X4's own frame.
    ranges : (N,) distances, m; 0 where the X4 got no return.
    scan_rate : revolutions per second reported by a zero packet, Hz; None otherwise (and for
        firmware that does not report it).
    """

    zero: bool
    angles: np.ndarray = field(repr=False)
    ranges: np.ndarray = field(repr=False)
    scan_rate: Optional[float] = None


def angle_correction(distance_m: float) -> float:
    """The X4's triangulation angle correction for a distance in m, rad (0 for no return)."""
    return float(np.radians(_core.x4_angle_correction_deg(float(distance_m) * 1000.0)))


class X4Decoder:
    """Incremental X4 decoder: feed bytes as they come, get whole packets back.

    Bytes that cannot start a packet are dropped and counted; after a bad checksum the search
    restarts right after the false header, so a valid packet behind garbage is still found.
    A packet split across reads is held until its last byte arrives.
    """

    def __init__(self) -> None:
        self._d = _core.X4Decoder()

    def feed(self, data) -> List[X4Packet]:
        """Decode ``data`` (bytes, bytearray or memoryview); returns the completed packets."""
        if isinstance(data, str) or not isinstance(data, (bytes, bytearray, memoryview)):
            raise TypeError(f"data must be bytes, bytearray or memoryview, got {type(data).__name__}")
        return [X4Packet(bool(z), a, r, rate) for z, a, r, rate in self._d.feed(data)]

    def reset(self) -> None:
        """Forget a partly received packet (e.g. after reopening the port)."""
        self._d.reset()

    @property
    def packets(self) -> int:
        """Packets decoded so far."""
        return self._d.packets

    @property
    def checksum_errors(self) -> int:
        """Complete packets rejected for their checksum."""
        return self._d.checksum_errors

    @property
    def dropped_bytes(self) -> int:
        """Bytes discarded: garbage and the bytes of rejected packets."""
        return self._d.dropped_bytes

    @property
    def pending_bytes(self) -> int:
        """Bytes held while waiting for the rest of a packet."""
        return self._d.pending_bytes
