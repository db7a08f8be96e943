"""Algorithm 1: history, stopping on tolerance, choosing the step on validation, and that
the leader uses what only it sees (its own next move)."""

import math

import numpy as np
import pytest
import torch

from lefo.model.train import TrainConfig, prepare_side, train_pair

from conftest import delayed_trace, random_walk_trace

TINY = dict(window=4, human_depth=2, robot_depth=2, width=16, eval_samples=300, grad_clip=10.0)


def test_history_is_recorded_and_best_step_kept():
    trace = delayed_trace(1500)
    res = train_pair(trace, TrainConfig(max_iterations=3, tolerance=0.0, **TINY), seed=0)
    h = res.history
    assert h["stopped"] == "max_iterations" and h["iteration"] == [1, 2, 3]
    for key in ("L", "I", "KL", "L_train", "I_train", "KL_train", "mse_human", "mse_robot", "lr"):
        assert len(h[key]) == 3 and all(math.isfinite(v) for v in h[key]), key
    np.testing.assert_allclose(h["L"], np.array(h["I"]) - np.array(h["KL"]))  # Eq. 9
    assert all(kl >= 0 for kl in h["KL"])
    # the step schedule: lr · lr_decay^(iteration − 1)
    cfg = TrainConfig()
    assert h["lr"] == pytest.approx([cfg.lr * cfg.lr_decay ** k for k in range(3)], rel=1e-15)
    # each player keeps its own best step: the pair with the highest L among the recorded states
    assert h["best_iteration_human"] == int(np.argmax(h["I"])) + 1
    assert h["best_iteration_robot"] == int(np.argmin(h["KL"])) + 1
    assert h["best_iteration"] == max(h["best_iteration_human"], h["best_iteration_robot"])
    assert h["best_value"] == pytest.approx(max(h["I"]) - min(h["KL"]))
    # the returned networks are those states: their validation MSE is the recorded one
    _, val, _ = trace.split()
    for side in ("human", "robot"):
        p = getattr(res, side)
        x, y = prepare_side(val, p.spec, p.normaliser)
        with torch.no_grad():
            mse = float(torch.mean((p.network.eval()(x)[:, :9] - y) ** 2))
        assert mse == pytest.approx(h[f"mse_{side}"][h[f"best_iteration_{side}"] - 1], rel=1e-5)
    assert res.human.history == h and res.human.seed == 0


def test_stops_on_tolerance():
    res = train_pair(delayed_trace(1200), TrainConfig(max_iterations=6, tolerance=1e9, **TINY), seed=1)
    assert res.history["stopped"] == "tolerance" and len(res.history["L"]) == 2


def test_mse_method_uses_validation_mse():
    res = train_pair(delayed_trace(1200), TrainConfig(max_iterations=2, tolerance=0.0, **TINY), seed=2,
                     method="mse")
    h = res.history
    crit = -(np.array(h["mse_human"]) + np.array(h["mse_robot"]))
    np.testing.assert_allclose(h["criterion"], crit)
    assert res.human.name == "mse" and res.robot.network[-1].out_features == 9


def test_seeds_reproduce_and_differ():
    cfg = TrainConfig(max_iterations=1, **TINY)
    trace = delayed_trace(1200)
    a, b, c = (train_pair(trace, cfg, seed=s) for s in (5, 5, 6))
    _, _, test = trace.split()
    pa, pb, pc = (r.robot.predict_series(test) for r in (a, b, c))
    np.testing.assert_array_equal(pa, pb)
    assert not np.allclose(pa[4:], pc[4:])


@pytest.mark.parametrize("sees_next", [True, False])
def test_the_leader_uses_its_own_next_move(sees_next):
    # Only the leader's own H(t) tells R(t) here: without it nothing beats hold (i.i.d.
    # increments); with it the leader learns the increment it has just made.
    trace = random_walk_trace()
    res = train_pair(trace, TrainConfig(max_iterations=3, tolerance=0.0, leader_sees_next=sees_next, **TINY), seed=0)
    _, _, test = trace.split()
    err = np.mean(np.abs(res.human.predict_series(test)[10:] - test.robot[10:]))
    hold = np.mean(np.abs(test.robot[9:-1] - test.robot[10:]))
    if sees_next:
        assert err < 0.85 * hold
    else:
        assert err > 0.95 * hold
