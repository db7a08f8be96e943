"""Weber perceptual deadband: threshold rule, first/constant samples, ZOH reconstruction, floor."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from numba import njit

from lefo.errors import ConfigError, DataError
from lefo.network import (
    DeadbandConfig,
    DeadbandEncoder,
    apply_deadband,
    deadband_mask,
    deadband_step,
    packet_rate_reduction,
    weber_should_send,
)


def reference_mask(signal: np.ndarray, k: float, floor: float) -> np.ndarray:
    """Plain-Python Weber deadband, written independently of the numba kernel."""
    sent = []
    last = None
    for row in signal.tolist():
        if last is None:
            sent.append(True)
            last = row
            continue
        dist = math.sqrt(sum((a - b) ** 2 for a, b in zip(row, last)))
        norm = math.sqrt(sum(b * b for b in last))
        send = dist > max(k * norm, floor)
        sent.append(send)
        if send:
            last = row
    return np.array(sent, dtype=bool)


def random_walk(seed: int, n: int, d: int, scale: float, offset: float) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return offset + np.cumsum(rng.normal(0.0, scale, size=(n, d)), axis=0)


@settings(max_examples=150, deadline=None, derandomize=True, database=None)
@given(
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(1, 150),
    d=st.integers(1, 4),
    scale=st.floats(1e-3, 10.0),
    offset=st.floats(-5.0, 5.0),
    k=st.floats(0.0, 0.5),
    floor=st.sampled_from([0.0, 0.01, 0.3, 2.0]),
)
def test_never_sends_inside_threshold_on_random_walks(seed, n, d, scale, offset, k, floor):
    x = random_walk(seed, n, d, scale, offset)
    config = DeadbandConfig(k=k, floor=floor)
    sent = deadband_mask(x, config)
    assert sent[0]
    np.testing.assert_array_equal(sent, reference_mask(x, k, floor))
    # the rule itself, checked with numpy's norm along the sequence of last-sent values
    last = x[0]
    for t in range(1, n):
        dist = np.linalg.norm(x[t] - last)
        threshold = max(k * np.linalg.norm(last), floor)
        if sent[t]:
            assert dist > threshold * (1 - 1e-12)
            last = x[t]
        else:
            assert dist <= threshold * (1 + 1e-12)
    held, sent2 = apply_deadband(x, config)
    np.testing.assert_array_equal(sent2, sent)
    # receiver's zero-order hold: exactly the last sent sample at or before t
    last_index = 0
    for t in range(n):
        if sent[t]:
            last_index = t
        np.testing.assert_array_equal(held[t], x[last_index])


def test_weber_boundary_is_strict():
    last = np.array([10.0, 0.0, 0.0])
    # k·|last| = 1.0 exactly; a change of exactly 1.0 stays inside the deadband
    assert not weber_should_send(np.array([11.0, 0.0, 0.0]), last, 0.1, 0.0)
    assert weber_should_send(np.array([11.0 + 1e-9, 0.0, 0.0]), last, 0.1, 0.0)
    # vector rule: a sphere, not a per-axis box (0.8 on two axes is inside per axis, outside the sphere)
    assert weber_should_send(np.array([10.8, 0.8, 0.0]), last, 0.1, 0.0)
    # the floor dominates a small k·|last|
    assert not weber_should_send(np.array([10.5, 0.0, 0.0]), last, 0.01, 0.6)
    assert weber_should_send(np.array([10.7, 0.0, 0.0]), last, 0.01, 0.6)


def test_kernels_callable_from_jitted_code():
    @njit
    def count_sent(signal, k, floor):
        last = signal[0].copy()
        total = 1
        for t in range(1, signal.shape[0]):
            if deadband_step(signal[t], last, k, floor):
                total += 1
        return total

    x = random_walk(3, 500, 3, 0.2, 1.0)
    assert count_sent(x, 0.1, 0.0) == int(reference_mask(x, 0.1, 0.0).sum())

    @njit
    def decide(x, last):
        return weber_should_send(x, last, 0.1, 0.0)

    assert decide(np.array([2.0, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))
    assert not decide(np.array([1.05, 0.0, 0.0]), np.array([1.0, 0.0, 0.0]))


def test_constant_signal_sends_once():
    for value in (0.0, 3.5, -2.0):
        x = np.full((1000, 3), value)
        held, sent = apply_deadband(x, DeadbandConfig(k=0.1))
        assert sent.sum() == 1 and sent[0]
        np.testing.assert_array_equal(held, x)
        assert packet_rate_reduction(sent) == pytest.approx(999 / 1000)


def test_smooth_signal_reduction_is_reported(record_property):
    t = np.arange(10_000) * 1e-3  # s at 1 kHz
    # a smooth 3-D force (N): 1 Hz and 0.3 Hz components around 2 N
    force = np.stack([2.0 + np.sin(2 * np.pi * t), 1.5 * np.cos(2 * np.pi * 0.3 * t),
                      np.full_like(t, 2.0)], axis=1)
    held, sent = apply_deadband(force, DeadbandConfig(k=0.1, floor=0.0))
    reduction = packet_rate_reduction(sent)
    record_property("packet_rate_reduction_k0.1_smooth_force", reduction)
    assert 0.9 < reduction < 1.0
    # the held signal stays inside the threshold of the truth at every tick
    err = np.linalg.norm(held - force, axis=1)
    assert np.all(err <= 0.1 * np.linalg.norm(held, axis=1) + 1e-12)
    # a higher threshold sends fewer packets
    assert packet_rate_reduction(deadband_mask(force, DeadbandConfig(k=0.2))) > reduction


def test_floor_suppresses_noise_around_zero():
    rng = np.random.default_rng(7)
    noise = rng.normal(0.0, 0.01, size=(5000, 3))  # m/s, velocity noise at rest
    without = packet_rate_reduction(deadband_mask(noise, DeadbandConfig(k=0.1, floor=0.0)))
    with_floor = packet_rate_reduction(deadband_mask(noise, DeadbandConfig(k=0.1, floor=0.2)))
    assert without < 0.1  # relative rule alone sends nearly every noisy sample
    assert with_floor == pytest.approx(4999 / 5000)  # 0.2 m/s ≫ any 3-D noise step here


def test_encoder_matches_mask_and_holds_last_sent():
    x = random_walk(11, 400, 3, 0.3, 2.0)
    config = DeadbandConfig(k=0.1, floor=0.05)
    encoder = DeadbandEncoder(config, dim=3)
    assert encoder.last_sent is None
    decisions = []
    last = None
    for row in x:
        send = encoder.step(row)
        decisions.append(send)
        if send:
            last = row
        np.testing.assert_array_equal(encoder.last_sent, last)
    np.testing.assert_array_equal(decisions, deadband_mask(x, config))
    # lists and float32 go through the internal buffer with the same result
    encoder.reset()
    assert encoder.last_sent is None
    again = [encoder.step(list(row)) for row in x.astype(np.float32).astype(np.float64)]
    np.testing.assert_array_equal(again, decisions)
    with pytest.raises(DataError, match="length 3"):
        encoder.step(np.zeros(4))


def test_scalar_signal_uses_scalar_weber_rule():
    x = np.array([1.0, 1.05, 1.11, 1.12, 1.3, 1.3])
    np.testing.assert_array_equal(deadband_mask(x, DeadbandConfig(k=0.1)),
                                  [True, False, True, False, True, False])
    held, _ = apply_deadband(x, DeadbandConfig(k=0.1))
    np.testing.assert_array_equal(held, [1.0, 1.0, 1.11, 1.11, 1.3, 1.3])


def test_empty_signal():
    held, sent = apply_deadband(np.zeros((0, 3)), DeadbandConfig())
    assert held.shape == (0, 3) and sent.shape == (0,)
    with pytest.raises(DataError, match="empty"):
        packet_rate_reduction(sent)


@pytest.mark.parametrize("field, value", [("k", -0.1), ("k", float("nan")), ("floor", -1.0),
                                          ("floor", float("inf")), ("k", "0.1"), ("floor", True)])
def test_bad_config_names_the_field(field, value):
    with pytest.raises(ConfigError, match=f"DeadbandConfig.{field}"):
        DeadbandConfig(**{field: value})


def test_bad_signal_names_the_row():
    x = np.zeros((10, 3))
    x[6, 1] = np.nan
    with pytest.raises(DataError, match="row 6"):
        deadband_mask(x, DeadbandConfig())
    with pytest.raises(DataError, match=r"shape \(n, d\)"):
        deadband_mask(np.zeros((2, 2, 2)), DeadbandConfig())
    with pytest.raises(ConfigError, match="dim"):
        DeadbandEncoder(DeadbandConfig(), dim=0)
