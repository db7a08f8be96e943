"""ridge-direct: kernel against the numpy path, gating, the information boundary."""

import os
import subprocess
import sys

import numpy as np
import pytest

import lefo
from lefo.conceal.kernel import DIRECT, RING, k_predict
from lefo.errors import ConfigError
from lefo.predictors.direct import DirectRidge
from lefo.predictors.gating import Envelope, blend, shrinkage
from lefo.windows import WindowSpec

from _conceal_driver import bursts, hidden_perturbed, receive

H = 12


@pytest.fixture(scope="module")
def parts():
    return lefo.simulate("tapping_max_stiffness_z", seed=0, duration=4.0).split()


@pytest.fixture(scope="module", params=["human", "robot"])
def fitted(request, parts):
    train, val, _ = parts
    return DirectRidge(WindowSpec(request.param, 20), horizons=H).fit(train, val)


def test_kernel_matches_numpy_path(fitted, parts):
    test = parts[2]
    own, rem = test.side(fitted.side), test.side(fitted.spec.target_side)
    kern = fitted.kernel()
    assert kern.kind == DIRECT
    st, sw, si = kern.buffers()
    own_r, rem_r = np.zeros((RING, 9)), np.zeros((RING, 9))
    own_r[:len(own)], rem_r[:len(rem)] = own[:RING], rem[:RING]
    rng = np.random.default_rng(1)
    out = np.zeros(9)
    moved = 0
    for _ in range(60):
        j = int(rng.integers(25, RING - 3 * H))
        r = j + int(rng.integers(1, 2 * H))  # beyond H too
        o = r if fitted.side == "human" else j
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own_r, rem_r, j, o, r, out)
        ref = fitted.predict_at(own, rem, j, o, r)[0]
        np.testing.assert_allclose(out, ref, rtol=1e-9, atol=1e-12)
        moved += not np.allclose(out, rem[j])
    assert moved > 30  # not just hold


def test_predict_batch_is_the_first_horizon(fitted, parts):
    test = parts[2]
    win = fitted.spec.build(test.human, test.robot)
    got = fitted.predict_batch(win.human, win.robot)
    t = win.index
    own, rem = test.side(fitted.side), test.side(fitted.spec.target_side)
    ok = t - 1 >= fitted.spec.window
    o = t[ok] - fitted.own_delay if fitted.side == "human" else t[ok] - 1
    ref = fitted.predict_at(own, rem, t[ok] - 1, o, t[ok])
    np.testing.assert_allclose(got[ok], ref, rtol=1e-9, atol=1e-12)


def test_never_worse_than_hold_on_validation(fitted, parts):
    val = parts[1]
    own, rem = val.side(fitted.side), val.side(fitted.spec.target_side)
    j = np.arange(20, len(val) - H)
    for h in range(1, H + 1):
        o = j + h - fitted.own_delay if fitted.side == "human" else j
        pred = fitted.predict_at(own, rem, j, o, j + h)
        err = ((pred - rem[j + h]) ** 2).sum(0)
        hold = ((rem[j] - rem[j + h]) ** 2).sum(0)
        assert np.all(err <= hold * (1 + 1e-9) + 1e-30), (h, err / np.maximum(hold, 1e-300))
    assert fitted.alpha_.max() > 0.5  # the model is used, not shrunk away


def test_outside_the_envelope_is_hold(fitted, parts):
    test = parts[2]
    own, rem = test.side(fitted.side).copy(), test.side(fitted.spec.target_side).copy()
    j = 300
    rem[j - 5] += 10.0  # a remote sample far outside anything seen in training
    pred = fitted.predict_at(own, rem, j, j + 3 if fitted.side == "human" else j, j + 3)
    np.testing.assert_array_equal(pred[0], rem[j])


def test_what_the_receiver_may_not_see_changes_nothing(fitted, parts):
    test = parts[2]
    own, rem = test.side(fitted.side), test.side(fitted.spec.target_side)
    lost = bursts(len(test), 17, 90)
    kern = fitted.kernel()
    base = receive(kern, own, rem, lost)
    own2, rem2 = hidden_perturbed(own, rem, lost, fitted.side == "human", np.random.default_rng(0))
    np.testing.assert_array_equal(receive(kern, own2, rem2, lost)[lost], base[lost])
    assert not np.allclose(base[lost], rem[np.maximum.accumulate(np.where(~lost, np.arange(len(lost)), 0))][lost])


def test_beats_hold_on_held_out_bursts(fitted, parts):
    test = parts[2]
    own, rem = test.side(fitted.side), test.side(fitted.spec.target_side)
    lost = bursts(len(test), 10, 45)
    used = receive(fitted.kernel(), own, rem, lost)
    last = np.maximum.accumulate(np.where(~lost, np.arange(len(lost)), 0))
    err = ((used - rem)[lost, 0:3] ** 2).sum()
    hold = ((rem[last] - rem)[lost, 0:3] ** 2).sum()
    assert err < 0.8 * hold


