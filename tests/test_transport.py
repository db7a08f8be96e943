"""The loss-resilient transport in the simulator's loop.

The datasets are defined by the loop as it was before the transport existed: with the plain
deadband, no keep-alives and hold, every dataset must come out bit for bit as then (the hashes
below were taken from that loop, commit fdd9ec1, seed 3, 2 s)."""

import hashlib

import numpy as np
import pytest

from lefo.errors import ConfigError
from lefo.network.channel import ChannelConfig
from lefo.network.transport import (ACK, DATA, KEEPALIVE, RESEND, SUPERSEDED, TransportConfig,
                                    phantom_ticks)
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
