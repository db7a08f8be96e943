"""One direction of a lossy, delayed haptic link at a fixed tick rate (1 kHz by default).

A packet sent at tick i arrives at tick ``i + round((delay + jitter) / dt)`` (jitter ≥ 0,
so never before i + round(delay/dt)) unless the loss process drops it; the receiver keeps
the newest sample (by send index) that has arrived and holds it (zero-order hold).

Loss models (``ChannelConfig.loss``):

* ``"none"``: nothing is lost.
* ``"bernoulli"``: each packet independently with probability ``loss_rate``; the loss runs
  are geometric with mean length 1 / (1 − loss_rate).
* ``"gilbert_elliott"``: a two-state Markov chain evaluated once per packet, with
  p = P(good → bad), r = P(bad → good), per-state loss probabilities ``loss_good`` and
  ``loss_bad``. The bad state's stationary share is p / (p + r) and its mean sojourn 1 / r;
  with loss_bad = 1 and loss_good = 0 (the defaults) these are exactly the packet loss rate
  and the mean burst length, so the config is given as (loss_rate, burst_mean) and
  :func:`ge_parameters` turns them into r = 1 / burst_mean, p = loss_rate·r / (1 − loss_rate).
  Linux netem's ``loss gemodel p r 1-h 1-k`` is the same model: its 1−h is the loss
  probability in the bad state (our ``loss_bad``) and 1−k the one in the good state
  (``loss_good``); see :func:`netem_gemodel`.

Jitter (``ChannelConfig.jitter``): a non-negative extra delay whose *mean* is
``jitter_ms`` for every distribution, so that the three are comparable:
``"uniform"`` U(0, 2·J); ``"normal"`` half-normal |N(0, σ²)| with σ = J·√(π/2);
``"pareto"`` Lomax (Pareto II, minimum 0) with shape α = ``pareto_shape`` and scale
J·(α − 1) (heavy-tailed; finite variance for α > 2).

Everything random is drawn from ``numpy.random.Generator`` streams spawned from
``ChannelConfig.seed`` (one stream each for loss, jitter and duplication, so changing one
does not change the others): the same config gives the same schedule, bit for bit.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np

from lefo.errors import ConfigError, DataError

__all__ = [
    "JITTER_MODELS",
    "LOSS_MODELS",
    "ChannelConfig",
    "Channel",
    "ge_parameters",
    "netem_gemodel",
    "bernoulli_loss",
    "gilbert_elliott_loss",
    "receive_zoh",
    "arrival_table",
    "burst_lengths",
]

logger = logging.getLogger(__name__)

JITTER_MODELS: tuple[str, ...] = ("uniform", "normal", "pareto")
LOSS_MODELS: tuple[str, ...] = ("none", "bernoulli", "gilbert_elliott")


def _real(cls: str, name: str, value: object, low: float, high: float, *,
          low_open: bool = False, high_open: bool = False) -> float:
    """Check ``value`` is a finite real in the interval and return it as float."""
    lo_b, hi_b = ("(" if low_open else "["), (")" if high_open else "]")
    interval = f"{lo_b}{low:g}, {high:g}{hi_b}"
    ok_type = not isinstance(value, bool) and isinstance(value, (int, float, np.integer, np.floating))
    v = float(value) if ok_type else math.nan
    ok = (ok_type and math.isfinite(v)
          and (v > low if low_open else v >= low) and (v < high if high_open else v <= high))
    if not ok:
        raise ConfigError(f"{cls}.{name} must be a real number in {interval}; got {value!r}.")
    return v


def ge_parameters(loss_rate: float, burst_mean: float) -> tuple[float, float]:
    """Gilbert–Elliott transition probabilities (p, r) for a loss rate and mean burst length.

    r = P(bad → good) = 1 / burst_mean (mean bad sojourn 1 / r),
    p = P(good → bad) = loss_rate · r / (1 − loss_rate) (stationary loss p / (p + r)).
    Exact packet statistics when the bad state loses everything and the good state nothing.
    """
    rate = _real("ge_parameters", "loss_rate", loss_rate, 0.0, 1.0, high_open=True)
    burst = _real("ge_parameters", "burst_mean", burst_mean, 1.0, math.inf, high_open=True)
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


@dataclass(frozen=True)
class ChannelConfig:
    """Impairments of one direction of the link.

    delay_ms: constant one-way delay (ms).
    jitter_ms: mean of the extra non-negative delay (ms); 0 disables jitter.
    jitter: its distribution, one of ``JITTER_MODELS``.
    loss: the loss model, one of ``LOSS_MODELS``.
    loss_rate: Bernoulli loss probability, or the Gilbert–Elliott bad-state share.
    burst_mean: Gilbert–Elliott mean bad-state sojourn in packets (≥ 1).
    loss_good, loss_bad: Gilbert–Elliott per-state loss probabilities.
    duplicate: probability that a delivered packet is delivered twice (same tick).
    seed: seed of every random stream of this direction (a non-negative int).
    pareto_shape: shape α > 1 of the Pareto (Lomax) jitter.
    """

    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    jitter: str = "uniform"
    loss: str = "none"
    loss_rate: float = 0.0
    burst_mean: float = 1.0
    loss_good: float = 0.0
    loss_bad: float = 1.0
    duplicate: float = 0.0
    seed: int = 0
    pareto_shape: float = 3.0

    def __post_init__(self) -> None:
        c = "ChannelConfig"
        for name, low, high, low_open, high_open in (
            ("delay_ms", 0.0, math.inf, False, True),
            ("jitter_ms", 0.0, math.inf, False, True),
            ("loss_rate", 0.0, 1.0, False, False),
            ("burst_mean", 1.0, math.inf, False, True),
            ("loss_good", 0.0, 1.0, False, False),
            ("loss_bad", 0.0, 1.0, False, False),
            ("duplicate", 0.0, 1.0, False, False),
            ("pareto_shape", 1.0, math.inf, True, True),
        ):
            value = _real(c, name, getattr(self, name), low, high,
                          low_open=low_open, high_open=high_open)
            object.__setattr__(self, name, value)
        for name, allowed in (("jitter", JITTER_MODELS), ("loss", LOSS_MODELS)):
            value = getattr(self, name)
            if not isinstance(value, str) or value not in allowed:
                raise ConfigError(f"{c}.{name} must be one of {', '.join(allowed)}; got {value!r}.")
        seed = self.seed
        if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
            raise ConfigError(f"{c}.seed must be a non-negative integer; got {seed!r}.")
        object.__setattr__(self, "seed", int(seed))
        if self.loss == "none" and self.loss_rate > 0.0:
            raise ConfigError(
                f"{c}.loss_rate={self.loss_rate:g} has no effect with loss='none'; "
                "set loss='bernoulli' or 'gilbert_elliott', or loss_rate=0."
            )
        if self.loss == "gilbert_elliott":
            if self.loss_rate >= 1.0:
                raise ConfigError(
                    f"{c}.loss_rate must be in [0, 1) for loss='gilbert_elliott' (the chain must "
                    f"leave the bad state); got {self.loss_rate!r}."
                )
            ge_parameters(self.loss_rate, self.burst_mean)

    @property
    def ge_pr(self) -> tuple[float, float]:
        """Gilbert–Elliott (p, r) of this config (see :func:`ge_parameters`)."""
        return ge_parameters(self.loss_rate, self.burst_mean)

    @property
    def expected_loss_rate(self) -> float:
        """Long-run fraction of packets lost by this config's loss model."""
        if self.loss == "none":
            return 0.0
        if self.loss == "bernoulli":
            return self.loss_rate
        # stationary: (1 − π_b)·loss_good + π_b·loss_bad, π_b = p / (p + r) = loss_rate
        return (1.0 - self.loss_rate) * self.loss_good + self.loss_rate * self.loss_bad


