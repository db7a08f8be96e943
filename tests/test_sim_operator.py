"""Operator and device models: minimum-jerk closed forms, tremor, impedance, workspace, velocity."""

from __future__ import annotations

import numpy as np
import pytest

from lefo.errors import ConfigError
from lefo.network import DeadbandConfig
from lefo.sim import ContactParams, LinkParams, OperatorParams, Scenario
from lefo.sim.device import FalconParams, backward_difference_velocity
from lefo.sim.operator import MotionPlan, minimum_jerk, press_depth_m, tremor
from lefo.sim.runner import run
from lefo.sim.scenarios import _GROUND, GROUND_Z_M

DT = 1e-3


def test_minimum_jerk_closed_form():
    x0, xf, d = np.array([0.0, 1.0, -2.0]), np.array([0.03, 1.0, -1.0]), 0.4
    t = np.linspace(0.0, d, 4001)
    p, v, a = minimum_jerk(x0, xf, d, t)
    np.testing.assert_allclose(p[0], x0)
    np.testing.assert_allclose(p[-1], xf)
    np.testing.assert_allclose(v[[0, -1]], 0.0, atol=1e-15)
    np.testing.assert_allclose(a[[0, -1]], 0.0, atol=1e-12)
    np.testing.assert_allclose(p[2000], (x0 + xf) / 2)  # symmetric about the midpoint
    # peak speed 1.875·A/D at the midpoint
    np.testing.assert_allclose(np.abs(v).max(axis=0), 1.875 * np.abs(xf - x0) / d, rtol=1e-9)
    # v and a are the derivatives of p
    np.testing.assert_allclose(np.gradient(p, t, axis=0)[5:-5], v[5:-5], atol=1e-5)  # O(h²) error
    np.testing.assert_allclose(np.gradient(v, t, axis=0)[5:-5], a[5:-5], atol=1e-3)


def test_motion_plan_is_continuous_and_holds_at_the_end():
    plan = MotionPlan((0.0, 0.0, 0.0), grip=0.0).move((0.02, 0.0, 0.0), 0.3, 1.0).hold(0.1).move((0.02, -0.01, 0.0), 0.2)
    assert plan.duration_s == pytest.approx(0.6)
    pos, vel, acc, grip = plan.render(800, DT)
    assert np.abs(np.diff(pos, axis=0)).max() < 0.2e-3  # no jumps between segments
    np.testing.assert_allclose(pos[300:400], [[0.02, 0.0, 0.0]] * 100, atol=1e-12)
    np.testing.assert_allclose(pos[650:], [[0.02, -0.01, 0.0]] * 150)
    assert grip[0] == 0.0 and grip[300:].min() == pytest.approx(1.0)
    with pytest.raises(ConfigError):
        plan.move((0.0, 0.0, 0.0), 0.0)
    with pytest.raises(ConfigError):
        plan.move((0.0, 0.0, 0.0), 0.1, grip=2.0)


def test_tremor_band_and_amplitude():
    op = OperatorParams()
    shake, vel, info = tremor(np.random.default_rng(5), 20000, DT, op)
    rms = np.sqrt(np.mean(shake**2, axis=0))
    np.testing.assert_allclose(rms[1:], info["rms_lateral_m"], rtol=1e-9)
    np.testing.assert_allclose(rms[0], op.tremor_stylus_ratio * info["rms_lateral_m"], rtol=1e-9)
    assert 0.15e-3 <= info["rms_lateral_m"] <= 0.25e-3
    spectrum = np.abs(np.fft.rfft(shake[:, 1])) ** 2
    freqs = np.fft.rfftfreq(shake.shape[0], DT)
    assert 6.0 < freqs[np.argmax(spectrum)] < 12.0
    band = (freqs > 5.0) & (freqs < 13.0)
    assert spectrum[band].sum() > 0.8 * spectrum.sum()


def _press(force_n: float, grip: float, op: OperatorParams, k: float):
    def plan(rng, duration, op_, k_):
        depth = press_depth_m(force_n, grip, op_, k_)
        p = MotionPlan((0.0, 0.0, GROUND_Z_M + 0.004), grip).hold(0.1)
        return p.move((0.0, 0.0, GROUND_Z_M - depth), 0.6).hold(duration), {}
    return Scenario("press", "a static press", 3.0, _GROUND, plan)


@pytest.mark.parametrize("force_n", [1.0, 3.0])
def test_steady_press_force_is_arm_and_surface_springs_in_series(force_n):
    op = OperatorParams(tremor_rms_lateral_m=(0.0, 0.0))
    contact = ContactParams()
    k = contact.stiffness_n_per_m
    res = FalconParams().resolution_m
    scenario = _press(force_n, 0.5, op, k)
    # a link that sends every change: only the encoder's 63.5 µm steps remain. The loop
    # through a quantised position has gaps between its levels, so it may toggle between two
    # neighbouring counts: error and ripple within one count's force, k·res ≈ 0.076 N
    full = LinkParams(velocity_deadband=DeadbandConfig(0.0, 0.0), position_cap_m=1e-12,
                      force_deadband=DeadbandConfig(0.0, 0.0))
    one_count = k * res * (1 + 1e-9)
    r = run(scenario, seed=0, operator=op, contact=contact, link=full)
    f = r.trace.human[-1000:, 8]  # the last second, settled
    # F = d·Kk/(K + k) for an intent d below the surface (springs in series)
    assert np.abs(f - force_n).max() <= one_count
    assert np.ptp(f) <= one_count
    # the default deadbands add at most the position cap's worth of goal error and the force
    # threshold's worth of held force: a slow relay ripple no larger than that (a 0.5 mm cap
    # instead limit-cycles with about 1 N of swing)
    link = LinkParams()
    r = run(scenario, seed=0, operator=op, contact=contact)
    f = r.trace.human[-1000:, 8]
    bound = (one_count + k * link.position_cap_m
             + max(link.force_deadband.k * 1.2 * force_n, link.force_deadband.floor))
    assert np.abs(f - force_n).max() <= bound
    assert np.ptp(f) <= bound


def test_workspace_stops_the_hand():
    def plan(rng, duration, op, k):
        return MotionPlan((0.0, 0.0, 0.0)).move((0.0, 0.09, 0.0), 0.5).hold(duration), {}
    r = run(Scenario("reach", "beyond the workspace", 1.0, _GROUND, plan), seed=0)
    y = r.trace.human[:, 1]
    assert y.max() <= 0.05 and y.max() > 0.05 - 25.4e-3 / 400
    assert r.hand_m[:, 1].max() == pytest.approx(0.05)
    assert np.abs(r.trace.human[-100:, 4]).max() == 0.0  # stopped at the wall


def test_backward_difference_velocity_known_answer():
    t = np.arange(100) * DT
    p = np.stack([0.1 * t, -0.2 * t, 0.0 * t], axis=1)  # constant velocity (0.1, −0.2, 0) m/s
    v = backward_difference_velocity(p, 15, DT)
    np.testing.assert_allclose(v[15:], [[0.1, -0.2, 0.0]] * 85, atol=1e-12)
    np.testing.assert_allclose(v[:15, 0], 0.1 * np.arange(15) / 15)  # rest before the start


def test_parameter_validation():
    with pytest.raises(ConfigError):
        OperatorParams(mass_kg=0.0)
    with pytest.raises(ConfigError):
        OperatorParams(tremor_rms_lateral_m=(0.3e-3, 0.1e-3))
    with pytest.raises(ConfigError):
        FalconParams(max_force_n=-1.0)
