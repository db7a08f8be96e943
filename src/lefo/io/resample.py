"""Resampling a recording onto the working grid (1 kHz unless set), one rule per feature group.

The grid is ``k / rate_hz`` seconds from the recording's first sample, up to its last sample.
The rules (set per group in a mapping's ``[resample]`` table):

``linear``
    linear interpolation at each grid instant (default for position and velocity: smooth
    signals). Where the grid falls on a sample (2 kHz → 1 kHz: every other sample) the value
    is that sample, so encoder positions stay whole counts.
``hold``
    zero-order hold: the last sample at or before the grid instant (the authors' archive's
    rule for force: deadband-held steps stay steps).
``mean``
    the mean of the samples in the working period ending at the grid instant, ``(t − T, t]``
    with ``T = 1 / rate_hz``; the last sample where the period holds none (upsampling).
    Default for force: at 2 kHz → 1 kHz it averages the two samples of each millisecond, a
    boxcar anti-aliasing filter of the force sensors' noise (first zero at the working rate)
    that delays the force by a quarter of a working period (0.25 ms).

Why no zero-phase filter (``scipy.signal.resample_poly``/``decimate``, whose FIRs span ±10 source
samples): each resampled value would hold up to 10 ms of the future, and lefo predicts the next
sample from the past; a causal rule keeps every value a function of samples at or before it.
Positions and velocities of human motion (< 20 Hz) need no filter at 500 Hz Nyquist.

Irregular clocks are handled as for the authors' archive (:mod:`lefo.io.archive`): timestamps
must be strictly increasing (the readers check it), the grid starts at the first sample, and
each rule above is evaluated at the grid instants from the samples as they are. A clock is
reported irregular when a step differs from the median step by more than 1 %.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, DataError
from .mapping import RESAMPLE_RULES

__all__ = ["Resampled", "resample", "source_rate_hz"]

_IRREGULAR = 0.01  # a step more than 1 % off the median step makes the clock irregular


@dataclass(frozen=True, eq=False)
class Resampled:
    """Grid values and what was done: ``time`` (K,) s from the first sample, ``values`` (K, k)."""

    time: np.ndarray
    values: np.ndarray
    source_rate_hz: float
    source_rows: int
    irregular: bool
    max_step_s: float
    unchanged: bool  # the source was already on the grid: values copied as they are


def source_rate_hz(time_s: np.ndarray) -> tuple[float, bool, float]:
    """(rate from the median step, whether the clock is irregular, the largest step in s)."""
    step = np.diff(time_s)
    median = float(np.median(step))
    irregular = bool(np.abs(step - median).max() > _IRREGULAR * median)
    return 1.0 / median, irregular, float(step.max())


def _mean_rule(t: np.ndarray, v: np.ndarray, grid: np.ndarray, period: float) -> np.ndarray:
    eps = 1e-6 * period
    hi = np.searchsorted(t, grid + eps, side="right")  # samples at or before t
    lo = np.searchsorted(t, grid - period + eps, side="right")  # samples at or before t − T
    count = hi - lo
    total = np.zeros((grid.shape[0], v.shape[1]))
    last = v.shape[0] - 1
    for i in range(int(count.max(initial=0))):  # a few passes (2 at 2 kHz → 1 kHz): sums in sample order
        total += np.where((i < count)[:, None], v[np.minimum(lo + i, last)], 0.0)
    out = v[hi - 1].copy()  # none in the period: hold the last sample
    some = count > 0
    out[some] = total[some] / count[some, None]
    return out


def resample(time_s: np.ndarray, values: np.ndarray, rules: Sequence[str], rate_hz: float) -> Resampled:
    """Resample ``values`` (n, k) sampled at ``time_s`` (n,) onto the ``rate_hz`` grid.

    ``rules[j]`` is the rule of column j (``linear``, ``hold`` or ``mean``; module docstring).
    """
    if not (isinstance(rate_hz, (int, float)) and math.isfinite(rate_hz) and rate_hz > 0):
        raise ConfigError(f"the working rate must be a positive number of Hz; got {rate_hz!r}")
    if len(rules) != values.shape[1] or any(r not in RESAMPLE_RULES for r in rules):
        raise ConfigError(f"one rule of {RESAMPLE_RULES} per column is needed; got {list(rules)}")
    n = time_s.shape[0]
    if n < 2:
        raise DataError(f"resampling needs at least 2 samples; got {n}")
    t = time_s - time_s[0]  # (n,) s from the first sample
    rate, irregular, max_step = source_rate_hz(t)
    period = 1.0 / rate_hz
    count = int(math.floor(t[-1] * rate_hz + 1e-6)) + 1
    grid = np.arange(count, dtype=np.float64) / rate_hz  # (K,) s
    if not irregular and abs(rate / rate_hz - 1.0) < 1e-6:
        m = min(count, n)
        return Resampled(grid[:m], values[:m].copy(), rate, n, False, max_step, True)
    out = np.empty((count, values.shape[1]), dtype=np.float64)
    hold = np.searchsorted(t, grid + 1e-6 * period, side="right") - 1
    mean_cols = [j for j, r in enumerate(rules) if r == "mean"]
    if mean_cols:
        out[:, mean_cols] = _mean_rule(t, values[:, mean_cols], grid, period)
    on_sample = np.abs(t[hold] - grid) <= 1e-6 * period  # grid instants that are sample instants
    for j, rule in enumerate(rules):
        if rule == "linear":
            out[:, j] = np.where(on_sample, values[hold, j], np.interp(grid, t, values[:, j]))
        elif rule == "hold":
            out[:, j] = values[hold, j]
    return Resampled(grid, out, rate, n, irregular, max_step, False)
