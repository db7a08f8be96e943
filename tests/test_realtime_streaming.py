"""The StreamingPredictor: windows as WindowSpec, rollouts as predict_series, resync, codes."""

from __future__ import annotations

import tracemalloc

import numpy as np
import pytest
import torch

from lefo.errors import ConfigError
from lefo.model.nets import build_network
from lefo.model.normalise import Normaliser
from lefo.model.predictor import LefoPredictor
from lefo.predictors.baselines import HoldLast, LinearExtrapolation
from lefo.realtime.lean import LeanModel
from lefo.realtime.streaming import (ACCEPTED, DUPLICATE, EARLY, LATE, MISSING, STALE, TOO_EARLY,
                                     StreamingPredictor)
from lefo.trace import Trace
from lefo.windows import WindowSpec

from conftest import smooth_trace as _smooth_trace

torch.set_num_threads(1)


def lefo_predictor(side: str, depth: int = 3, seed: int = 0) -> LefoPredictor:
    torch.manual_seed(seed)
    spec = WindowSpec(side)
    train = smooth_trace(seed=seed).split()[0]
    norm = Normaliser.fit(spec.build(train.human, train.robot), spec)
    return LefoPredictor(spec, build_network(spec.input_dim, 9 if side == "human" else 18, depth).eval(), norm)


def streams(trace: Trace, side: str) -> tuple[np.ndarray, np.ndarray]:
    other = "robot" if side == "human" else "human"
    return trace.side(side), trace.side(other)


@pytest.mark.parametrize("side", ["human", "robot"])
def test_lossless_predictions_equal_predict_batch_on_windowspec_windows(side):
    tr = smooth_trace(300)
    p = lefo_predictor(side)
    spec = p.spec
    win = spec.build(tr.human, tr.robot)
    expected = p.predict_batch(win.human, win.robot)  # rows t = w … n−1
    lean = StreamingPredictor.from_lean(LeanModel.from_predictor(p))
    torch_sp = StreamingPredictor.from_predictor(p)
    own, rem = streams(tr, side)
    got_lean, got_torch = [], []
    for t in range(len(tr)):
        for sp, got in ((lean, got_lean), (torch_sp, got_torch)):
            sp.push_own(own[t])
            if t >= spec.window:
                got.append(sp.predict_next().copy())
            sp.receive(t, rem[t])
            sp.commit()
    scale = np.abs(expected - win.last_target).max()
    assert np.abs(np.array(got_torch) - expected).max() <= 1e-6 * scale
    assert np.abs(np.array(got_lean) - expected).max() <= 1e-5 * scale


@pytest.mark.parametrize("side", ["human", "robot"])
def test_burst_concealment_is_the_horizon_rollout(side):
    """Over a burst starting at s, row s+k−1 is concealed with the horizon-k rollout of
    Predictor.predict_series (the predictor's own outputs fill the remote window)."""
    tr = smooth_trace(200)
    s, burst = 80, 15
    arrived = np.ones(len(tr), bool)
    arrived[s:s + burst] = False
    own, rem = streams(tr, side)
    for pred in (LinearExtrapolation(WindowSpec(side)).fit(tr), lefo_predictor(side)):
        used = StreamingPredictor.from_predictor(pred).run(own, rem, arrived)
        assert np.array_equal(used[arrived], rem[arrived])
        for k in range(1, burst + 1):
            rollout = pred.predict_series(tr, horizon=k)[s + k - 1]
            tol = 0.0 if isinstance(pred, LinearExtrapolation) else 1e-4 * np.abs(rem).max()
            assert np.abs(used[s + k - 1] - rollout).max() <= tol + 1e-15


def test_lean_and_pytorch_streams_agree_under_random_loss():
    tr = smooth_trace(400, seed=2)
    rng = np.random.default_rng(5)
    arrived = rng.random(len(tr)) > 0.3
    for side in ("human", "robot"):
        p = lefo_predictor(side, depth=12 if side == "human" else 8)
        own, rem = streams(tr, side)
        a = StreamingPredictor.from_lean(LeanModel.from_predictor(p)).run(own, rem, arrived)
        b = StreamingPredictor.from_predictor(p).run(own, rem, arrived)
        assert np.abs(a - b).max() <= 1e-5 * np.abs(rem).max()


