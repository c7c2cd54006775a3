"""Scan times you can trust: a log's stamps checked, or times from the scan order.

Real logs carry stamps that are all 0 (Örebro, Freiburg campus), printed with too few
digits to differ (Belgioioso, the CSAIL corrected log), or that jump by 2^32 s
(the Infinite Corridor). Nothing downstream may divide by such a stamp difference, and a
trajectory written with them cannot be paired with its reference. :func:`scan_clock`
checks the stamps of a whole log and, when they cannot be used, times the scans from their
order and the sensor's period instead -- the scan order and the sensor rate still hold.

>>> clock = scan_clock([0.0, 0.0, 0.0, 0.0], period=0.1)
>>> clock.source, clock.times.tolist()
('order', [0.0, 0.1, 0.2, 0.30000000000000004])
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..core._validate import positive

__all__ = ["ScanClock", "scan_clock", "DEFAULT_SCAN_PERIOD"]

DEFAULT_SCAN_PERIOD = 0.1
"""s between scans when neither the stamps nor the caller say (a 10 Hz scanner)."""

# At most this fraction of the intervals may fail to increase (the few late messages of a
# real log are mapped at their predecessor's time); more means the stamps are not times.
_MAX_BAD_FRACTION = 0.05
# An interval this many times the median one, and over an hour, is a clock jump, not a pause.
_JUMP_FACTOR = 1000.0
_JUMP_MIN_S = 3600.0


@dataclass(frozen=True)
class ScanClock:
    """The times a log's scans are mapped at.

    times : (N,) s, non-decreasing.
    source : "stamps" (the log's own, the few that went backwards held at their
        predecessor's time) or "order" (scan k at k * period).
    reason : why the stamps were not used, in words ("" when they were).
    period : s per scan when timed from the order (the median stamp interval otherwise).
    held : stamps that went backwards and were held at the previous time.
    """

    times: np.ndarray
    source: str
    reason: str
    period: float
    held: int = 0

    @property
    def trusted(self) -> bool:
        """True when the times are the log's own stamps (a real-time factor means something)."""
        return self.source == "stamps"


def scan_clock(stamps, *, period: float | None = None) -> ScanClock:
    """Check a log's scan stamps (s) and return the times to map the scans at.

    The stamps are used when they increase (at most 5 % of the intervals may fail to, and
    are held at the previous time) without a jump of more than 1000 median intervals and an
    hour. Otherwise -- all zero, all equal, mostly non-increasing, or jumping -- scan k is
    timed at ``k * period``: ``period`` s when given, else the median of the stamps' positive
    intervals when at least half of them increase, else :data:`DEFAULT_SCAN_PERIOD`.
    Non-finite stamps raise ValueError naming the first one.
    """
    t = np.asarray(stamps, dtype=np.float64).reshape(-1)
    if period is not None:
        period = positive(period, "period", "s")
    bad = np.flatnonzero(~np.isfinite(t))
    if bad.size:
        raise ValueError(f"scan stamp {bad[0]} is not finite ({t[bad[0]]}); {bad.size} non-finite stamp(s) in all")
    n = t.size
    if n < 2:
        return ScanClock(t.copy(), "stamps", "", period or DEFAULT_SCAN_PERIOD)
    d = np.diff(t)
    pos = d > 0
    median = float(np.median(d[pos])) if pos.any() else 0.0
    reason = ""
    if not pos.any():
        reason = "all stamps are equal" if t[0] != 0.0 or (t != 0).any() else "every stamp is 0"
    elif 1.0 - pos.mean() > _MAX_BAD_FRACTION:
        reason = f"{int((~pos).sum())} of {n - 1} stamp intervals do not increase"
    else:
        jumps = np.flatnonzero(d > max(_JUMP_FACTOR * median, _JUMP_MIN_S))
        if jumps.size:
            reason = f"the stamps jump by {d[jumps[0]]:.6g} s after scan {jumps[0]}"
    if not reason:
        held = np.maximum.accumulate(t)
        return ScanClock(held, "stamps", "", median, int((~pos).sum()))
    if period is None:
        period = median if pos.mean() >= 0.5 and median > 0 else DEFAULT_SCAN_PERIOD
    return ScanClock(np.arange(n, dtype=np.float64) * period, "order", reason, float(period))
