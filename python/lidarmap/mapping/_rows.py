"""A growing table of float64 rows in one NumPy buffer (amortised doubling): a trajectory
of N poses costs 8 * width * N bytes, not a Python list per row."""

from __future__ import annotations

import numpy as np


class Rows:
    """Rows of ``width`` floats appended one at a time; ``array()`` returns a copy (N, width)."""

    __slots__ = ("_buf", "_n")

    def __init__(self, width: int):
        self._buf = np.empty((64, width), dtype=np.float64)
        self._n = 0

    def append(self, row) -> None:
        if self._n == len(self._buf):
            self._buf = np.concatenate([self._buf, np.empty_like(self._buf)])
        self._buf[self._n] = row
        self._n += 1

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, i: int) -> np.ndarray:
        """Row ``i`` (negative counts from the end), a view."""
        if not -self._n <= i < self._n:
            raise IndexError(f"row {i} of {self._n}")
        return self._buf[i % self._n]

    def array(self) -> np.ndarray:
        return self._buf[: self._n].copy()

    @property
    def nbytes(self) -> int:
        return self._buf.nbytes
