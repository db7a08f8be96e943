"""Physics of the simulated datasets, checked against independent reconstructions.

Each dataset is simulated once per session at its default length (a few ms each once the
loop is compiled).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from lefo.network import DeadbandConfig, apply_deadband, receive_zoh
from lefo.sim import DATASETS, ContactParams, LinkParams, SimResult, simulate_full
from lefo.sim.scenarios import GROUND_Z_M

NAMES = list(DATASETS)
PLANE_ONLY = [n for n in NAMES if DATASETS[n].scene.planes and not DATASETS[n].scene.boxes]
K = ContactParams().stiffness_n_per_m  # 1200 N/m
EPS = ContactParams().epsilon_m
F_MAX = 8.0


@lru_cache(maxsize=None)
def result(name: str, seed: int = 0) -> SimResult:
    return simulate_full(name, seed=seed)


@lru_cache(maxsize=None)
def frictionless(name: str) -> SimResult:
    return simulate_full(name, seed=3, contact=ContactParams(static_friction=0.0, dynamic_friction=0.0))


def goal_from_human(r: SimResult) -> np.ndarray:
    """The robot's goal rebuilt from the human trace: forward packets, channel schedule, ZOH."""
    held, _, _ = receive_zoh(r.trace.human[:, 0:3], r.sent_forward, r.schedules.forward_arrival)
    return held


def test_robot_goal_is_the_device_position_delayed_and_held():
    for name in NAMES:
        r = result(name)
        np.testing.assert_array_equal(goal_from_human(r), r.goal_m, err_msg=name)


@pytest.mark.parametrize("name", ["horizontal_movement_fast", "horizontal_movement_slow"])
def test_free_air_has_no_force_and_hand_follows_intent(name):
    r = result(name)
    assert not r.in_contact.any()
    assert np.all(r.trace.robot[:, 6:9] == 0.0) and np.all(r.trace.human[:, 6:9] == 0.0)
    # no force displayed: the arm's deviation from its intent stays exactly zero
    np.testing.assert_array_equal(r.hand_m, r.intent_m)
    # the robot's proxy is exactly the goal in free air
    np.testing.assert_array_equal(r.trace.robot[:, 0:3], r.goal_m)


@pytest.mark.parametrize("name", PLANE_ONLY)
def test_force_is_exactly_zero_whenever_the_goal_is_above_the_table(name):
    r = result(name)
    goal = goal_from_human(r)
    above = goal[:, 2] >= GROUND_Z_M
    assert above.any()
    assert np.all(r.trace.robot[above, 6:9] == 0.0)
    assert np.all(r.trace.robot[~r.in_contact, 6:9] == 0.0)


@pytest.mark.parametrize("name", ["tap_and_hold_max_stiffness_z_slow", "tapping_max_stiffness_z", "drag_max_stiffness_y"])
def test_frictionless_contact_force_is_stiffness_times_penetration(name):
    r = frictionless(name)
    goal = goal_from_human(r)
    f = r.trace.robot[:, 6:9]
    depth = GROUND_Z_M - goal[:, 2]
    inside = depth > 0
    unclamped = np.linalg.norm(f, axis=1) < F_MAX - 1e-6
    sel = inside & unclamped
    assert sel.sum() > 500
    # F = k · (penetration + ε) along the normal, nothing tangential (no friction)
    np.testing.assert_allclose(f[sel, 2], K * (depth[sel] + EPS), rtol=1e-9, atol=1e-9)
    assert np.all(f[sel, 0:2] == 0.0)
    # and the proxy sits ε above the table, right over the goal
    np.testing.assert_allclose(r.trace.robot[sel, 2], GROUND_Z_M + EPS, atol=1e-12)
    np.testing.assert_array_equal(r.trace.robot[sel, 0:2], goal[sel, 0:2])


@pytest.mark.parametrize("name", PLANE_ONLY)
def test_tangential_force_inside_the_friction_cone(name):
    c = ContactParams()
    r = result(name)
    f = r.trace.robot[:, 6:9]
    tangential = np.hypot(f[:, 0], f[:, 1])
    normal = f[:, 2]
    assert np.all(normal >= 0.0)
    assert np.all(tangential <= c.static_friction * normal + 1e-9)
    slip = r.in_contact & r.slipping
    assert np.all(tangential[slip] <= c.dynamic_friction * normal[slip] + 1e-9)


@pytest.mark.parametrize("name", ["drag_max_stiffness_y", "shearing"])
def test_stick_and_slip_both_occur(name):
    c = ContactParams()
    r = result(name)
    contact = r.constraints == 1
    slip = r.slipping[contact]
    assert 0.1 < slip.mean() < 0.9
    onsets = np.sum(np.diff(slip.astype(np.int8)) == 1)
    assert onsets >= 5, f"only {onsets} stick→slip transitions"
    f = r.trace.robot[:, 6:9]
    ratio = np.hypot(f[:, 0], f[:, 1]) / np.maximum(f[:, 2], 1e-12)
    # sliding drags the proxy along the cone's rim: the ratio reaches μd …
    assert np.quantile(ratio[r.in_contact & r.slipping], 0.75) > 0.95 * c.dynamic_friction
    # … and sticking builds up to near μs before breaking away
    assert ratio[r.in_contact & ~r.slipping].max() > 0.9 * c.static_friction


