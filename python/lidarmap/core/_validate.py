"""Argument checks shared by the public wrappers: every error names the argument.

One style for one mistake: a value of the wrong type raises :class:`ArgumentTypeError` (a
TypeError), a value of the right type but out of range or of the wrong shape raises
:class:`ArgumentError` (a ValueError), a number that is not whole where a count is needed
raises :class:`IntegerError` (both); all are :class:`lidarmap.Error`.
"""

from __future__ import annotations

import math
import numbers
from typing import Any, Optional

import numpy as np

from ..errors import ArgumentError, ArgumentTypeError, IntegerError

# The C++ core takes counts and iteration limits as 32-bit ints.
INT32_MAX = 2**31 - 1


def integer(value: Any, name: str, minimum: Optional[int] = None, maximum: Optional[int] = INT32_MAX) -> int:
    """``value`` as a Python int: a whole number (bool refused) within [minimum, maximum]."""
    if isinstance(value, (bool, np.bool_)):
        raise IntegerError(f"{name} must be a whole number, not a boolean ({value!r})")
    if not isinstance(value, numbers.Real):
        raise ArgumentTypeError(f"{name} must be a whole number, got {type(value).__name__}")
    if not isinstance(value, numbers.Integral):
        if not (math.isfinite(value) and float(value).is_integer()):
            raise IntegerError(f"{name} must be a whole number, got {value!r}")
        value = int(value)
    v = int(value)
    if minimum is not None and v < minimum:
        raise ArgumentError(f"{name} must be >= {minimum}, got {v}")
    if maximum is not None and v > maximum:
        raise ArgumentError(f"{name} must be <= {maximum}, got {v}")
    return v


