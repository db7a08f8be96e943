"""Packet-loss processes of a haptic link: Bernoulli and Gilbert–Elliott, and burst statistics.

Gilbert–Elliott: a two-state Markov chain evaluated once per packet, with p = P(good → bad),
r = P(bad → good), and per-state loss probabilities ``loss_good`` and ``loss_bad``. The bad
state's stationary share is p / (p + r) and its mean sojourn 1 / r; with loss_bad = 1 and
loss_good = 0 these are exactly the packet loss rate and the mean burst length
(:func:`ge_parameters` inverts them). Linux netem's ``loss gemodel p r 1-h 1-k`` is the same
model: its 1−h is the loss probability in the bad state (``loss_bad``) and 1−k the one in the
good state (``loss_good``); :func:`netem_gemodel` writes that option.

Bernoulli: each packet lost independently with probability ``rate``; loss runs are then
geometric with mean length 1 / (1 − rate).
"""

from __future__ import annotations

import math

import numpy as np

from lefo.errors import ConfigError, DataError
from lefo.network._checks import check_count, check_real

__all__ = [
    "ge_parameters",
    "netem_gemodel",
    "bernoulli_loss",
    "gilbert_elliott_loss",
    "burst_lengths",
]


def ge_parameters(loss_rate: float, burst_mean: float) -> tuple[float, float]:
    """Gilbert–Elliott transition probabilities (p, r) for a loss rate and mean burst length.

    r = P(bad → good) = 1 / burst_mean (mean bad sojourn 1 / r),
    p = P(good → bad) = loss_rate · r / (1 − loss_rate) (stationary loss p / (p + r)).
    Exact packet statistics when the bad state loses everything and the good state nothing.
    """
    rate = check_real("ge_parameters", "loss_rate", loss_rate, 0.0, 1.0, high_open=True)
    burst = check_real("ge_parameters", "burst_mean", burst_mean, 1.0, math.inf, high_open=True)
    r = 1.0 / burst
    p = rate * r / (1.0 - rate)
    if p > 1.0:
        raise ConfigError(
            f"loss_rate={rate:g} with burst_mean={burst:g} needs P(good→bad) = {p:.3g} > 1: "
            f"with bursts of mean {burst:g} the loss rate can be at most "
            f"{burst / (burst + 1.0):.4g}. Lower loss_rate or raise burst_mean."
        )
    return p, r


def netem_gemodel(p: float, r: float, loss_good: float = 0.0, loss_bad: float = 1.0) -> str:
    """The Linux netem option for the same chain: ``loss gemodel p% r% (1-h)% (1-k)%``.

    netem's 1−h is the loss probability in the bad state, 1−k the one in the good state.
    """
    return (f"loss gemodel {100.0 * p:.6g}% {100.0 * r:.6g}% "
            f"{100.0 * loss_bad:.6g}% {100.0 * loss_good:.6g}%")


def bernoulli_loss(n: int, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Independent losses: bool (n,), True = lost, each with probability ``rate``."""
    rate = check_real("bernoulli_loss", "rate", rate, 0.0, 1.0)
    return rng.random(check_count(n)) < rate


def _ge_bad_states(n: int, p: float, r: float, rng: np.random.Generator) -> np.ndarray:
    """Bad-state indicator of the Gilbert–Elliott chain for n packets, started stationary.

    Vectorised by drawing whole sojourns: a good run lasts Geometric(p) packets, a bad run
    Geometric(r) (P(L = l) = (1 − q)^(l−1) q, l ≥ 1), alternating.
    """
    if n == 0 or p == 0.0:
        return np.zeros(n, dtype=np.bool_)  # never leaves (or never enters) the bad state
    if r == 0.0:
        return np.ones(n, dtype=np.bool_)  # absorbing bad state: stationary share 1
    start_bad = bool(rng.random() < p / (p + r))
    mean_cycle = 1.0 / p + 1.0 / r
    runs: list[np.ndarray] = []
    total = 0
    while total < n:
        m = int((n - total) / mean_cycle) + 16
        good = rng.geometric(p, m)
        bad = rng.geometric(r, m)
        pair = np.empty(2 * m, dtype=np.int64)
        pair[0::2], pair[1::2] = (bad, good) if start_bad else (good, bad)
        runs.append(pair)
        total += int(pair.sum())
    lengths = np.concatenate(runs)
    states = np.zeros(lengths.size, dtype=np.bool_)
    states[0 if start_bad else 1::2] = True
    return np.repeat(states, lengths)[:n]


def gilbert_elliott_loss(n: int, p: float, r: float, loss_good: float, loss_bad: float,
                         rng: np.random.Generator) -> np.ndarray:
    """Gilbert–Elliott losses: bool (n,), True = lost.

    p = P(good → bad), r = P(bad → good) per packet; a packet in the good (bad) state is lost
    with probability ``loss_good`` (``loss_bad``). The chain starts in its stationary
    distribution, so the statistics hold from the first packet.
    """
    f = "gilbert_elliott_loss"
    p = check_real(f, "p", p, 0.0, 1.0)
    r = check_real(f, "r", r, 0.0, 1.0)
    loss_good = check_real(f, "loss_good", loss_good, 0.0, 1.0)
    loss_bad = check_real(f, "loss_bad", loss_bad, 0.0, 1.0)
    n = check_count(n)
    bad = _ge_bad_states(n, p, r, rng)
    u = rng.random(n)
    return u < np.where(bad, loss_bad, loss_good)


def burst_lengths(lost: np.ndarray) -> np.ndarray:
    """Lengths (int64) of the runs of consecutive True values in a bool array, in order."""
    mask = np.asarray(lost)
    if mask.ndim != 1 or mask.dtype != np.bool_:
        raise DataError(f"lost must be a 1-D bool array; got dtype {mask.dtype}, shape {mask.shape}.")
    padded = np.concatenate(([0], mask.view(np.int8), [0]))
    edges = np.diff(padded)
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    return (ends - starts).astype(np.int64)
