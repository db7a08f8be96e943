"""Verification of the bound on known cases: an exactly quadratic loss, and a tiny network."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lefo.bound.hessian import lambda_max
from lefo.bound.online import OnlineConfig, OnlineUpdater
from lefo.bound.verify import BoundResult, segment_loss, segment_operator, taylor_terms, verify_online
from lefo.model.nets import build_network
from lefo.model.normalise import Normaliser
from lefo.model.predictor import LefoPredictor
from lefo.model.losses import output_dim
from lefo.trace import Trace
from lefo.windows import WindowSpec

from conftest import sine_lag_trace as synthetic_trace


def make_predictor(trace: Trace, side: str, method: str, depth: int | None, seed: int = 0) -> LefoPredictor:
    spec = WindowSpec(side, window=4)
    torch.manual_seed(seed)
    out = output_dim(side, method)
    if depth is None:  # a linear model: with MSE its loss is exactly quadratic in θ
        net = torch.nn.Sequential(torch.nn.Linear(spec.input_dim, out))
    else:
        net = build_network(spec.input_dim, out, depth=depth, width=16, dropout=0.1)
    train = trace.slice(0, len(trace) // 2)
    norm = Normaliser.fit(spec.build(train.human, train.robot), spec)
    return LefoPredictor(spec, network=net, normaliser=norm, method=method)


def test_quadratic_loss_second_order_is_exact_and_bound_holds_at_optimum():
    trace = synthetic_trace()
    pred = make_predictor(trace, "robot", "mse", depth=None)
    upd = OnlineUpdater(pred, OnlineConfig(segment_len=300, update_steps=5, batch_size=None, lr=0.05))
    prev = upd.prepare(trace.slice(0, 300))
    upd.commit(trace.slice(0, 300))
    # θ_{n−1} = the least-squares optimum of L_{n−1}: the first-order term vanishes (Eq. 27).
    x = np.c_[prev.x.double().numpy(), np.ones(len(prev))]
    sol, *_ = np.linalg.lstsq(x, prev.y.double().numpy(), rcond=None)
    lin = pred.network[0]
    with torch.no_grad():
        lin.weight.copy_(torch.from_numpy(sol[:-1].T))
        lin.bias.copy_(torch.from_numpy(sol[-1]))
    op = segment_operator(pred.network, upd.loss_fn, prev)
    top = lambda_max(op, tol=1e-12)
    theta0 = torch.nn.utils.parameters_to_vector(pred.network.parameters()).detach().double().numpy()
    data = upd.prepare(trace.slice(300, 600))
    upd.update_on(data)
    delta = torch.nn.utils.parameters_to_vector(pred.network.parameters()).detach().double().numpy() - theta0
    terms = taylor_terms(op, delta, top.value, op.loss, segment_loss(pred.network, upd.loss_fn, prev))
    # The expansion of a quadratic is exact: L = first + second; at the optimum first ≈ 0.
    assert terms["higher_order"] == pytest.approx(0.0, abs=1e-6 * abs(terms["actual"]))
    assert abs(terms["first_order"]) < 1e-4 * terms["second_order"]
    assert terms["actual"] == pytest.approx(terms["second_order"], rel=1e-4)
    assert 0 < terms["actual"] <= terms["bound"]


def test_quadratic_loss_along_trace_has_no_higher_order_terms():
    trace = synthetic_trace(seed=1)
    pred = make_predictor(trace, "human", "mse", depth=None, seed=1)
    upd = OnlineUpdater(pred, OnlineConfig(segment_len=200, update_steps=3, batch_size=None, lr=0.02))
    res = verify_online(upd, trace, tol=1e-10)
    scale = np.maximum(np.abs(res.actual), 1e-12)
    assert np.all(np.abs(res.higher_order) <= 1e-5 * scale + 1e-12)
    assert np.all(res.second_order <= res.bound * (1 + 1e-6) + 1e-15)  # Eq. 28, λ_max correct
    assert np.all(res.lambda_max > 0)  # MSE of a linear model: H = 2XᵀX/(m·9) is PSD


@pytest.mark.parametrize("side", ["human", "robot"])
def test_tiny_network_steps_are_finite_and_fraction_matches(side):
    trace = synthetic_trace(seed=2)
    pred = make_predictor(trace, side, "lefo", depth=2, seed=2)
    upd = OnlineUpdater(pred, OnlineConfig(segment_len=150, update_steps=4, batch_size=32, seed=3))
    res = verify_online(upd, trace.slice(600, 1200), tol=1e-8)
    assert res.n_steps == 600 // 150 - 1
    for key in ("actual", "first_order", "second_order", "bound", "lambda_max", "step_sq", "higher_order"):
        assert np.isfinite(res.arrays[key]).all(), key
    np.testing.assert_allclose(res.actual, res.first_order + res.second_order + res.higher_order, rtol=1e-9, atol=1e-15)
    assert res.fraction_held == pytest.approx(np.mean(res.actual <= res.bound))
    assert [r == "held" for r in res.reasons] == list(res.holds)
    assert np.all(res.second_order <= res.bound + 1e-6 * np.abs(res.bound) + 1e-15)
    assert res.spectrum["1"]["lambda_min"]["value"] <= res.spectrum["1"]["lambda_max"]["value"]
    back = BoundResult.from_json(res.to_json())
    assert json.dumps(back.summary()) == json.dumps(res.summary())  # NaN-safe comparison
