"""Each concealer kernel against its predictor's own predict_series (independent implementations:
the kernel's compiled roll-out on ring buffers, the predictor's vectorised roll-out on windows)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lefo.conceal.k_linear import probe_affine
from lefo.conceal.kernel import HOLD, LEAN, LINEAR, RING, hold_kernel, k_observe, k_predict, k_reset
from lefo.errors import ConfigError
from lefo.model.nets import build_network
from lefo.model.normalise import Normaliser
from lefo.model.predictor import LefoPredictor
from lefo.predictors.baselines import HoldLast, KalmanCV, LinearExtrapolation
from lefo.predictors.var import VARPredictor
from lefo.trace import Trace
from lefo.windows import WindowSpec

from conftest import smooth_trace

torch.set_num_threads(1)


def _rings(trace, side, r):
    own_rows, rem_rows = (trace.human, trace.robot) if side == "human" else (trace.robot, trace.human)
    own = np.zeros((RING, 9))
    rem = np.zeros((RING, 9))
    for i in range(max(0, r - RING + 1), r + 1):
        own[i % RING] = own_rows[i]
        rem[i % RING] = rem_rows[i]
    return own, rem


def _conceal(kern, trace, j, r, o=None):
    """The kernel's concealment of remote row r from real rows <= j, own rows <= o (default r)."""
    own, rem = _rings(trace, kern.side, r)
    st, sw, si = kern.buffers()
    out = np.zeros(9)
    k_reset(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
    k_observe(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, r if o is None else o)
    k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, r if o is None else o, r, out)
    return out


def _fitted(name, side, trace):
    spec = WindowSpec(side)
    train = trace.split()[0]
    if name == "hold":
        return HoldLast(spec).fit(train)
    if name == "extrapolation":
        return LinearExtrapolation(spec, fit_window=3).fit(train)
    if name == "kalman":
        return KalmanCV(spec).fit(train)
    if name == "var":
        return VARPredictor(spec, order=3).fit(train)
    torch.manual_seed(0)
    norm = Normaliser.fit(spec.build(train.human, train.robot), spec, target="residual")
    net = build_network(spec.input_dim, 9 if side == "human" else 18, 2).eval()
    return LefoPredictor(spec, net, norm)


@pytest.mark.parametrize("side", ["human", "robot"])
@pytest.mark.parametrize("name,kind", [("hold", HOLD), ("extrapolation", LINEAR), ("kalman", LINEAR),
                                       ("var", LINEAR), ("lefo", LEAN)])
def test_kernel_rolls_forward_like_predict_series(name, kind, side):
    trace = smooth_trace(n=1500, seed=2)
    pred = _fitted(name, side, trace)
    kern = pred.kernel()
    assert kern.kind == kind and kern.side == side
    remote = trace.robot if side == "human" else trace.human
    scale = np.abs(remote).max()
    tol = 1e-4 * scale if name == "lefo" else 1e-9 * scale
    for horizon in (1, 4, 17):
        series = pred.predict_series(trace, horizon)
        for r in (400, 777, 1234):
            got = _conceal(kern, trace, r - horizon, r)
            np.testing.assert_allclose(got, series[r], rtol=0, atol=tol, err_msg=f"{name} H={horizon} r={r}")


def test_kalman_probe_recovers_its_fir_weights():
    trace = smooth_trace(n=1500, seed=3)
    pred = KalmanCV(WindowSpec("robot")).fit(trace.split()[0])
    c, w_h, w_r = probe_affine(pred.predict_batch, pred.spec.window)
    fir = np.stack([pred.weights(pred.ratio_[f])[:, 0] for f in range(9)], axis=1)  # (w, 9)
    np.testing.assert_allclose(c, 0.0, atol=1e-12)
    # the robot side predicts the human rows: the human window's weights, feature by feature
    np.testing.assert_allclose(w_h[:, np.arange(9), np.arange(9)], fir, atol=1e-10)
    assert np.abs(w_r).max() < 1e-12 and np.abs(w_h - np.einsum("lf,fg->lfg", fir, np.eye(9))).max() < 1e-10