def bernoulli_loss(n: int, rate: float, rng: np.random.Generator) -> np.ndarray:
    """Independent losses: bool (n,), True = lost, each with probability ``rate``."""
    rate = _real("bernoulli_loss", "rate", rate, 0.0, 1.0)
    return rng.random(_count(n)) < rate


def _count(n: object) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
        raise ConfigError(f"n (number of packets) must be a non-negative integer; got {n!r}.")
    return int(n)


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
    p = _real(f, "p", p, 0.0, 1.0)
    r = _real(f, "r", r, 0.0, 1.0)
    loss_good = _real(f, "loss_good", loss_good, 0.0, 1.0)
    loss_bad = _real(f, "loss_bad", loss_bad, 0.0, 1.0)
    n = _count(n)
    bad = _ge_bad_states(n, p, r, rng)
    u = rng.random(n)
    return u < np.where(bad, loss_bad, loss_good)


class Channel:
    """Delivery schedule of one link direction, drawn from a :class:`ChannelConfig`.

    Every method is a pure function of (config, arguments): calling ``schedule`` twice
    gives the same arrays.
    """

    def __init__(self, config: ChannelConfig) -> None:
        if not isinstance(config, ChannelConfig):
            raise ConfigError(f"config must be a ChannelConfig; got {type(config).__name__}.")
        self.config = config

    def _streams(self) -> tuple[np.random.Generator, np.random.Generator, np.random.Generator]:
        loss_ss, jitter_ss, dup_ss = np.random.SeedSequence(self.config.seed).spawn(3)
        return (np.random.default_rng(loss_ss), np.random.default_rng(jitter_ss),
                np.random.default_rng(dup_ss))

    def loss_mask(self, n: int) -> np.ndarray:
        """bool (n,): True where the packet sent at tick i is lost."""
        n = _count(n)
        cfg = self.config
        rng = self._streams()[0]
        if cfg.loss == "bernoulli":
            return bernoulli_loss(n, cfg.loss_rate, rng)
        if cfg.loss == "gilbert_elliott":
            p, r = cfg.ge_pr
            return gilbert_elliott_loss(n, p, r, cfg.loss_good, cfg.loss_bad, rng)
        return np.zeros(n, dtype=np.bool_)

    def jitter_ms_samples(self, n: int) -> np.ndarray:
        """float64 (n,): the extra delay (ms, ≥ 0) of each packet; mean ``jitter_ms``."""
        n = _count(n)
        cfg = self.config
        if cfg.jitter_ms == 0.0:
            return np.zeros(n)
        rng = self._streams()[1]
        mean = cfg.jitter_ms
        if cfg.jitter == "uniform":
            return rng.uniform(0.0, 2.0 * mean, n)
        if cfg.jitter == "normal":
            # half-normal: E|N(0, σ²)| = σ √(2/π)
            return np.abs(rng.normal(0.0, mean * math.sqrt(math.pi / 2.0), n))
        # Lomax(α, scale λ): mean λ / (α − 1)
        return rng.pareto(cfg.pareto_shape, n) * (mean * (cfg.pareto_shape - 1.0))

    def schedule(self, n: int, dt_s: float = 1e-3) -> np.ndarray:
        """int64 (n,): the tick at which the packet sent at tick i arrives, or −1 if lost.

        arrival[i] = i + round((delay_ms + jitter_i) / dt_ms), rounding half up; it may lie
        beyond n − 1 (a packet still in flight at the end).
        """
        n = _count(n)
        dt_ms = 1e3 * _real("Channel.schedule", "dt_s", dt_s, 0.0, math.inf,
                            low_open=True, high_open=True)
        lost = self.loss_mask(n)
        total_ms = self.config.delay_ms + self.jitter_ms_samples(n)
        arrival = np.arange(n, dtype=np.int64) + np.floor(total_ms / dt_ms + 0.5).astype(np.int64)
        arrival[lost] = -1
        logger.debug("channel schedule n=%d lost=%d", n, int(lost.sum()))
        return arrival

    def duplicates(self, n: int) -> np.ndarray:
        """bool (n,): True where packet i, if delivered, is delivered a second time (same tick).

        A duplicate never changes what :func:`receive_zoh` holds (it is stale on arrival);
        it costs bandwidth and exercises a receiver's duplicate handling.
        """
        n = _count(n)
        if self.config.duplicate == 0.0:
            return np.zeros(n, dtype=np.bool_)
        return self._streams()[2].random(n) < self.config.duplicate