def test_late_sample_resynchronises_the_window():
    """A late sample inside the window gives the same next prediction as if it had come on time."""
    tr = smooth_trace(120)
    own, rem = streams(tr, "human")
    pred = LinearExtrapolation(WindowSpec("human")).fit(tr)
    late = StreamingPredictor.from_predictor(pred)
    ontime = StreamingPredictor.from_predictor(pred)
    for t in range(60):
        late.step(own[t], rem[t])
        ontime.step(own[t], rem[t])
    for t in range(60, 66):  # rows 60 … 65 missing for `late`; row 61 arrives at row 66
        late.step(own[t], None)
        ontime.step(own[t], rem[t] if t == 61 else None)
    late.push_own(own[66])
    assert late.receive(61, rem[61]) == LATE
    ontime.push_own(own[66])
    assert np.array_equal(late.predict_next(), ontime.predict_next())
    assert np.array_equal(late.commit(), ontime.commit())
    assert late.n_resynced == 1


def test_receive_codes_and_hold_during_warm_up():
    tr = smooth_trace(80)
    own, rem = streams(tr, "robot")
    sp = StreamingPredictor.from_predictor(HoldLast(WindowSpec("robot")).fit(tr), max_lag=4, max_early=3)
    assert np.array_equal(sp.step(own[0], None), np.zeros(9))  # nothing yet: zeros
    sp.step(own[1], rem[1])
    assert np.array_equal(sp.step(own[2], None), rem[1])  # warm-up: hold the newest value
    for t in range(3, 30):
        sp.step(own[t], rem[t])
    sp.push_own(own[30])
    assert sp.receive(30, rem[30]) == ACCEPTED
    assert sp.receive(30, rem[30]) == DUPLICATE
    assert sp.receive(32, rem[32]) == EARLY
    assert sp.receive(34, rem[34]) == TOO_EARLY
    assert sp.receive(27, rem[27]) == DUPLICATE  # inside max_lag, already real
    assert sp.receive(25, rem[25]) == STALE  # older than max_lag rows
    assert sp.push_remote(None) == MISSING
    sp.commit()
    sp.step(own[31], None)
    sp.push_own(own[32])
    assert sp.has_real(32)  # the early sample was kept for its row
    assert np.array_equal(sp.commit(), rem[32])


def test_human_side_needs_its_own_sample_first_robot_side_ignores_it():
    tr = smooth_trace(60)
    for side in ("human", "robot"):
        p = lefo_predictor(side)
        sp = StreamingPredictor.from_lean(LeanModel.from_predictor(p))
        own, rem = streams(tr, side)
        for t in range(20):
            sp.step(own[t], rem[t])
        if side == "human":
            with pytest.raises(ConfigError, match="push_own"):
                sp.commit()
        sp.push_own(own[20])
        a = sp.predict_next().copy()
        sp.push_own(own[20] + 1e-3)  # change the own sample of the predicted row
        b = sp.predict_next().copy()
        if side == "human":
            assert not np.array_equal(a, b)  # the leader sees its own next move
        else:
            assert np.array_equal(a, b)  # the follower does not


def test_tick_allocates_nothing_and_returns_the_same_buffers():
    tr = smooth_trace(800)
    p = lefo_predictor("human", depth=12)
    sp = StreamingPredictor.from_lean(LeanModel.from_predictor(p))
    own, rem = streams(tr, "human")
    for t in range(100):
        sp.step(own[t], rem[t])
    sp.push_own(own[100])
    pred = sp.predict_next()
    first = sp.commit()
    assert not first.flags.writeable
    # tracemalloc sees every thread of the process (a thread an earlier test left behind in the
    # same worker can allocate meanwhile): three tries of 200 ticks each; a temporary the tick
    # itself allocated would show in every one of them
    grown = []
    for lo in (101, 301, 501):
        tracemalloc.start()
        try:
            tracemalloc.reset_peak()
            before, _ = tracemalloc.get_traced_memory()
            for t in range(lo, lo + 200):
                sp.push_own(own[t])
                sp.push_remote(rem[t] if t % 7 == 0 else None)  # mostly concealing (the expensive path)
                used = sp.commit()
                assert used is first
            after, peak = tracemalloc.get_traced_memory()
        finally:
            tracemalloc.stop()
        grown.append((after - before, peak - before))
    sp.push_own(own[701])
    assert sp.predict_next() is pred
    # a (180,) float64 temporary per tick would show as > 1.4 kB of peak
    assert any(kept < 512 and peak < 1024 for kept, peak in grown), grown


