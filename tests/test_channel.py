"""Lossy delayed channel: loss statistics against their parameters, delay/jitter, ZOH receiver."""

from __future__ import annotations

import dataclasses
import itertools
import math

import numpy as np
import pytest

from lefo.errors import ConfigError, DataError
from lefo.network import (
    Channel,
    ChannelConfig,
    arrival_table,
    bernoulli_loss,
    burst_lengths,
    ge_parameters,
    gilbert_elliott_loss,
    netem_gemodel,
    receive_zoh,
)

N_STAT = 200_000
Z = 4.0  # tolerance in standard errors: a false failure has probability ≈ 6e-5 per check


def reference_bursts(lost) -> list[int]:
    return [len(list(g)) for key, g in itertools.groupby(lost) if key]


def test_burst_lengths_known_answers():
    np.testing.assert_array_equal(burst_lengths(np.array([0, 1, 1, 0, 1], bool)), [2, 1])
    assert burst_lengths(np.zeros(5, bool)).size == 0
    np.testing.assert_array_equal(burst_lengths(np.ones(7, bool)), [7])
    np.testing.assert_array_equal(burst_lengths(np.array([1, 0, 0, 1, 1, 1], bool)), [1, 3])
    rng = np.random.default_rng(0)
    lost = rng.random(3000) < 0.4
    np.testing.assert_array_equal(burst_lengths(lost), reference_bursts(lost.tolist()))
    with pytest.raises(DataError, match="bool"):
        burst_lengths(np.array([0, 1, 1]))


def test_ge_parameters_closed_form_and_netem():
    p, r = ge_parameters(0.1, 4.0)
    assert r == pytest.approx(0.25) and p == pytest.approx(0.1 * 0.25 / 0.9)
    assert p / (p + r) == pytest.approx(0.1)
    assert netem_gemodel(0.02, 0.25, 0.0, 1.0) == "loss gemodel 2% 25% 100% 0%"
    with pytest.raises(ConfigError, match="loss_rate"):
        ge_parameters(0.9, 1.0)  # needs p = 9 > 1


def ge_loss_rate_se(p: float, r: float, g: float, b: float, n: int) -> float:
    """Standard error of the mean loss of a stationary Gilbert–Elliott chain over n packets.

    L_t = q(S_t) + e_t: Var = E[q(1−q)] + (b−g)²π(1−π), lag-k autocovariance
    (b−g)²π(1−π)λᵏ with λ = 1 − p − r, so n·Var(mean) ≈ E[q(1−q)] + (b−g)²π(1−π)(1+λ)/(1−λ).
    """
    pi = p / (p + r)
    lam = 1.0 - p - r
    eq = (1 - pi) * g * (1 - g) + pi * b * (1 - b)
    return math.sqrt((eq + (b - g) ** 2 * pi * (1 - pi) * (1 + lam) / (1 - lam)) / n)


@pytest.mark.parametrize("loss_rate, burst_mean", [(0.1, 5.0), (0.01, 2.0), (0.3, 10.0), (0.05, 1.0)])
def test_gilbert_elliott_rate_and_burst_match_parameters(loss_rate, burst_mean):
    config = ChannelConfig(loss="gilbert_elliott", loss_rate=loss_rate, burst_mean=burst_mean, seed=5)
    lost = Channel(config).loss_mask(N_STAT)
    p, r = config.ge_pr
    rate_se = ge_loss_rate_se(p, r, 0.0, 1.0, N_STAT)
    assert abs(lost.mean() - loss_rate) < Z * rate_se
    bursts = burst_lengths(lost)
    # bad sojourns are Geometric(r): mean 1/r, variance (1 − r)/r²
    burst_se = math.sqrt((1 - r) / r**2 / bursts.size)
    assert abs(bursts.mean() - burst_mean) < Z * burst_se + 1e-12
    # the chain's transition frequencies are p and r (good→bad counted from good packets)
    prev, nxt = lost[:-1], lost[1:]
    n_good = np.count_nonzero(~prev)
    p_hat = np.count_nonzero(~prev & nxt) / n_good
    assert abs(p_hat - p) < Z * math.sqrt(p * (1 - p) / n_good)


