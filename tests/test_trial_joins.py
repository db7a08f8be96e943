"""A dataset joined from trials: no fit learns from a window or a horizon that reaches across a join."""

from __future__ import annotations

import numpy as np
import pytest

from lefo.conceal.kernel import fill_run
from lefo.errors import DataError
from lefo.predictors.direct import DirectRidge
from lefo.predictors.receiver import ReceiverPart, joined
from lefo.predictors.var import VARPredictor
from lefo.trace import Trace
from lefo.windows import WindowSpec

from conftest import smooth_trace


def _part(trace: Trace, side: str, starts=()) -> ReceiverPart:
    p = ReceiverPart.from_trace(trace, side)
    return ReceiverPart(side, p.own, p.view, p.true, p.sample_rate_hz, starts)


def test_within_is_one_segment_by_brute_force():
    rng = np.random.default_rng(0)
    n = 300
    starts = tuple(sorted(rng.choice(np.arange(1, n), size=6, replace=False)))
    part = _part(smooth_trace(n=n), "human", (0, *starts))
    seg = np.searchsorted(np.array(starts), np.arange(n), side="right")  # the segment of every row
    for back, ahead in ((0, 0), (3, 0), (5, 7), (20, 64)):
        rows = np.arange(n)
        brute = np.array([j - back >= 0 and j + ahead < n and len(set(seg[j - back:j + ahead + 1])) == 1
                          for j in rows])
        got = part.within(rows, back, ahead) & (rows - back >= 0) & (rows + ahead < n)
        np.testing.assert_array_equal(got, brute)
        assert set(part.anchors(back, ahead)) == set(np.flatnonzero(brute))


def test_joined_parts_cut_between_recordings_only():
    t = smooth_trace(n=400)
    a, b = _part(t.slice(0, 200), "robot"), _part(t.slice(200, 400), "robot")
    assert joined(a, b).starts == ()  # one run cut in two (a closed-loop run's parts)
    a2, b2 = _part(t.slice(0, 200), "robot", (0, 120)), _part(t.slice(200, 400), "robot", (0, 50))
    assert joined(a2, b2).starts == (0, 120, 200, 250)  # trials: the validation part starts its own
    with pytest.raises(DataError, match="segment starts must be distinct rows in 0 … 199, ascending"):
        _part(t.slice(0, 200), "robot", (50, 20))


def test_a_fit_on_a_trial_and_its_shifted_copy_is_the_fit_on_the_trial():
    """Positions enter the direct features only as changes: a copy of the training trial moved by
    5 m duplicates every training row, so the fit must be the trial's own (the ridge strength is
    per row) unless a window or horizon straddles the join, where the 5 m jump would dominate."""
    trace = smooth_trace(n=2400, seed=3)
    train, val = trace.slice(0, 1600), trace.slice(1600, 2400)
    moved = train.human.copy(), train.robot.copy()
    for arr in moved:
        arr[:, 0:3] += 5.0
    both = Trace(np.arange(3200) / 1000.0, np.vstack([train.human, moved[0]]), np.vstack([train.robot, moved[1]]),
                 name="joined", params={"segments": [{"trial": "a", "condition": "c", "part": "train", "start": 0, "stop": 1600},
                                                     {"trial": "b", "condition": "c", "part": "train", "start": 1600, "stop": 3200}]})
    spec = WindowSpec("human")
    one = DirectRidge(spec, horizons=8).fit(train, val)
    two = DirectRidge(spec, horizons=8).fit(both, val)
    np.testing.assert_allclose(two.weights_, one.weights_, rtol=1e-6, atol=1e-9 * np.abs(one.weights_).max())
    np.testing.assert_allclose(two.alpha_, one.alpha_, atol=1e-9)
    # the same rows without the segments: the straddling windows change the fit
    flat = Trace(both.time, both.human, both.robot, name="flat")
    assert not np.allclose(DirectRidge(spec, horizons=8).fit(flat, val).weights_, one.weights_, rtol=1e-3)


def test_var_on_joined_trials_is_least_squares_without_the_rows_whose_lags_cross():
    """statsmodels' VAR with one indicator per row whose lags reach into the trial before equals,
    by Frisch–Waugh, ordinary least squares that leaves those rows out (numpy, independently)."""
    trace = smooth_trace(n=1500, seed=5)
    n, p, starts = len(trace), 2, (0, 600, 1100)
    y = np.hstack([trace.human, trace.robot])
    y[600:1100] += 0.3  # each trial at its own level: a lag across a join would see a jump
    y[1100:] -= 0.2
    segs = [{"trial": f"t{i}", "condition": "c", "part": "train", "start": a, "stop": b}
            for i, (a, b) in enumerate(zip(starts, [*starts[1:], n]))]
    joined_trace = Trace(trace.time, y[:, :9], y[:, 9:], name="joined", params={"segments": segs})
    var = VARPredictor(WindowSpec("robot"), order=p).fit(joined_trace)
    rows = [t for t in range(p, n) if not any(s <= t < s + p for s in starts[1:])]
    x = np.array([np.concatenate([[1.0], *(y[t - i] for i in range(1, p + 1))]) for t in rows])
    b = np.linalg.lstsq(x, y[rows], rcond=None)[0]
    for i in range(p):
        np.testing.assert_allclose(var.coefs_[i], b[1 + 18 * i:1 + 18 * (i + 1)].T, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(var.intercept_, b[0], rtol=1e-6, atol=1e-10)


def test_fill_run_is_the_line_between_the_real_rows():
    ring = 16
    rem = np.arange(ring * 3, dtype=float).reshape(ring, 3) ** 2
    before = rem.copy()
    a, t = 13, 19  # rows 14 … 18 wrap round the ring
    fill_run(rem, a, t)
    for q in range(a + 1, t):
        w = (q - a) / (t - a)
        np.testing.assert_allclose(rem[q % ring], (1 - w) * before[a % ring] + w * before[t % ring], rtol=1e-15)
    untouched = [i for i in range(ring) if i not in {q % ring for q in range(a + 1, t)}]
    np.testing.assert_array_equal(rem[untouched], before[untouched])
    for a, t in ((5, 6), (5, 5 + ring)):  # no row between; row a already overwritten
        rem = before.copy()
        fill_run(rem, a, t)
        np.testing.assert_array_equal(rem, before)