def test_bad_arguments_are_named():
    with pytest.raises(ConfigError, match="horizons"):
        DirectRidge(WindowSpec("human", 20), horizons=0)
    with pytest.raises(ConfigError, match="window of at least 3"):
        DirectRidge(WindowSpec("human", 2))


def test_shrinkage_and_blend_known_answers():
    rng = np.random.default_rng(0)
    y = rng.normal(size=(500, 2))
    a = np.stack([0.5 * y[:, 0], -y[:, 1]], axis=1)  # col 0: α = 2 → clipped to 1; col 1: anti → 0
    np.testing.assert_allclose(shrinkage(a, y), [1.0, 0.0])
    b = y + rng.normal(scale=0.1, size=y.shape)
    ba, bb = blend(a, b, y)
    for col in range(2):
        mix = ba[col] * a[:, col] + bb[col] * b[:, col]
        cost = ((mix - y[:, col]) ** 2).sum()
        for ca, cb in [(0, 0), (1, 0), (0, 1), (0.3, 0.3), (0.5, 0.5)]:
            assert cost <= ((ca * a[:, col] + cb * b[:, col] - y[:, col]) ** 2).sum() + 1e-9
    env = Envelope.of(np.array([[0.0, 1.0], [1.0, 3.0]]), margin=0.5)
    np.testing.assert_allclose(env.lo, [-0.5, 0.0])
    assert env.inside(np.array([[1.4, 3.9], [1.6, 2.0]])).tolist() == [True, False]


def test_fitted_on_the_receivers_view_it_runs_in_the_closed_loop():
    from lefo.conceal.loop import closed_loop_run
    from lefo.network.transport import TransportConfig
    from lefo.predictors.receiver import loop_parts

    transport = TransportConfig.parse("ack:keepalive_ms=1")
    ref = closed_loop_run("tapping_max_stiffness_z", None, seed=0, duration=4.0, loss="none", transport=transport)
    train, val = loop_parts(ref, "robot")
    assert not np.array_equal(train.view, train.true)  # delayed and held between updates
    pred = DirectRidge(WindowSpec("robot", 20), horizons=8).fit_parts(train, val)
    kern = pred.kernel()
    runs = [closed_loop_run("tapping_max_stiffness_z", {"robot": k}, seed=1, duration=4.0, burst_mean=5.0,
                            transport=transport) for k in (kern, None)]
    recs = [r.receivers["robot"] for r in runs]
    rows = [rec.concealed & rec.scored for rec in recs]
    assert rows[0].sum() > 50
    err, hold = (((rec.used - rec.true)[m, 0:3] ** 2).sum() for rec, m in zip(recs, rows))
    assert err < hold


def test_online_gate_scales_the_force_change_by_its_least_squares_factor():
    from lefo.conceal.k_direct import GATE_STATE, direct_gate

    st = np.zeros(5 + GATE_STATE)
    g0 = 5
    rem = np.zeros((RING, 9))
    rem[3] = np.arange(9.0)
    out = rem[3] + 2.0
    st[g0:g0 + 9] = [1, 1, 1, 0, 0, 0, 0.5, -1.0, 3.0]      # Σ Δ̂Δ
    st[g0 + 9:g0 + 18] = [2, 2, 2, 2, 2, 2, 1.0, 1.0, 1.0]  # Σ Δ̂²
    direct_gate(st, rem, 3, out)
    # position and velocity untouched; force × 0.5, × 0 (anti-correlated), × 1 (clipped)
    np.testing.assert_allclose(out - rem[3], [2, 2, 2, 2, 2, 2, 1.0, 0.0, 2.0])
    st[g0 + 9:g0 + 18] = 0.0  # no data yet: unchanged
    out = rem[3] + 2.0
    direct_gate(st, rem, 3, out)
    np.testing.assert_allclose(out - rem[3], 2.0)


