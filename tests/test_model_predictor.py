"""LefoPredictor: what each player may see, the NumPy forward pass, normalisation, bad input."""

import numpy as np
import pytest
import torch

from lefo.errors import ConfigError, DataError
from lefo.model.losses import output_dim
from lefo.model.nets import build_network
from lefo.model.normalise import Normaliser
from lefo.model.predictor import LefoPredictor, forward_numpy
from lefo.model.train import TrainConfig, train_side
from lefo.trace import Trace
from lefo.windows import WindowSpec

from conftest import random_trace

W = 4


def untrained(side, trace, target="residual", leader_sees_next=True, method="lefo"):
    torch.manual_seed(0)
    spec = WindowSpec(side, W, leader_sees_next)
    norm = Normaliser.fit(spec.build(trace.human, trace.robot), spec, target)
    net = build_network(spec.input_dim, output_dim(side, method), 2, 16, dropout=0.5)
    return LefoPredictor(spec, net, norm, method)


def allowed_rows(side, t, leader_sees_next=True):
    """Rows of (human, robot) a side may use to predict row t (windows.py)."""
    if side == "human" and leader_sees_next:
        return set(range(t - W + 1, t + 1)), set(range(t - W, t))
    return set(range(t - W, t)), set(range(t - W, t))


@pytest.mark.parametrize("side, sees_next", [("human", True), ("human", False), ("robot", True)])
@pytest.mark.parametrize("target", ["residual", "absolute"])
def test_no_input_from_beyond_what_a_player_may_see(side, sees_next, target):
    trace = random_trace()
    pred = untrained(side, trace, target, sees_next)
    base = pred.predict_series(trace)
    t = 60
    hum_ok, rob_ok = allowed_rows(side, t, sees_next)
    for which in ("human", "robot"):
        ok = hum_ok if which == "human" else rob_ok
        for row in range(t - W - 2, t + 3):
            h, r = trace.human.copy(), trace.robot.copy()
            (h if which == "human" else r)[row, :] += 0.5
            out = pred.predict_series(Trace(trace.time, h, r))
            changed = not np.array_equal(out[t], base[t])
            assert changed == (row in ok), f"{side} side, {which}[{row}] for target row {t}"


def test_numpy_forward_equals_torch_and_dropout_is_off():
    trace = random_trace()
    for side in ("human", "robot"):
        pred = untrained(side, trace)
        win = pred.spec.build(trace.human, trace.robot)
        a = pred.predict_batch(win.human, win.robot)
        b = forward_numpy(pred.export_arrays(), win.human, win.robot)
        # float32 layers: torch's and NumPy's sums round differently (torch's kernel and its order
        # can change with the threads it gets), by ~1e-7 of the outputs' scale; a wrong layer,
        # activation or dropout left on moves them by ~1e-2 of it
        np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6 * np.abs(b).max())
        np.testing.assert_array_equal(a, pred.predict_batch(win.human, win.robot))  # eval mode: deterministic
        arrays = pred.export_arrays()
        assert [w.shape for w in arrays["weights"]] == [(16, 2 * W * 9), (16, 16), (output_dim(side, "lefo"), 16)]
        assert arrays["mean_outputs"] == list(range(9)) and "ref" in arrays["rule"]


def test_nan_in_batch_names_row_and_feature():
    trace = random_trace()
    pred = untrained("robot", trace)
    win = pred.spec.build(trace.human, trace.robot)
    hw = win.human.copy()
    hw[7, 2, 4] = np.nan
    with pytest.raises(DataError, match=r"batch row 7.*velocity_y"):
        pred.predict_batch(hw, win.robot)


def test_constant_force_is_held_and_trains():
    trace = random_trace(400, force_zero=True)
    train, val, test = trace.split()
    cfg = TrainConfig(window=W, human_depth=2, robot_depth=2, width=16, max_iterations=2, eval_samples=200)
    for side in ("human", "robot"):
        pred = train_side(side, train, val, cfg, seed=1)
        assert pred.normaliser.out_constant[6:].all() and not pred.normaliser.out_constant[:6].any()
        out = pred.predict_series(test)
        assert np.all(out[W:, 6:] == 0.0)  # force: hold the (zero) last sample exactly
        assert np.isfinite(out[W:]).all()


def test_fit_through_the_predictor_interface():
    trace = random_trace(300, seed=2)
    train, val, _ = trace.split()
    cfg = TrainConfig(window=7, human_depth=2, robot_depth=2, width=8, max_iterations=1, eval_samples=100)
    pred = LefoPredictor(WindowSpec("robot", W), config=cfg.to_json(), seed=3).fit(train, val)
    assert pred.spec.window == W and pred.config["window"] == W  # the spec wins
    assert pred.network is not None and pred.history["best_iteration"] == 1
    std = pred.predict_std(*(lambda w: (w.human, w.robot))(pred.spec.build(trace.human, trace.robot)))
    assert std.shape == (len(trace) - W, 9) and np.all(std >= 0)


def test_bad_input():
    short = random_trace(W + 1)
    with pytest.raises(DataError, match="too short|at least"):
        train_side("human", short, None, TrainConfig(window=W, human_depth=1, width=4, max_iterations=1))
    with pytest.raises(ConfigError):
        LefoPredictor(WindowSpec("human", W)).predict_batch(np.zeros((1, W, 9)), np.zeros((1, W, 9)))
    with pytest.raises(ConfigError):
        TrainConfig(target="relative")
    with pytest.raises(ConfigError):
        LefoPredictor(WindowSpec("human", W), method="adam")