def test_forces_bounded_and_positions_inside_workspace():
    for name in NAMES:
        tr = result(name).trace
        for side in (tr.human, tr.robot):
            assert np.linalg.norm(side[:, 6:9], axis=1).max() <= F_MAX + 1e-9, name
            assert np.abs(side[:, 0:3]).max() <= 0.05, name


def test_device_positions_are_whole_encoder_counts():
    res = 25.4e-3 / 400
    for name in NAMES:
        r = result(name)
        counts = r.trace.human[:, 0:3] / res
        np.testing.assert_allclose(counts, np.round(counts), atol=1e-6, err_msg=name)
        assert np.abs(r.trace.human[:, 0:3] - r.hand_m).max() <= res / 2 + 1e-12


def test_velocity_is_the_15_ms_backward_difference():
    for name in NAMES:
        tr = result(name).trace
        for side in (tr.human, tr.robot):
            p = side[:, 0:3]
            past = np.vstack([np.repeat(p[:1], 15, axis=0), p[:-15]])
            np.testing.assert_allclose(side[:, 3:6], (p - past) / 0.015, rtol=1e-12, atol=1e-12,
                                       err_msg=name)


def test_human_force_is_the_robot_force_delayed_and_deadband_held():
    link = LinkParams()
    for name in NAMES:
        r = result(name)
        robot_force = r.trace.robot[:, 6:9]
        _, sent = apply_deadband(robot_force, link.force_deadband)
        np.testing.assert_array_equal(sent, r.sent_backward, err_msg=name)
        held, _, age = receive_zoh(robot_force, sent, r.schedules.backward_arrival)
        np.testing.assert_array_equal(held, r.trace.human[:, 6:9], err_msg=name)
        assert age[1:].min() >= 1  # never the robot's force of the same tick (t = 0 holds the initial 0)


def test_forward_deadband_sends_exactly_when_a_trigger_fires():
    link = LinkParams()
    k, floor, cap = link.velocity_deadband.k, link.velocity_deadband.floor, link.position_cap_m
    for name in ("drag_max_stiffness_y", "horizontal_movement_slow"):
        r = result(name)
        p, v = r.trace.human[:, 0:3], r.trace.human[:, 3:6]
        expected = np.zeros(len(p), dtype=bool)
        expected[0] = True
        last_p, last_v = p[0], v[0]
        for t in range(1, len(p)):
            weber = np.linalg.norm(v[t] - last_v) > max(k * np.linalg.norm(last_v), floor)
            if weber or np.linalg.norm(p[t] - last_p) > cap:
                expected[t] = True
                last_p, last_v = p[t], v[t]
        np.testing.assert_array_equal(r.sent_forward, expected, err_msg=name)
        reduction = r.trace.params["stats"]["packet_rate_reduction"]
        assert reduction["forward"] == pytest.approx(1 - expected.mean())
        assert 0.3 < reduction["forward"] < 1.0


def test_packet_rate_reductions_are_reported():
    for name in NAMES:
        r = result(name)
        red = r.trace.params["stats"]["packet_rate_reduction"]
        assert red["backward"] == pytest.approx(1 - r.sent_backward.mean())
        assert 0.5 < red["backward"] <= 1.0 and 0.3 < red["forward"] < 1.0


def test_backward_deadband_threshold_sets_the_rate():
    tight = simulate_full("holding", seed=0, link=LinkParams(force_deadband=DeadbandConfig(0.01, 0.0)))
    loose = result("holding")
    assert tight.sent_backward.sum() > loose.sent_backward.sum()
    for r in (tight, loose):
        f = r.trace.robot[:, 6:9]
        sent = np.flatnonzero(r.sent_backward[1:]) + 1
        # a sample equal to its predecessor is never sent (that one was sent or was inside too)
        assert np.all(np.any(f[sent] != f[sent - 1], axis=1))


@pytest.mark.parametrize("loss", ["bernoulli", "gilbert_elliott"])
def test_lossy_jittery_link_is_still_exactly_reconstructed(loss):
    from lefo.network import ChannelConfig

    channel = ChannelConfig(delay_ms=2.0, jitter_ms=1.5, jitter="pareto", loss=loss, loss_rate=0.2,
                            burst_mean=4.0 if loss == "gilbert_elliott" else 1.0)
    link = LinkParams(forward=channel, backward=channel)
    r = simulate_full("shearing", seed=1, duration=4.0, link=link)
    lost = r.schedules.backward_arrival < 0
    assert 0.1 < lost.mean() < 0.3
    np.testing.assert_array_equal(goal_from_human(r), r.goal_m)
    held, _, _ = receive_zoh(r.trace.robot[:, 6:9], r.sent_backward, r.schedules.backward_arrival)
    np.testing.assert_array_equal(held, r.trace.human[:, 6:9])
    f = r.trace.robot[:, 6:9]
    assert np.all(np.hypot(f[:, 0], f[:, 1]) <= f[:, 2] + 1e-9)  # μs = 1