def test_gilbert_elliott_with_per_state_loss():
    p, r, g, b = 0.02, 0.1, 0.01, 0.6
    lost = gilbert_elliott_loss(N_STAT, p, r, g, b, np.random.default_rng(9))
    pi = p / (p + r)
    expected = (1 - pi) * g + pi * b
    assert abs(lost.mean() - expected) < Z * ge_loss_rate_se(p, r, g, b, N_STAT)
    config = ChannelConfig(loss="gilbert_elliott", loss_rate=pi, burst_mean=1 / r,
                           loss_good=g, loss_bad=b)
    assert config.expected_loss_rate == pytest.approx(expected)


def test_gilbert_elliott_starts_in_stationary_state():
    # the first packet of independent runs is lost with probability p/(p+r)
    p, r, runs = 0.05, 0.2, 4000
    first = [gilbert_elliott_loss(1, p, r, 0.0, 1.0, np.random.default_rng(s))[0] for s in range(runs)]
    pi = p / (p + r)
    assert abs(np.mean(first) - pi) < Z * math.sqrt(pi * (1 - pi) / runs)


def test_gilbert_elliott_degenerate_chains():
    rng = np.random.default_rng(0)
    assert not gilbert_elliott_loss(1000, 0.0, 0.5, 0.0, 1.0, rng).any()
    assert gilbert_elliott_loss(1000, 0.3, 0.0, 0.0, 1.0, rng).all()
    assert gilbert_elliott_loss(0, 0.3, 0.2, 0.0, 1.0, rng).shape == (0,)


@pytest.mark.parametrize("rate", [0.01, 0.1, 0.5])
def test_bernoulli_rate_and_mean_burst(rate):
    lost = bernoulli_loss(N_STAT, rate, np.random.default_rng(2))
    assert abs(lost.mean() - rate) < Z * math.sqrt(rate * (1 - rate) / N_STAT)
    bursts = burst_lengths(lost)
    # runs are geometric with continuation probability `rate`: mean 1/(1−rate), var rate/(1−rate)²
    se = math.sqrt(rate / (1 - rate) ** 2 / bursts.size)
    assert abs(bursts.mean() - 1 / (1 - rate)) < Z * se


def test_constant_delay_shifts_arrival_exactly():
    n = 1000
    index = np.arange(n)
    np.testing.assert_array_equal(Channel(ChannelConfig()).schedule(n), index)
    np.testing.assert_array_equal(Channel(ChannelConfig(delay_ms=7.0)).schedule(n), index + 7)
    np.testing.assert_array_equal(Channel(ChannelConfig(delay_ms=2.5)).schedule(n), index + 3)
    np.testing.assert_array_equal(Channel(ChannelConfig(delay_ms=3.0)).schedule(n, dt_s=5e-4), index + 6)
    arrival = Channel(ChannelConfig(delay_ms=20.0)).schedule(n)
    assert arrival.dtype == np.int64 and arrival[-1] == n - 1 + 20


@pytest.mark.parametrize("model", ["uniform", "normal", "pareto"])
def test_jitter_is_nonnegative_and_mean_matches(model):
    delay_ms, jitter_ms, dt_s = 5.0, 2.0, 1e-5  # 10 µs ticks make rounding negligible
    channel = Channel(ChannelConfig(delay_ms=delay_ms, jitter_ms=jitter_ms, jitter=model, seed=3))
    n = N_STAT
    extra = channel.jitter_ms_samples(n)
    assert extra.min() >= 0.0
    assert abs(extra.mean() - jitter_ms) < Z * extra.std() / math.sqrt(n)
    arrival = channel.schedule(n, dt_s=dt_s)
    latency_ticks = arrival - np.arange(n)
    assert latency_ticks.min() >= round(delay_ms / (dt_s * 1e3))
    latency_ms = latency_ticks * dt_s * 1e3
    tol = Z * latency_ms.std() / math.sqrt(n) + dt_s * 1e3 / math.sqrt(12 * n) * Z
    assert abs(latency_ms.mean() - (delay_ms + jitter_ms)) < tol
    if model == "uniform":
        assert extra.max() <= 2 * jitter_ms
    # jitter reorders packets: some later packet overtakes an earlier one
    assert np.any(np.diff(arrival) < 0)


