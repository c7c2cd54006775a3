"""Checks and (de)serialisation shared by the simulator's parameter dataclasses."""

from __future__ import annotations

import dataclasses
import math
import numbers
from typing import Any, Mapping, Optional, Type, TypeVar

__all__ = ["check", "params_from_dict"]

P = TypeVar("P")


def check(
    obj: Any,
    name: str,
    unit: str,
    *,
    positive: bool = False,
    low: Optional[float] = None,
    high: Optional[float] = None,
    strict: bool = False,
    integer: bool = False,
    note: str = "",
) -> None:
    """Raise TypeError/ValueError naming ``type(obj).name`` unless the attribute is a finite
    real number (a whole number with ``integer``) in the given range. ``low`` is exclusive
    with ``strict``, otherwise inclusive; ``high`` is inclusive; ``positive`` means > 0."""
    value = getattr(obj, name)
    where = f"{type(obj).__name__}.{name}"
    unit_s = f" ({unit})" if unit else ""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{where} must be a number{unit_s}, got {value!r}")
    if integer and int(value) != value:
        raise ValueError(f"{where} must be a whole number, got {value!r}")
    v = float(value)
    bad = not math.isfinite(v)
    bad |= positive and not v > 0
    bad |= low is not None and (v <= low if strict else v < low)
    bad |= high is not None and v > high
    if bad:
        if positive:
            want = "positive and finite"
        elif low is not None and high is not None:
            want = f"in [{low}, {high}]"
        elif low is not None:
            want = f"{'>' if strict else '>='} {low}"
        else:
            want = "finite"
        extra = f"; {note}" if note else ""
        raise ValueError(f"{where} must be {want}{unit_s}, got {value!r}{extra}")


def params_from_dict(cls: Type[P], data: Optional[Mapping[str, Any]], where: str) -> P:
    """An instance of the dataclass ``cls`` with the defaults replaced by ``data``; unknown
    keys raise ValueError listing the known ones."""
    data = dict(data or {})
    known = {f.name for f in dataclasses.fields(cls)}  # type: ignore[arg-type]
    unknown = set(data) - known
    if unknown:
        raise ValueError(f"{where}: unknown {cls.__name__} keys {sorted(unknown)}; known: {sorted(known)}")
    if "mount" in data and isinstance(data["mount"], list):
        data["mount"] = tuple(data["mount"])
    return cls(**data)
