"""Cutting a trace where its samples stop for a while (a recording paused, a logger stalled).

The readers refuse a gap longer than ``max_gap_samples`` sample periods (interpolating
across it would invent samples); read with ``ReadOptions(max_gap_samples=None)`` and cut the
trace into its gap-free pieces here.
"""

from __future__ import annotations

import numpy as np

from ..errors import DataError
from ..trace import Trace
from ._checks import MAX_GAP_SAMPLES

__all__ = ["split_at_gaps"]


def split_at_gaps(trace: Trace, max_gap_samples: float = MAX_GAP_SAMPLES, min_rows: int = 2) -> list[Trace]:
    """The gap-free pieces of ``trace``, in order, named ``NAME#0``, ``NAME#1`` … (one piece: unchanged).

    A gap is a time step longer than ``max_gap_samples`` × the median step; pieces shorter
    than ``min_rows`` are dropped.
    """
    if not max_gap_samples >= 1.0:
        raise DataError(f"max_gap_samples must be >= 1; got {max_gap_samples!r}")
    if len(trace) < 2:
        return [trace]
    step = np.diff(trace.time)
    cuts = np.flatnonzero(step > max_gap_samples * float(np.median(step))) + 1
    if cuts.size == 0:
        return [trace]
    bounds = [0, *cuts.tolist(), len(trace)]
    pieces = [(a, b) for a, b in zip(bounds[:-1], bounds[1:]) if b - a >= min_rows]
    return [trace.slice(a, b, name=f"{trace.name}#{i}") for i, (a, b) in enumerate(pieces)]