def test_schedule_marks_losses_and_is_reproducible():
    config = ChannelConfig(delay_ms=4.0, jitter_ms=1.0, jitter="normal", loss="gilbert_elliott",
                           loss_rate=0.1, burst_mean=3.0, duplicate=0.05, seed=42)
    a1 = Channel(config).schedule(20_000)
    a2 = Channel(config).schedule(20_000)
    np.testing.assert_array_equal(a1, a2)
    np.testing.assert_array_equal(Channel(config).duplicates(20_000), Channel(config).duplicates(20_000))
    np.testing.assert_array_equal(a1 < 0, Channel(config).loss_mask(20_000))
    assert set(np.unique(a1[a1 < 0])) == {-1}
    other = Channel(dataclasses.replace(config, seed=43)).schedule(20_000)
    assert not np.array_equal(a1, other)
    # separate streams: changing the jitter leaves the loss pattern as it was
    calmer = Channel(dataclasses.replace(config, jitter_ms=0.2)).schedule(20_000)
    np.testing.assert_array_equal(calmer < 0, a1 < 0)
    dup = Channel(config).duplicates(N_STAT)
    assert abs(dup.mean() - 0.05) < Z * math.sqrt(0.05 * 0.95 / N_STAT)


def reference_receive(values, sent, arrival):
    n = len(values)
    applied = -1
    held, fresh, age = [], [], []
    for t in range(n):
        new = False
        for i in range(n):
            if sent[i] and arrival[i] == t and i > applied:
                applied, new = i, True
        j = max(applied, 0)
        held.append(values[j])
        fresh.append(new)
        age.append(t - j)
    return np.array(held), np.array(fresh), np.array(age)


@pytest.mark.parametrize("seed", range(12))
def test_receive_zoh_matches_reference_loop(seed):
    rng = np.random.default_rng(seed)
    n = 200
    values = rng.normal(size=(n, 3))
    sent = rng.random(n) < rng.uniform(0.2, 1.0)
    arrival = np.arange(n) + rng.integers(0, 25, n)  # heavy reordering, some land beyond n
    arrival[rng.random(n) < 0.2] = -1
    held, fresh, age = receive_zoh(values, sent, arrival)
    ref_held, ref_fresh, ref_age = reference_receive(values, sent, arrival)
    np.testing.assert_array_equal(held, ref_held)
    np.testing.assert_array_equal(fresh, ref_fresh)
    np.testing.assert_array_equal(age, ref_age)


def test_receive_zoh_closed_forms():
    n, delay = 50, 4
    values = np.arange(n, dtype=float)[:, None] * np.array([1.0, -1.0])
    held, fresh, age = receive_zoh(values, None, np.arange(n))
    np.testing.assert_array_equal(held, values)
    assert fresh.all() and not age.any()
    held, fresh, age = receive_zoh(values, None, np.arange(n) + delay)
    np.testing.assert_array_equal(held[delay:], values[:-delay])
    # before the first arrival: the first value, not fresh, age = t
    np.testing.assert_array_equal(held[:delay], np.repeat(values[:1], delay, axis=0))
    assert not fresh[:delay].any() and fresh[delay:].all()
    np.testing.assert_array_equal(age, np.r_[np.arange(delay), np.full(n - delay, delay)])
    # a stale packet (sent at 1, arriving after packet 2) is ignored
    held, fresh, _ = receive_zoh(np.arange(4.0), None, np.array([0, 3, 2, 3]))
    np.testing.assert_array_equal(held, [0.0, 0.0, 2.0, 3.0])
    np.testing.assert_array_equal(fresh, [True, False, True, True])