def test_online_gate_sums_equal_the_numpy_shadow_predictions(fitted, parts):
    """The kernel's gate sums after observing a stream equal Σ_t keep^(T−t) Δ̂_t Δ_t (and Δ̂²) of
    the numpy path's prediction of each row t from row t − h_s, own rows ≤ t − 1, for the force on
    the human side (an independent implementation of the shadow and of the forgetting); the
    robot side keeps none."""
    from lefo.conceal.k_direct import GATE_H, GATE_STATE, GATE_TAU
    from lefo.conceal.kernel import k_observe

    import copy

    fitted = copy.deepcopy(fitted)
    fitted.alpha_[:] = 1.0  # no shrinkage: every force change is predicted (this short fit holds some)
    test = parts[2]
    own, rem = test.side(fitted.side), test.side(fitted.spec.target_side)
    n = min(len(rem), RING, 600)
    kern = fitted.kernel()
    st, sw, si = kern.buffers()
    own_r, rem_r = np.zeros((RING, 9)), np.zeros((RING, 9))
    keep = 1.0 - 1.0 / GATE_TAU
    hs = min(GATE_H, H)
    spd, spp = np.zeros(9), np.zeros(9)
    used = 0
    for t in range(n):
        own_r[t], rem_r[t] = own[t], rem[t]
        k_observe(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own_r, rem_r, t, t)
        j = t - hs
        if fitted.side != "human" or j < fitted.spec.window or np.array_equal(rem[t], rem[t - 1]):
            continue
        pred = fitted.predict_at(own, rem, j, t - 1, t)[0]
        dp, d = pred - rem[j], rem[t] - rem[j]
        if np.all(dp == 0.0):
            continue  # outside the envelope: hold, the kernel learns nothing there
        spd[6:9], spp[6:9] = keep * spd[6:9] + (dp * d)[6:9], keep * spp[6:9] + (dp * dp)[6:9]
        used += 1
    g0 = st.size - GATE_STATE
    assert (used > n // 4) if fitted.side == "human" else (used == 0)
    np.testing.assert_allclose(st[g0:g0 + 9], spd, rtol=1e-9, atol=1e-18)
    np.testing.assert_allclose(st[g0 + 9:g0 + 18], spp, rtol=1e-9, atol=1e-18)
    assert (spp[6:9] > 0).all() == (fitted.side == "human")


def test_online_gate_learns_nothing_from_a_held_row(parts):
    from lefo.conceal.k_direct import GATE_STATE
    from lefo.conceal.kernel import k_observe

    train, val, test = parts
    fitted = DirectRidge(WindowSpec("human", 20), horizons=H).fit(train, val)
    fitted.alpha_[:] = 1.0  # no shrinkage, so the shadow predicts force changes
    own, rem = test.human, test.robot
    kern = fitted.kernel()
    st, sw, si = kern.buffers()
    own_r, rem_r = np.zeros((RING, 9)), np.zeros((RING, 9))
    g0 = st.size - GATE_STATE
    for t in range(201):
        own_r[t], rem_r[t] = own[t], (rem[t] if t < 200 else rem[199])  # row 200: row 199 again
        before = st[g0:g0 + 18].copy()
        k_observe(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own_r, rem_r, t, t)
    np.testing.assert_array_equal(st[g0:g0 + 18], before)
    assert np.any(before != 0.0)


def test_k_reset_empties_the_online_gate(parts):
    """A new stream (a replay's trial join): the gate's sums from the stream before are gone."""
    from lefo.conceal.k_direct import GATE_STATE
    from lefo.conceal.kernel import k_reset

    kern = DirectRidge(WindowSpec("human", 20), horizons=H).fit(*parts[:2]).kernel()
    st = kern.st0.copy()
    st[:] = 1.0
    k_reset(kern.kind, kern.ip, kern.fp, kern.wp, st, *kern.buffers()[1:])
    assert (st[-GATE_STATE:] == 0.0).all() and (st[:-GATE_STATE] == 1.0).all()


def test_a_parts_anchor_stride_thins_the_training_and_validation_anchors(parts):
    import dataclasses

    from lefo.predictors import direct
    from lefo.predictors.receiver import ReceiverPart

    train, val, _ = parts
    tr, va = (dataclasses.replace(ReceiverPart.from_trace(p, "human"), anchor_stride=3) for p in (train, val))
    pred = DirectRidge(WindowSpec("human", 20), horizons=2, stride=2)
    seen, of_part = {}, direct.HorizonFeatures.of_part

    def spy(pred, part, j):
        seen.setdefault(id(part), j.copy())
        return of_part(pred, part, j)

    direct._FITS.clear()  # a cached fit would not build the features
    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(direct.HorizonFeatures, "of_part", spy)
        pred.fit_parts(tr, va)
    np.testing.assert_array_equal(seen[id(tr)], pred._anchors(tr)[::6])  # its own stride × the part's
    np.testing.assert_array_equal(seen[id(va)], pred._anchors(va)[::3])
    with pytest.raises(ConfigError, match="anchor_stride must be an integer >= 1"):
        dataclasses.replace(tr, anchor_stride=0)

def test_a_loss_free_fitting_run_is_cut_into_training_then_validation_with_no_row_left():
    from lefo.conceal.loop import closed_loop_run
    from lefo.predictors.receiver import loop_parts

    ref = closed_loop_run("tapping_max_stiffness_z", None, seed=0, duration=2.0, loss="none")
    train, val = loop_parts(ref, "robot")
    n = len(ref.trace)
    assert (len(train), len(val)) == (round(0.7 * n), n - round(0.7 * n))
    np.testing.assert_array_equal(np.concatenate([train.true, val.true]), ref.receivers["robot"].true)
    np.testing.assert_array_equal(val.view, ref.receivers["robot"].used[len(train):])
    with pytest.raises(ConfigError, match="train_fraction must lie in"):
        loop_parts(ref, "robot", 1.0)


def test_the_same_fit_on_the_same_parts_is_taken_from_the_cache_as_a_copy(parts):
    import dataclasses

    from lefo.predictors import direct
    from lefo.predictors.receiver import ReceiverPart

    train, val, _ = parts
    tr, va = (ReceiverPart.from_trace(p, "robot") for p in (train, val))
    direct._FITS.clear()
    first = DirectRidge(WindowSpec("robot", 20), horizons=3).fit_parts(tr, va)
    calls = []
    again = DirectRidge(WindowSpec("robot", 20), horizons=3)
    again._fit_parts = lambda *a: calls.append(a)  # would refit
    again.fit_parts(ReceiverPart.from_trace(train, "robot"), ReceiverPart.from_trace(val, "robot"))  # equal content
    assert calls == []
    np.testing.assert_array_equal(again.weights_, first.weights_)
    again.weights_[0, 0, 0] += 1.0  # a copy: the cached state and the first fit are untouched
    assert again.weights_[0, 0, 0] != first.weights_[0, 0, 0]
    third = DirectRidge(WindowSpec("robot", 20), horizons=3).fit_parts(tr, va)
    np.testing.assert_array_equal(third.weights_, first.weights_)
    # different data, or other settings: a fit of its own
    moved = dataclasses.replace(tr, true=tr.true + np.where(np.arange(len(tr))[:, None] == 40, 1e-3, 0.0))
    other = DirectRidge(WindowSpec("robot", 20), horizons=3)
    other._fit_parts = lambda *a: calls.append("data")
    other.fit_parts(moved, va)
    wider = DirectRidge(WindowSpec("robot", 20), horizons=3, margin=0.5)
    wider._fit_parts = lambda *a: calls.append("settings")
    wider.fit_parts(tr, va)
    assert calls == ["data", "settings"]
    assert len(direct._FITS) <= direct.FIT_CACHE
    direct._FITS.clear()  # the stubs above cached unfitted states


def test_fits_in_threads_share_the_cache_safely(parts):
    from concurrent.futures import ThreadPoolExecutor

    from lefo.predictors import direct

    train, val, _ = parts
    direct._FITS.clear()
    spans = [(0, len(train)), (50, len(train)), (100, len(train)), (0, len(train))]  # 3 distinct parts, one twice

    def fit(span):
        a, b = span
        return DirectRidge(WindowSpec("human", 20), horizons=2).fit(train.slice(a, b), val).weights_

    with ThreadPoolExecutor(4) as pool:
        got = list(pool.map(fit, spans * 3))
    for i, span in enumerate(spans * 3):
        np.testing.assert_array_equal(got[i], got[spans.index(span)])
    assert not np.array_equal(got[0], got[1])
    assert len(direct._FITS) == 3
    direct._FITS.clear()


_FIT_DIGEST = ("import hashlib, sys, threading\n"
               "from lefo.conceal.loop import closed_loop_run\n"
               "from lefo.conceal.fitting import fit_on_loop\n"
               "run = closed_loop_run('tapping_max_stiffness_z', None, seed=7, duration=2.0, loss='none')\n"
               "out = []\n"
               "def fit(): out.append(hashlib.sha256(fit_on_loop('ridge-direct', 'human', run).fp.tobytes()).hexdigest())\n"
               "ts = [threading.Thread(target=fit) for _ in range(int(sys.argv[1]))]\n"
               "[t.start() for t in ts]; [t.join() for t in ts]\n"
               "print(' '.join(out))\n")


def test_the_fit_is_the_same_whatever_blas_threads_the_process_has():
    """The ridge fits on one BLAS thread, so a process with more (a user's script, a notebook) gets
    the kernel the sweep's one-thread workers get (a threaded eigendecomposition rounds otherwise:
    without the limit these digests differed on two threads), fits in two threads at once too."""
    digests = []
    for threads in ("1", "2"):  # with two BLAS threads, two fits at once in two Python threads
        env = {**os.environ, "OMP_NUM_THREADS": threads, "OPENBLAS_NUM_THREADS": threads, "MKL_NUM_THREADS": threads}
        out = subprocess.run([sys.executable, "-c", _FIT_DIGEST, threads], env=env, capture_output=True, text=True,
                             check=True)
        digests += out.stdout.split()
    assert len(digests) == 3 and len(digests[0]) == 64 and len(set(digests)) == 1, digests
