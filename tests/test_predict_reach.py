"""reach: a minimum-jerk segment is recovered exactly; gates; the information boundary."""

import numpy as np
import pytest

import lefo
from lefo.conceal import k_reach
from lefo.conceal.kernel import REACH
from lefo.errors import ConfigError
from lefo.predictors.reach import ReachModel
from lefo.windows import WindowSpec

from _conceal_driver import bursts, hidden_perturbed, receive

H = 12


@pytest.fixture(scope="module")
def parts():
    return lefo.simulate("horizontal_movement_fast", seed=0, duration=5.0).split()


@pytest.fixture(scope="module")
def fitted(parts):
    train, val, _ = parts
    return ReachModel(WindowSpec("robot", 20), horizons=H).fit(train, val)


def min_jerk_stream(dur, phase_at_j, j, amp, vwin=15, n=400):
    t = np.arange(n) * 1e-3
    tau = np.clip(phase_at_j + (t - j * 1e-3) / dur, 0.0, 1.0)
    s = tau ** 3 * (10 - 15 * tau + 6 * tau ** 2)
    rem = np.zeros((n, 9))
    rem[:, 0:3] = 0.01 + np.outer(s, amp)
    back = np.maximum(np.arange(n) - vwin, 0)
    rem[:, 3:6] = (rem[:, 0:3] - rem[back, 0:3]) / (vwin * 1e-3)
    return rem


def test_a_minimum_jerk_segment_is_recovered_and_extrapolated(fitted):
    kern = fitted.kernel()
    dur, phase = fitted.durations[3], fitted.phases[5]
    j, amp = 250, np.array([0.02, -0.01, 0.003])
    rem = min_jerk_stream(dur, phase, j, amp)
    st = kern.st0.copy()
    k_reach.reach_fit(kern.ip, kern.fp, st, rem, j)
    assert st[6] == 1.0 and st[1] == pytest.approx(dur) and st[2] == pytest.approx(phase)
    np.testing.assert_allclose(st[3:6], amp, rtol=1e-6)
    out = np.zeros(6)
    for h in (1, 5, H):
        k_reach.reach_model(kern.ip, kern.fp, st, h, out)
        np.testing.assert_allclose(out[0:3], rem[j + h, 0:3] - rem[j, 0:3], atol=1e-9)


def test_at_rest_the_model_says_rest(fitted):
    kern = fitted.kernel()
    rem = np.zeros((400, 9))
    rem[:, 0:3] = 0.01 + np.random.default_rng(0).normal(scale=1e-5, size=(400, 3))
    st = kern.st0.copy()
    k_reach.reach_fit(kern.ip, kern.fp, st, rem, 300)
    out = np.ones(6)
    k_reach.reach_model(kern.ip, kern.fp, st, 10, out)
    assert np.abs(out[0:3]).max() < 1e-4


def test_gates_and_boundary(fitted, parts):
    assert np.all((fitted.beta_m_ >= 0) & (fitted.beta_d_ >= 0) & (fitted.beta_m_ + fitted.beta_d_ <= 1 + 1e-12))
    test = parts[2]
    own, rem = test.robot, test.human
    lost = bursts(len(test), 15, 60, start=200)
    kern = fitted.kernel()
    assert kern.kind == REACH
    used = receive(kern, own, rem, lost)
    last = np.maximum.accumulate(np.where(~lost, np.arange(len(lost)), 0))
    err = ((used - rem)[lost, 0:3] ** 2).sum()
    hold = ((rem[last] - rem)[lost, 0:3] ** 2).sum()
    assert err < 0.5 * hold
    own2, rem2 = hidden_perturbed(own, rem, lost, False, np.random.default_rng(0))
    np.testing.assert_array_equal(receive(kern, own2, rem2, lost)[lost], used[lost])


def test_human_side_is_refused():
    with pytest.raises(ConfigError, match="robot side only"):
        ReachModel(WindowSpec("human", 20))
    with pytest.raises(ConfigError, match="phases"):
        ReachModel(WindowSpec("robot", 20), phases=(0.0, 0.5))