def test_receive_zoh_rejects_bad_schedules():
    with pytest.raises(DataError, match=r"arrival\[2\]"):
        receive_zoh(np.zeros((4, 3)), None, np.array([0, 1, 1, 3]))
    with pytest.raises(DataError, match="shape"):
        receive_zoh(np.zeros((4, 3)), None, np.arange(5))
    with pytest.raises(DataError, match="sent"):
        receive_zoh(np.zeros((4, 3)), np.ones(4), np.arange(4))


def test_arrival_table_groups_by_tick():
    arrival = np.array([3, -1, 2, 3, 9, 5, 5])
    starts, packets = arrival_table(arrival, n_ticks=6)
    groups = [packets[starts[t]:starts[t + 1]].tolist() for t in range(6)]
    assert groups == [[], [], [2], [0, 3], [], [5, 6]]


@pytest.mark.parametrize("field, value", [
    ("delay_ms", -1.0), ("jitter_ms", float("nan")), ("jitter", "gauss"), ("loss", "markov"),
    ("loss_rate", 1.5), ("burst_mean", 0.5), ("loss_good", -0.1), ("loss_bad", 2.0),
    ("duplicate", 1.1), ("seed", -1), ("seed", 1.5), ("pareto_shape", 1.0), ("delay_ms", "5"),
])
def test_bad_channel_config_names_the_field(field, value):
    base = {"loss": "bernoulli"} if field.startswith("loss_") and field != "loss" else {}
    with pytest.raises(ConfigError, match=f"ChannelConfig.{field}"):
        ChannelConfig(**{**base, field: value})


def test_inconsistent_channel_configs():
    with pytest.raises(ConfigError, match="loss_rate"):
        ChannelConfig(loss="none", loss_rate=0.1)
    with pytest.raises(ConfigError, match="loss_rate"):
        ChannelConfig(loss="gilbert_elliott", loss_rate=0.9, burst_mean=1.0)
    with pytest.raises(ConfigError, match="loss_rate"):
        ChannelConfig(loss="gilbert_elliott", loss_rate=1.0, burst_mean=5.0)
    with pytest.raises(ConfigError, match="dt_s"):
        Channel(ChannelConfig()).schedule(10, dt_s=0.0)
    with pytest.raises(ConfigError, match="n "):
        Channel(ChannelConfig()).schedule(-3)


def test_tick_by_tick_delivery_equals_receive_zoh():
    from numba import njit

    from lefo.network import zoh_deliver

    @njit
    def run(starts, packets, sent, values):
        n = values.shape[0]
        held = np.empty_like(values)
        fresh = np.zeros(n, dtype=np.bool_)
        applied = -1
        for t in range(n):
            new = zoh_deliver(t, starts, packets, sent, applied)
            fresh[t] = new != applied
            applied = new
            held[t] = values[max(applied, 0)]
        return held, fresh

    config = ChannelConfig(delay_ms=3.0, jitter_ms=4.0, jitter="pareto", loss="gilbert_elliott",
                           loss_rate=0.2, burst_mean=4.0, seed=8)
    n = 5000
    arrival = Channel(config).schedule(n)
    rng = np.random.default_rng(1)
    values = rng.normal(size=(n, 3))
    sent = rng.random(n) < 0.5
    starts, packets = arrival_table(arrival)
    held, fresh = run(starts, packets, sent, values)
    ref_held, ref_fresh, _ = receive_zoh(values, sent, arrival)
    np.testing.assert_array_equal(held, ref_held)
    np.testing.assert_array_equal(fresh, ref_fresh)
