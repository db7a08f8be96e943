"""Replay with an information boundary: what a receiver may not see during a loss run cannot move
its concealment, and a signal leaked through its own samples is gone."""

from __future__ import annotations

import numpy as np
import pytest

from lefo.conceal.k_linear import linear_kernel_from_weights
from lefo.conceal.replay import Boundary, replay_run
from lefo.errors import ConfigError
from lefo.predictors.baselines import HoldLast, KalmanCV, LinearExtrapolation
from lefo.predictors.var import VARPredictor
from lefo.trace import Trace
from lefo.windows import WindowSpec

from conftest import smooth_trace

METHODS = {
    "hold": lambda s: HoldLast(WindowSpec(s)),
    "extrapolation": lambda s: LinearExtrapolation(WindowSpec(s), fit_window=3),
    "kalman": lambda s: KalmanCV(WindowSpec(s)),
    "var": lambda s: VARPredictor(WindowSpec(s), order=3),
}


def _kernels(name, train):
    return {s: METHODS[name](s).fit(train).kernel() for s in ("human", "robot")}


def _runs(mask):
    edges = np.diff(np.r_[0, mask.view(np.int8), 0])
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def _with(trace, human=None, robot=None):
    return Trace(trace.time, trace.human if human is None else human, trace.robot if robot is None else robot,
                 name=trace.name)


