"""The loss-resilient transport in the simulator's loop.

The datasets are defined by the loop as it was before the transport existed: with the plain
deadband, no keep-alives and hold, every dataset must come out bit for bit as then (the hashes
below were taken from that loop, commit fdd9ec1, seed 3, 2 s)."""

import hashlib

import numpy as np
import pytest

from lefo.errors import ConfigError
from lefo.network.channel import ChannelConfig
from lefo.network.channel import Channel
from lefo.network.transport import (ACK, CURRENT, DATA, KEEPALIVE, RESEND, SLACK_TAIL, STALE, SUPERSEDED,
                                    TransportConfig, phantom_ticks, slack_ticks)
from lefo.sim import LinkParams, simulate_full

BEFORE = [
    ("drag_max_stiffness_y", "534f5260bd68f84e"),
    ("horizontal_movement_fast", "7deea624a278e4b6"),
    ("horizontal_movement_slow", "7875a37be3531c41"),
    ("tap_and_hold_max_stiffness_z_fast", "fa42ac12fd1f64a7"),
    ("tap_and_hold_max_stiffness_z_slow", "491aaabde2aca327"),
    ("tapping_max_stiffness_yz", "8086b105ca0f9e7b"),
    ("tapping_max_stiffness_z", "cab017d71807c317"),
    ("holding", "13a4e41ef70a9506"),
    ("shearing", "1bf97a0fbb73cd3a"),
]


@pytest.mark.parametrize("name,digest", BEFORE)
def test_plain_hold_reproduces_the_datasets_bit_for_bit(name, digest):
    trace = simulate_full(name, seed=3, duration=2.0).trace
    assert hashlib.sha256(trace.human.tobytes() + trace.robot.tobytes()).hexdigest()[:16] == digest


def _lossy(rate=0.1, burst=20.0):
    ch = ChannelConfig(delay_ms=1.0, jitter_ms=0.5, loss="gilbert_elliott", loss_rate=rate, burst_mean=burst)
    return LinkParams(forward=ch, backward=ch)


def test_plain_receiver_cannot_tell_loss_and_keepalives_reveal_it():
    plain = simulate_full("tapping_max_stiffness_z", seed=1, duration=4.0, link=_lossy())
    assert plain.state_backward.max() == 0 and plain.kind_backward.max() <= DATA
    ka = simulate_full("tapping_max_stiffness_z", seed=1, duration=4.0, link=_lossy(),
                       transport=TransportConfig(scheme="plain", keepalive_ms=5))
    assert (ka.kind_backward == KEEPALIVE).any()
    # superseded exactly where an update newer than the held one was announced: the held index
    # then lags the newest data slot sent before it
    sup = ka.state_backward == SUPERSEDED
    assert sup.any()
    data_slots = np.flatnonzero(np.isin(ka.kind_backward, (DATA, RESEND)))
    t = np.flatnonzero(sup)
    newest_sent = data_slots[np.searchsorted(data_slots, t, side="right") - 1]
    assert (newest_sent > ka.held_backward[t]).all()


@pytest.mark.parametrize("scheme", ["refresh", "model", "ack"])
def test_resilient_senders_resend_and_are_silent_without_loss_where_they_should(scheme):
    cfg = TransportConfig(scheme=scheme, keepalive_ms=10)
    lossy = simulate_full("tapping_max_stiffness_z", seed=2, duration=4.0, link=_lossy(), transport=cfg)
    assert (lossy.kind_backward == RESEND).any()
    clean = simulate_full("tapping_max_stiffness_z", seed=2, duration=4.0, transport=cfg)
    if scheme == "ack":
        assert (clean.kind_forward == ACK).any()
        # nothing lost: a re-send only where the acknowledgement took longer than the timeout
        # (a 2 ms ack delay plus 1-2 ms each way can exceed 5 ms); with 7 ms, none
        for direction in ("forward", "backward"):
            kinds = getattr(clean, f"kind_{direction}")
            assert (kinds == RESEND).sum() < 0.05 * (kinds == DATA).sum()
        patient = simulate_full("tapping_max_stiffness_z", seed=2, duration=4.0,
                                transport=TransportConfig(scheme="ack", keepalive_ms=10, ack_timeout_ms=7))
        assert not (patient.kind_backward == RESEND).any() and not (patient.kind_forward == RESEND).any()


