"""Argument checks shared by the network modules (private)."""

from __future__ import annotations

import math

import numpy as np

from lefo.errors import ConfigError

__all__ = ["check_real", "check_count"]


def check_real(owner: str, name: str, value: object, low: float, high: float, *,
               low_open: bool = False, high_open: bool = False) -> float:
    """Check ``value`` is a finite real in the interval; return it as float.

    Raises ConfigError naming ``owner.name``, the allowed interval and the value.
    """
    lo_b, hi_b = ("(" if low_open else "["), (")" if high_open else "]")
    interval = f"{lo_b}{low:g}, {high:g}{hi_b}"
    ok_type = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    v = float(value) if ok_type else math.nan
    ok = (ok_type and math.isfinite(v)
          and (v > low if low_open else v >= low) and (v < high if high_open else v <= high))
    if not ok:
        raise ConfigError(f"{owner}.{name} must be a real number in {interval}; got {value!r}.")
    return v


def check_count(n: object, name: str = "n") -> int:
    """Check ``n`` is a non-negative integer (a number of packets or ticks); return it as int."""
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ConfigError(f"{name} (number of packets or ticks) must be a non-negative integer; "
                          f"got {n!r}.")
    return int(n)