def test_tick_by_tick_rolling_equals_one_shot_and_clips_the_change_to_the_guard():
    trace = smooth_trace(n=1500, seed=4)
    pred = LinearExtrapolation(WindowSpec("robot"), fit_window=2).fit(trace.split()[0])
    kern = pred.kernel()
    own, rem = _rings(trace, "robot", 900)
    st, sw, si = kern.buffers()
    out = np.zeros(9)
    j = 880
    for r in range(j + 1, 901):  # streaming: the receiver asks for j+1, j+2, ...
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, 900, r, out)
    np.testing.assert_allclose(out, _conceal(kern, trace, j, 900), atol=1e-15)
    free = _conceal(kern, trace, j, 900)
    lo, hi = np.full(9, -1e-9), np.full(9, 1e-9)
    clipped = _conceal(pred.kernel(lo=lo, hi=hi), trace, j, 900)
    change = clipped - rem[j % RING]  # the guard bounds the change from the newest real row j
    assert np.all(change >= lo - 1e-15) and np.all(change <= hi + 1e-15)
    assert np.abs(free - rem[j % RING]).max() > 1e-6  # the free roll-out did move that far
    with pytest.raises(ConfigError, match="lo must be <= 0 <= hi"):
        pred.kernel(lo=np.full(9, 0.1), hi=np.full(9, 0.2))  # an absolute range is not a guard


def test_the_guard_never_changes_hold_and_does_not_depend_on_where_the_motion_is():
    """Hold is inside every guard; a concealment of the same motion shifted by a constant shifts
    by that constant (the guard bounds changes, not positions)."""
    trace = smooth_trace(n=1500, seed=6)
    lo, hi = np.full(9, -1e-4), np.full(9, 1e-4)
    own, rem = _rings(trace, "robot", 900)
    np.testing.assert_array_equal(_conceal(hold_kernel("robot", lo, hi), trace, 880, 900), rem[880 % RING])
    shift = np.full(9, 0.37)
    moved = Trace(trace.time, trace.human + shift, trace.robot, name="moved")
    kern = LinearExtrapolation(WindowSpec("robot"), fit_window=2).fit(trace.split()[0]).kernel(lo, hi)
    a, b = _conceal(kern, trace, 880, 900), _conceal(kern, moved, 880, 900)
    assert np.abs(a - rem[880 % RING]).max() > 0.5e-4  # it moved, up to the guard
    np.testing.assert_allclose(b - a, shift, atol=1e-12)


def test_the_guard_keeps_a_force_inside_its_training_values_and_never_moves_hold():
    """The value step of the guard (closed forms): a roll-out's value past vhi becomes
    max(vhi, hold); where hold itself is past vhi the concealment is hold; a feature left
    unbounded (±inf) is the free roll-out's."""
    trace = smooth_trace(n=1500, seed=7)
    pred = LinearExtrapolation(WindowSpec("robot"), fit_window=2).fit(trace.split()[0])
    own, rem = _rings(trace, "robot", 900)
    j, base = 880, rem[880 % RING]
    free = _conceal(pred.kernel(), trace, j, 900)
    up = free > base  # features the roll-out moves up
    assert up.sum() >= 2 and (~up).any()
    wide_lo, wide_hi = np.full(9, -1e3), np.full(9, 1e3)
    vlo, vhi = np.full(9, -np.inf), np.full(9, np.inf)
    vhi[up] = (base[up] + free[up]) / 2  # half way: the roll-out passes it
    below = np.flatnonzero(up)[0]
    vhi[below] = base[below] - 1.0  # hold already above the range: the concealment stays at hold
    guarded = _conceal(pred.kernel(lo=np.concatenate([wide_lo, vlo]), hi=np.concatenate([wide_hi, vhi])), trace, j, 900)
    expect = free.copy()
    expect[up] = np.maximum(vhi[up], base[up])
    np.testing.assert_allclose(guarded, expect, rtol=0, atol=1e-15)
    assert guarded[below] == base[below]
    np.testing.assert_array_equal(_conceal(hold_kernel("robot", np.concatenate([wide_lo, vlo]),
                                                       np.concatenate([wide_hi, vhi])), trace, j, 900), base)
    with pytest.raises(ConfigError, match="vlo <= vhi"):
        pred.kernel(lo=np.concatenate([wide_lo, np.ones(9)]), hi=np.concatenate([wide_hi, np.zeros(9)]))
    with pytest.raises(ConfigError, match="shape"):
        pred.kernel(lo=np.zeros(4), hi=np.zeros(4))


def test_own_rows_after_o_are_not_read():
    """What the receiver does not have yet (own rows after o, remote rows after j) cannot move it."""
    trace = smooth_trace(n=1500, seed=5)
    for side in ("human", "robot"):
        kern = _fitted("var", side, trace).kernel()
        own, rem = _rings(trace, side, 1000)
        st, sw, si = kern.buffers()
        a, b = np.zeros(9), np.zeros(9)
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, 985, 990, 1000, a)
        own2, rem2 = own.copy(), rem.copy()
        own2[991 % RING:1001 % RING] += 5.0
        rem2[986 % RING:1001 % RING] -= 3.0
        st, sw, si = kern.buffers()
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own2, rem2, 985, 990, 1000, b)
        np.testing.assert_array_equal(a, b)