def _check_schedule(n: int, sent: np.ndarray | None, arrival: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(arrival)
    if arr.shape != (n,) or not np.issubdtype(arr.dtype, np.integer):
        raise DataError(
            f"arrival must be an integer array of shape ({n},) (one tick per sent sample, −1 = "
            f"lost); got dtype {arr.dtype} and shape {arr.shape}."
        )
    arr = arr.astype(np.int64, copy=False)
    if sent is None:
        mask = np.ones(n, dtype=np.bool_)
    else:
        mask = np.asarray(sent)
        if mask.shape != (n,) or mask.dtype != np.bool_:
            raise DataError(
                f"sent must be a bool array of shape ({n},); got dtype {mask.dtype} and "
                f"shape {mask.shape}."
            )
    index = np.arange(n, dtype=np.int64)
    bad = (arr != -1) & (arr < index)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DataError(
            f"arrival[{i}] = {int(arr[i])} is before its send tick {i}: arrivals must be −1 "
            "(lost) or ≥ the send index (use Channel.schedule)."
        )
    return mask, arr


def receive_zoh(values: np.ndarray, sent: np.ndarray | None,
                arrival: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the receiver holds at each tick, with zero-order hold.

    values: (n, d) (or (n,)) the sender's sample at each tick; sent: bool (n,) whether tick
    i's sample was put on the wire (None = every tick); arrival: int (n,) from
    :meth:`Channel.schedule`.

    At tick t the receiver holds the sample with the largest send index among those sent
    and arrived by t (0 ≤ arrival ≤ t). A packet older than one already applied is stale and
    ignored, which is how reordering by jitter is handled. Before the first arrival the
    receiver holds ``values[0]`` (as if initialised with the sender's first state).

    Returns ``(held, fresh, age)``: held like ``values``; fresh bool (n,) True where a newer
    sample was applied at t; age int64 (n,) = t − send index of the held sample (ticks),
    which is t before the first arrival.
    """
    vals = np.asarray(values)
    if vals.ndim not in (1, 2):
        raise DataError(f"values must have shape (n, d) or (n,); got {vals.shape}.")
    n = vals.shape[0]
    mask, arr = _check_schedule(n, sent, arrival)
    index = np.arange(n, dtype=np.int64)
    ok = mask & (arr >= 0) & (arr < n)
    # newest[t] = largest send index arriving exactly at tick t (−1 if none)
    newest = np.full(n, -1, dtype=np.int64)
    np.maximum.at(newest, arr[ok], index[ok])
    # applied[t] = max over ticks ≤ t: newest sample arrived by t
    applied = np.maximum.accumulate(newest) if n else newest
    fresh = np.empty(n, dtype=np.bool_)
    if n:
        fresh[0] = applied[0] >= 0
        fresh[1:] = applied[1:] > applied[:-1]
    held_index = np.maximum(applied, 0)
    held = vals[held_index]
    age = index - held_index
    return held, fresh, age


def arrival_table(arrival: np.ndarray, n_ticks: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Arrivals grouped by tick, for tick-by-tick receivers (a jitted loop, a UDP runtime).

    Returns ``(starts, packets)``: the send indices arriving at tick t are
    ``packets[starts[t]:starts[t + 1]]`` in increasing order; ``starts`` has n_ticks + 1
    entries (n_ticks defaults to len(arrival)); lost packets and arrivals at or beyond
    n_ticks are left out.
    """
    arr = np.asarray(arrival)
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
        raise DataError(f"arrival must be a 1-D integer array; got dtype {arr.dtype}, shape {arr.shape}.")
    arr = arr.astype(np.int64, copy=False)
    ticks = arr.size if n_ticks is None else _count(n_ticks)
    keep = np.flatnonzero((arr >= 0) & (arr < ticks))
    # stable sort by arrival tick keeps send order within a tick
    packets = keep[np.argsort(arr[keep], kind="stable")].astype(np.int64)
    counts = np.bincount(arr[keep], minlength=ticks)
    starts = np.zeros(ticks + 1, dtype=np.int64)
    np.cumsum(counts, out=starts[1:])
    return starts, packets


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
