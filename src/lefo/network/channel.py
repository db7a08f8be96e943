"""One direction of a lossy, delayed haptic link at a fixed tick rate (1 kHz by default).

A packet sent at tick i arrives at tick ``i + round((delay + jitter) / dt)`` (jitter ≥ 0,
so never before i + round(delay/dt)) unless the loss process drops it; the receiver keeps
the newest sample (by send index) that has arrived and holds it (zero-order hold).

Loss models (``ChannelConfig.loss``): ``"none"``; ``"bernoulli"`` (independent, rate
``loss_rate``); ``"gilbert_elliott"``, a two-state Markov chain with p = P(good → bad),
r = P(bad → good) and per-state loss probabilities ``loss_good`` / ``loss_bad``. With
loss_bad = 1 and loss_good = 0 (the defaults) the loss rate is p / (p + r) and the mean
burst length 1 / r, so the config gives (loss_rate, burst_mean) and :func:`ge_parameters`
turns them into r = 1 / burst_mean, p = loss_rate·r / (1 − loss_rate). Linux netem's
``loss gemodel p r 1-h 1-k`` is the same chain, with 1−h = ``loss_bad`` and
1−k = ``loss_good`` (:func:`netem_gemodel`). The processes live in
:mod:`lefo.network.loss` and the receiver in :mod:`lefo.network.receiver`; both are
re-exported here.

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

from lefo.errors import ConfigError
from lefo.network._checks import check_count, check_real
from lefo.network.loss import (
    bernoulli_loss,
    burst_lengths,
    ge_parameters,
    gilbert_elliott_loss,
    netem_gemodel,
)
from lefo.network.receiver import arrival_table, receive_zoh, zoh_deliver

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
    "zoh_deliver",
    "burst_lengths",
]

logger = logging.getLogger(__name__)

JITTER_MODELS: tuple[str, ...] = ("uniform", "normal", "pareto")
LOSS_MODELS: tuple[str, ...] = ("none", "bernoulli", "gilbert_elliott")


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
            value = check_real(c, name, getattr(self, name), low, high,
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
            try:
                ge_parameters(self.loss_rate, self.burst_mean)
            except ConfigError as err:
                raise ConfigError(f"{c}.loss_rate / {c}.burst_mean: {err}") from None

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
        n = check_count(n)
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
        n = check_count(n)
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
        n = check_count(n)
        dt_s = check_real("Channel.schedule", "dt_s", dt_s, 0.0, math.inf,
                          low_open=True, high_open=True)
        dt_ms = 1e3 * dt_s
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
        n = check_count(n)
        if self.config.duplicate == 0.0:
            return np.zeros(n, dtype=np.bool_)
        return self._streams()[2].random(n) < self.config.duplicate