@pytest.mark.parametrize("lean", [True, False])
def test_prepared_concealment_equals_the_unprepared_one(lean):
    """prepare() before the deadline gives the same rows, also when a late sample or a new
    own sample arrives after it (the prepared prediction is then recomputed)."""
    tr = smooth_trace(500, seed=3)
    rng = np.random.default_rng(8)
    p = lefo_predictor("human", depth=4)
    make = (lambda: StreamingPredictor.from_lean(LeanModel.from_predictor(p))) if lean else \
        (lambda: StreamingPredictor.from_predictor(p))
    a, b = make(), make()
    own, rem = streams(tr, "human")
    held_back: list[int] = []
    for t in range(len(tr)):
        for sp, prepare in ((a, True), (b, False)):
            sp.push_own(own[t])
            if prepare and t >= 5:
                sp.prepare()
            if t % 5 == 0 and t > 20:
                sp.push_own(own[t])  # the same sample again still invalidates
        late = [s for s in held_back if rng.random() < 0.4]
        for s in late:
            held_back.remove(s)
        arrive = rng.random() > 0.35
        for sp in (a, b):
            for s in late:
                assert sp.receive(s, rem[s]) in (LATE, STALE)
            if arrive:
                sp.receive(t, rem[t])
        if not arrive and rng.random() < 0.5:
            held_back.append(t)
        ua, ub = a.commit().copy(), b.commit().copy()
        assert np.array_equal(ua, ub), t
    assert a.n_resynced > 10


def test_the_guard_clips_a_runaway_rollouts_change_and_nothing_else():
    n = 300
    t = np.arange(n) / 1000.0
    ramp = np.outer(np.arange(n), np.ones(9)) * 1e-3  # a line: extrapolation runs on forever
    tr = Trace(t, ramp, ramp, name="ramp")
    pred = LinearExtrapolation(WindowSpec("robot")).fit(tr)
    arrived = np.ones(n, bool)
    arrived[100:] = False  # one long burst, from the newest real row 99 (0.099)
    lo, hi = np.full(9, -1.0), np.full(9, 0.05)
    free = StreamingPredictor.from_predictor(pred).run(tr.robot, tr.human, arrived)
    top = ramp[99] + hi
    for make in (lambda b: StreamingPredictor.from_predictor(pred, bounds=b),
                 lambda b: StreamingPredictor.from_lean(LeanModel.from_predictor(lefo_predictor("robot")), bounds=b)):
        guarded = make((lo, hi)).run(tr.robot, tr.human, arrived)
        assert (guarded[100:] <= top + 1e-12).all() and (guarded[100:] >= ramp[99] + lo - 1e-12).all()
    guarded = StreamingPredictor.from_predictor(pred, bounds=(lo, hi)).run(tr.robot, tr.human, arrived)
    inside = free <= top
    assert np.array_equal(guarded[inside], free[inside])  # exact on a line, untouched inside
    assert (~inside).any() and np.allclose(guarded[~inside], 0.149)
    with pytest.raises(ConfigError, match="bounds"):
        StreamingPredictor.from_predictor(pred, bounds=(np.full(9, 0.1), np.full(9, 0.2)))
    # the values too (18,): the ramp's force stops at vhi, its position does not
    vlo, vhi = np.full(9, -np.inf), np.full(9, np.inf)
    vhi[6:9] = 0.12
    wide = (np.concatenate([np.full(9, -1.0), vlo]), np.concatenate([np.full(9, 1.0), vhi]))
    for make in (lambda b: StreamingPredictor.from_predictor(pred, bounds=b),
                 lambda b: StreamingPredictor.from_kernel(pred.kernel(*b), pred.spec)):
        valued, unbounded = (make(b).run(tr.robot, tr.human, arrived) for b in (wide, (None, None)))
        assert unbounded[100:, 6:9].max() > 0.15  # the roll-out does run past 0.12
        np.testing.assert_allclose(valued[100:, 6:9], np.minimum(unbounded[100:, 6:9], 0.12), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(valued[:, :6], unbounded[:, :6])


def smooth_trace(n: int = 1200, seed: int = 0):
    return _smooth_trace(n, seed, scale=1e-4)