def test_refresh_bounds_the_silence():
    cfg = TransportConfig(scheme="refresh", refresh_ms=7)
    r = simulate_full("holding", seed=0, duration=1.0, transport=cfg)
    slots = np.flatnonzero(r.sent_backward)
    assert np.diff(slots).max() <= 7


def test_phantom_counts_the_ticks_the_channel_was_up():
    wrong = np.array([0, 1, 1, 1, 1, 0, 1, 1, 0, 1], bool)
    up = np.array([1, 0, 0, 1, 1, 0, 0, 0, 1, 1], bool)
    assert phantom_ticks(wrong, up).tolist() == [2, 0, 1]
    assert phantom_ticks(np.zeros(3, bool), up[:3]).size == 0


def test_transport_config_is_checked_and_parsed():
    assert TransportConfig.parse("ack:ack_timeout_ms=7,keepalive_ms=3") == TransportConfig(
        scheme="ack", ack_timeout_ms=7, keepalive_ms=3)
    with pytest.raises(ConfigError, match="scheme"):
        TransportConfig(scheme="tcp")
    with pytest.raises(ConfigError, match="keys"):
        TransportConfig.parse("ack:timeout=3")
    with pytest.raises(ConfigError, match="refresh_ms"):
        TransportConfig(scheme="refresh", refresh_ms=0)


@pytest.mark.parametrize("jitter", ["uniform", "normal", "pareto"])
def test_slack_is_the_channels_largest_delay(jitter):
    """slack + 1 = the largest arrival offset (ticks) of the channel: exact for the bounded uniform
    jitter, the 1 − SLACK_TAIL quantile for the unbounded ones."""
    cfg = ChannelConfig(delay_ms=1.0, jitter_ms=0.5, jitter=jitter, seed=7)
    slot = np.arange(200_000)
    offset = Channel(cfg).schedule(slot.size) - slot
    slack = slack_ticks(cfg.delay_ms, cfg.jitter_ms, cfg.jitter, cfg.pareto_shape)
    late = np.mean(offset > slack + 1)
    if jitter == "uniform":
        assert offset.max() == slack + 1 and late == 0.0
    else:
        assert 0.0 < late < 3 * SLACK_TAIL and np.mean(offset > slack) > SLACK_TAIL


def test_keepalive_receiver_is_never_stale_without_loss_and_soon_stale_in_a_burst():
    link = LinkParams(forward=ChannelConfig(delay_ms=1.0, jitter_ms=0.5), backward=ChannelConfig(delay_ms=1.0, jitter_ms=0.5))
    cfg = TransportConfig(scheme="ack", keepalive_ms=1)
    clean = simulate_full("tapping_max_stiffness_z", seed=1, duration=4.0, link=link, transport=cfg)
    assert (clean.state_backward == CURRENT).all() and (clean.state_forward == CURRENT).all()
    lossy = simulate_full("tapping_max_stiffness_z", seed=1, duration=4.0, link=_lossy(), transport=cfg)
    # an independent replay of the rule: with s(t) the newest slot heard by tick t, the receiver is
    # stale exactly where t − s(t) > K + slack (and no lost update was announced)
    arrival, kinds = lossy.schedules.backward_arrival, lossy.kind_backward
    n = arrival.size
    heard = np.full(n, -1)
    for j in np.flatnonzero((arrival >= 0) & (arrival < n) & (kinds != 0)):
        heard[arrival[j]] = max(heard[arrival[j]], j)
    heard = np.maximum.accumulate(heard)
    t = np.arange(n)
    slack = slack_ticks(1.0, 0.5, "uniform")
    expect = (heard >= 0) & (t - heard > 1 + slack) & (lossy.state_backward != SUPERSEDED)
    stale = lossy.state_backward == STALE
    assert stale.any() and np.array_equal(stale, expect)
