"""Absent features stay out of the networks: zero inputs, no loss, no gradient, predictions held."""

import numpy as np
import pytest
import torch

from lefo.features import FEATURES
from lefo.model.losses import side_loss
from lefo.model.normalise import Normaliser
from lefo.model.train import prepare_side
from lefo.trace import Trace
from lefo.windows import WindowSpec

PRESENT = np.array([f in ("position_x", "velocity_x", "force_x") for f in FEATURES])


def one_axis_trace(n=400, seed=0):
    rng = np.random.default_rng(seed)
    human = np.zeros((n, 9))
    human[:, PRESENT] = np.cumsum(rng.normal(size=(n, 3)), axis=0)
    robot = np.roll(human, 2, axis=0)
    names = [f for f, p in zip(FEATURES, PRESENT) if p]
    return Trace(np.arange(n) / 1000.0, human, robot, name="x", params={"present": {"human": names, "robot": names}})


@pytest.mark.parametrize("side, method", [("human", "lefo"), ("robot", "lefo"), ("human", "mse"), ("robot", "mse")])
def test_absent_targets_get_no_loss_and_no_gradient(side, method):
    torch.manual_seed(0)
    width = 18 if (side, method) == ("robot", "lefo") else 9
    out = torch.randn(64, width, requires_grad=True)
    y = torch.randn(64, 9)
    y[:, ~PRESENT] = 0.0  # absent targets are constant
    loss = side_loss(side, method, present=PRESENT)
    loss(out, y).backward()
    grad = out.grad[:, :9]
    assert torch.all(grad[:, ~torch.as_tensor(PRESENT)] == 0) and torch.any(grad[:, torch.as_tensor(PRESENT)] != 0)
    if method == "mse":  # the mean runs over present features only
        o = out.detach()
        assert float(loss(o, y)) == pytest.approx(float(((o[:, PRESENT] - y[:, PRESENT]) ** 2).mean()))
    # moving an absent output (mean or log-variance) changes nothing
    moved = out.detach().clone()
    moved[:, np.tile(~PRESENT, width // 9)] += 5.0
    assert float(loss(moved, y)) == pytest.approx(float(loss(out.detach(), y)), abs=1e-6)


def test_absent_inputs_are_exact_zeros_and_predictions_hold():
    trace = one_axis_trace()
    spec = WindowSpec("robot", window=4)
    win = spec.build_trace(trace)
    norm = Normaliser.fit(win, spec)
    x, y = prepare_side(trace, spec, norm)
    cols = np.tile(~PRESENT, 2 * spec.window)  # (input_dim,): absent columns of every window row
    assert torch.all(x[:, torch.as_tensor(cols)] == 0) and torch.all(y[:, torch.as_tensor(~PRESENT)] == 0)
    assert np.all(norm.out_scale[~PRESENT] == 0)  # so a network's absent outputs are never used


def test_a_trained_pair_ignores_absent_features():
    from lefo.model.train import TrainConfig, train_pair

    trace = one_axis_trace(n=600)
    config = TrainConfig(window=4, human_depth=2, robot_depth=2, width=16, max_iterations=1, eval_samples=200)
    result = train_pair(trace, config, seed=0)
    for side, player in (("human", result.human), ("robot", result.robot)):
        pred = player.predict_series(trace, horizon=1)[10:]
        assert np.all(pred[:, ~PRESENT] == 0.0)  # absent features: exactly the held constant
        assert np.isfinite(pred[:, PRESENT]).all()
    assert all(np.isfinite(v) for v in result.history["KL"])  # the measurement sees present features only
