"""The online (segment-by-segment) predictor mode: carried windows, causality, validation."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lefo.bound.online import OnlineConfig, OnlineUpdater
from lefo.errors import ConfigError
from lefo.model.train import prepare_side

from test_bound_verify import make_predictor, synthetic_trace


def test_segment_windows_straddle_the_boundary_like_one_contiguous_trace():
    trace = synthetic_trace(seed=3, n=900)
    pred = make_predictor(trace, "human", "lefo", depth=2, seed=3)
    upd = OnlineUpdater(pred, OnlineConfig(segment_len=300))
    first = upd.prepare(trace.slice(0, 300))
    assert len(first) == 300 - pred.spec.window  # no history before the stream starts
    upd.commit(trace.slice(0, 300))
    second = upd.prepare(trace.slice(300, 600))
    x, y = prepare_side(trace.slice(300 - pred.spec.window, 600), pred.spec, pred.normaliser)
    assert len(second) == 300 and np.array_equal(second.index, np.arange(300))
    torch.testing.assert_close(second.x, x, rtol=0, atol=0)
    torch.testing.assert_close(second.y, y, rtol=0, atol=0)


def test_update_moves_weights_and_lowers_the_segment_loss():
    trace = synthetic_trace(seed=5, n=900)
    pred = make_predictor(trace, "robot", "mse", depth=2, seed=5)
    upd = OnlineUpdater(pred, OnlineConfig(segment_len=300, update_steps=40, batch_size=None, lr=0.01, dropout=False))
    seg = trace.slice(0, 300)
    data = upd.prepare(seg)
    with torch.no_grad():
        before = float(upd.loss_fn(pred.network.eval()(data.x), data.y))
    upd.update(seg)
    with torch.no_grad():
        after = float(upd.loss_fn(pred.network.eval()(data.x), data.y))
    assert after < before
    assert upd.segments_seen_ == 1


@pytest.mark.parametrize("kwargs", [{"segment_len": 0}, {"update_steps": 0}, {"lr": 0.0}, {"momentum": 1.0},
                                    {"batch_size": 1}, {"grad_clip": 0.0}])
def test_online_config_rejects_bad_values(kwargs):
    with pytest.raises(ConfigError):
        OnlineConfig(**kwargs)


def test_adapt_series_is_causal_and_changes_weights():
    trace = synthetic_trace(seed=4, n=900)
    pred = make_predictor(trace, "robot", "lefo", depth=2, seed=4)
    before = torch.nn.utils.parameters_to_vector(pred.network.parameters()).detach().clone()
    static = pred.predict_series(trace.slice(0, 300))
    upd = OnlineUpdater(pred, OnlineConfig(segment_len=300, update_steps=3))
    out = upd.adapt_series(trace)
    # The first segment is predicted with θ_0, before any update.
    np.testing.assert_allclose(out[:300], static, rtol=1e-6, atol=1e-9)
    assert np.isnan(out[:4]).all() and np.isfinite(out[4:]).all()
    after = torch.nn.utils.parameters_to_vector(pred.network.parameters()).detach()
    assert not torch.equal(before, after)
    assert upd.segments_seen_ == 3