@pytest.mark.parametrize("name", list(METHODS))
def test_what_a_receiver_may_not_see_cannot_move_it(name):
    trace = smooth_trace(n=3000, seed=7)
    train, _, test = trace.split()
    kernels = _kernels(name, train)
    base = replay_run(test, kernels, burst_mean=5.0, seed=3)
    rng = np.random.default_rng(0)
    # human receiver: the lost robot rows and its own force during the runs are never visible
    lost_h = base.receivers["human"].concealed
    robot = test.robot.copy()
    human = test.human.copy()
    robot[lost_h] += rng.normal(size=(lost_h.sum(), 9))
    human[lost_h, 6:9] += rng.normal(size=(lost_h.sum(), 3))
    moved = replay_run(_with(test, human, robot), kernels, burst_mean=5.0, seed=3)
    np.testing.assert_array_equal(moved.receivers["human"].used, base.receivers["human"].used)
    # robot receiver: the lost human rows never; its own rows of a run until the run ends
    lost_r = base.receivers["robot"].concealed
    runs = _runs(lost_r)
    a, b = runs[len(runs) // 2]
    human = test.human.copy()
    robot = test.robot.copy()
    human[lost_r] += rng.normal(size=(lost_r.sum(), 9))
    robot[a:b + 1] += rng.normal(size=(b + 1 - a, 9))
    moved = replay_run(_with(test, human, robot), kernels, burst_mean=5.0, seed=3)
    np.testing.assert_array_equal(moved.receivers["robot"].used[:b + 1], base.receivers["robot"].used[:b + 1])
    assert base.boundary["robot"]["hidden_own_features"][0] == "position_x"


def test_without_the_boundary_the_own_force_would_move_it():
    """The same perturbation with no boundary moves a method that reads its own force (the check
    above can fail)."""
    trace = smooth_trace(n=3000, seed=7)
    train, _, test = trace.split()
    kernels = _kernels("var", train)
    open_ = Boundary(human=(), robot=())
    base = replay_run(test, kernels, burst_mean=5.0, seed=3, boundary=open_)
    lost = base.receivers["human"].concealed
    human = test.human.copy()
    human[lost, 6:9] += 1.0
    moved = replay_run(_with(test, human=human), kernels, burst_mean=5.0, seed=3, boundary=open_)
    assert not np.array_equal(moved.receivers["human"].used[lost], base.receivers["human"].used[lost])


def _leak_trace(n=24000, seed=11):
    """Robot force a random walk, the human's force that force one sample late (what it displayed)."""
    rng = np.random.default_rng(seed)
    robot = np.zeros((n, 9))
    human = np.zeros((n, 9))
    human[:, 0:3] = np.cumsum(rng.normal(scale=1e-5, size=(n, 3)), axis=0)
    human[1:, 3:6] = np.diff(human[:, 0:3], axis=0) * 1e3
    robot[:, 0:6] = np.roll(human[:, 0:6], 2, axis=0)
    robot[:, 6:9] = np.cumsum(rng.normal(scale=0.01, size=(n, 3)), axis=0)
    human[1:, 6:9] = robot[:-1, 6:9] + rng.normal(scale=1e-6, size=(n - 1, 3))
    return Trace(np.arange(n) / 1000.0, human, robot, name="leak")


def _force_ratio(run, hold):
    def rmse(r):
        rec = r.receivers["human"]
        m = rec.concealed & rec.scored
        return np.sqrt(np.mean((rec.used[m, 6:9] - rec.true[m, 6:9]) ** 2))
    return rmse(run) / rmse(hold)


def _leak_reader(w=10):
    """A human-side kernel that conceals the robot force with its own newest force (the leak itself:
    own row q holds robot force q − 1), the rest by hold."""
    w_own = np.zeros((w, 9, 9))
    w_rem = np.zeros((w, 9, 9))
    w_own[w - 1, 6:9, 6:9] = np.eye(3)
    w_rem[w - 1, 0:6, 0:6] = np.eye(6)
    return linear_kernel_from_weights("leak-reader", "human", np.zeros(9), w_own, w_rem, own_shift=1)


def test_the_leak_is_gone():
    trace = _leak_trace()
    train, _, test = trace.split()
    hold = replay_run(test, _kernels("hold", train), burst_mean=20.0, seed=5)
    for name in ("extrapolation", "kalman", "var"):
        ratio = _force_ratio(replay_run(test, _kernels(name, train), burst_mean=20.0, seed=5), hold)
        assert ratio > 0.97, f"{name} concealed the robot's random-walk force at {ratio:.3f} x hold"
    reader = {"human": _leak_reader()}
    assert _force_ratio(replay_run(test, reader, burst_mean=20.0, seed=5), hold) > 0.97
    # without the boundary the same kernel reads the lost force through the human's own force
    leaky = replay_run(test, reader, burst_mean=20.0, seed=5, boundary=Boundary(human=(), robot=()))
    assert _force_ratio(leaky, hold) < 0.5


def test_boundary_is_checked():
    with pytest.raises(ConfigError, match="unknown feature group"):
        Boundary(human=("forces",))


def _joined(trace, starts):
    """``trace`` as if joined from trials starting at ``starts`` (rows)."""
    stops = [*starts[1:], len(trace)]
    segs = [{"trial": f"t{i}", "condition": "c", "part": "test", "start": a, "stop": b}
            for i, (a, b) in enumerate(zip(starts, stops))]
    return Trace(trace.time, trace.human, trace.robot, name=trace.name, params={"segments": segs})


def test_joined_trials_restart_each_receiver_at_each_segment():
    """No window spans a join: perturbing every row of one trial moves nothing in the next, and
    each trial's concealment is that of a receiver started afresh on it (an independent driver)."""
    from lefo.conceal.pydriver import receive
    from lefo.conceal.replay import RESTART_ROWS, segment_bounds

    trace = smooth_trace(n=3000, seed=7)
    train, _, test = trace.split()
    kernels = _kernels("var", train)
    starts = [0, 250, 420]
    joined = _joined(test, starts)
    assert segment_bounds(joined) == [(0, 250), (250, 420), (420, 600)] and segment_bounds(test) == [(0, 600)]
    kw = dict(loss_rate=0.4, burst_mean=5.0, seed=3, warmup_s=0.0)
    base = replay_run(joined, kernels, **kw)
    rng = np.random.default_rng(1)
    human, robot = test.human.copy(), test.robot.copy()
    human[:250] += rng.normal(size=(250, 9))
    robot[:250] += rng.normal(size=(250, 9))
    moved = replay_run(_joined(_with(test, human, robot), starts), kernels, **kw)
    for side in ("human", "robot"):
        rec = base.receivers[side]
        assert not rec.concealed[starts].any()  # every trial starts with a received row
        np.testing.assert_array_equal(moved.receivers[side].used[250:], rec.used[250:])
        scored = np.ones(600, dtype=bool)
        for a in starts:
            scored[a:a + RESTART_ROWS] = False
        np.testing.assert_array_equal(rec.scored, scored)
        # the robot receiver sees none of its own rows in a run: the Python driver does the same
        if side == "robot":
            a, b = 250, 420
            fresh = receive(kernels["robot"], test.robot[a:b], test.human[a:b], rec.concealed[a:b])
            np.testing.assert_allclose(rec.used[a:b], fresh, rtol=0, atol=1e-12)
    # one piece (no segments), the same perturbation reaches the second trial's concealment
    whole = replay_run(test, kernels, **kw)
    lost = whole.receivers["robot"].concealed
    moved_whole = replay_run(_with(test, human, robot), kernels, **kw)
    assert not np.array_equal(moved_whole.receivers["robot"].used[250:][lost[250:]],
                              whole.receivers["robot"].used[250:][lost[250:]])