def real(
    value: Any,
    name: str,
    unit: str = "",
    *,
    minimum: Optional[float] = None,
    maximum: Optional[float] = None,
    finite: bool = True,
) -> float:
    """``value`` as a float: a real number (bool refused), finite unless ``finite=False``,
    within [minimum, maximum]."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ArgumentTypeError(f"{name} must be a number{' in ' + unit if unit else ''}, got {type(value).__name__}")
    try:
        v = float(value)
    except OverflowError:
        raise ArgumentError(f"{name} is too large to be a float: {value!r}") from None
    u = f" {unit}" if unit else ""
    if math.isnan(v) or (finite and not math.isfinite(v)):
        raise ArgumentError(f"{name} must be finite{' (' + unit + ')' if unit else ''}, got {value!r}")
    if minimum is not None and not v >= minimum:
        raise ArgumentError(f"{name} must be >= {minimum}{u}, got {value!r}")
    if maximum is not None and not v <= maximum:
        raise ArgumentError(f"{name} must be <= {maximum}{u}, got {value!r}")
    return v


def as_points(value: Any, name: str, *, allow_empty: bool = True, check_finite: bool = True) -> np.ndarray:
    """Return `value` as a C-contiguous float64 array of shape (N, 2).

    An array that already has that layout is returned as it is (no copy), so it crosses
    into the C++ core without a copy. Other real dtypes and layouts are converted; an
    (N, 3) array is refused rather than silently cut. Non-finite coordinates raise, unless
    `check_finite` is False because the C++ core that takes the array checks them.
    """
    if (
        not check_finite
        and type(value) is np.ndarray
        and value.dtype == np.float64
        and value.ndim == 2
        and value.shape[1] == 2
        and value.flags.c_contiguous
        and (allow_empty or value.shape[0] > 0)
    ):
        return value
    if isinstance(value, np.ndarray):
        arr = value
    else:
        try:
            arr = np.asarray(value)
        except Exception as exc:  # pragma: no cover - numpy's own message is kept
            raise ArgumentTypeError(f"{name} must be an array of shape (N, 2), got {type(value).__name__}") from exc
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ArgumentTypeError(f"{name} must hold real numbers (float or int), got dtype {arr.dtype}")
    if arr.ndim == 1 and arr.size == 0:
        arr = arr.reshape(0, 2)
    if arr.ndim != 2 or arr.shape[1] != 2:
        raise ArgumentError(f"{name} must have shape (N, 2) in metres, got shape {arr.shape}")
    if not allow_empty and arr.shape[0] == 0:
        raise ArgumentError(f"{name} must not be empty")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if check_finite and not np.isfinite(arr).all():
        bad = int(np.count_nonzero(~np.isfinite(arr).all(axis=1)))
        raise ArgumentError(
            f"{name} has {bad} row(s) with NaN or inf; drop them first (e.g. points[np.isfinite(points).all(1)])"
        )
    return arr


def as_vector(value: Any, name: str, *, finite: bool = False) -> np.ndarray:
    """Return `value` as a contiguous 1-D float64 array."""
    arr = np.asarray(value)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ArgumentTypeError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    if arr.ndim != 1:
        raise ArgumentError(f"{name} must be one-dimensional, got shape {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if finite and not np.isfinite(arr).all():
        raise ArgumentError(f"{name} must be finite (no NaN or inf)")
    return arr


def as_pose(value: Any, name: str) -> np.ndarray:
    """Return a pose (x m, y m, theta rad) as a float64 array of shape (3,)."""
    arr = (
        np.asarray(value, dtype=np.float64)
        if not isinstance(value, np.ndarray)
        else value.astype(np.float64, copy=False)
    )
    if arr.shape != (3,):
        raise ArgumentError(f"{name} must be a pose (x, y, theta) of shape (3,), got shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise ArgumentError(f"{name} must be finite, got {arr}")
    return arr


def as_poses(value: Any, name: str, rows: str = "N") -> np.ndarray:
    """(N, 3) poses (x m, y m, theta rad) as C-contiguous float64; refuses NaN and inf.
    ``rows`` names the row count in the message (e.g. "K" for keyframes)."""
    arr = np.asarray(value)
    if arr.dtype == object or not (np.issubdtype(arr.dtype, np.floating) or np.issubdtype(arr.dtype, np.integer)):
        raise ArgumentTypeError(f"{name} must hold real numbers, got dtype {arr.dtype}")
    if arr.ndim != 2 or arr.shape[1] != 3:
        raise ArgumentError(f"{name} must have shape ({rows}, 3) (x m, y m, theta rad), got shape {arr.shape}")
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    finite = np.isfinite(arr).all(axis=1)
    if not finite.all():
        raise ArgumentError(f"{name} must be finite (no NaN or inf): row {int(np.argmin(finite))} is not")
    return arr


def as_matrix(value: Any, name: str, shape: tuple[int, int]) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.shape != shape:
        raise ArgumentError(f"{name} must have shape {shape}, got {arr.shape}")
    if not np.isfinite(arr).all():
        raise ArgumentError(f"{name} must be finite (no NaN or inf)")
    return arr


def as_covariance(value: Any, name: str, n: int = 3, *, semidefinite: bool = False) -> np.ndarray:
    """A covariance: a length-n diagonal, a scalar (n = 1) or an (n, n) symmetric matrix."""
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0 and n == 1:
        arr = arr.reshape(1, 1)
    elif arr.shape == (n,):
        arr = np.diag(arr)
    if arr.shape != (n, n):
        raise ArgumentError(
            f"{name} must be a diagonal of length {n} or a matrix of shape ({n}, {n}), got shape {arr.shape}"
        )
    if not np.isfinite(arr).all():
        raise ArgumentError(f"{name} must be finite (no NaN or inf)")
    if not (np.abs(arr - arr.T) <= 1e-9 * np.abs(arr.T)).all():  # np.allclose(rtol 1e-9, atol 0), 5x faster
        raise ArgumentError(f"{name} must be symmetric")
    ev = np.linalg.eigvalsh(arr)
    if semidefinite and ev.min() < 0.0:
        raise ArgumentError(f"{name} must be positive semidefinite (variances >= 0)")
    if not semidefinite and ev.min() <= 0.0:
        raise ArgumentError(f"{name} must be positive definite (variances > 0)")
    return arr


def positive(value: Any, name: str, unit: str = "") -> float:
    """``value`` as a float that is > 0 and finite (the checks of :func:`real`)."""
    try:
        v = real(value, name, unit)
    except ArgumentError as exc:
        if "too large" in str(exc):
            raise
        v = float("nan")
    if not v > 0.0:
        raise ArgumentError(f"{name} must be positive and finite{' (' + unit + ')' if unit else ''}, got {value}")
    return v
