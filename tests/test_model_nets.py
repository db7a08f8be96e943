"""The players' networks: the paper's layer counts, He initialisation, argument checks."""

import numpy as np
import pytest
import torch
from torch import nn

from lefo.errors import ConfigError
from lefo.model.nets import DEFAULT_DEPTH, build_network, hidden_linears
from lefo.model.config import TrainConfig


@pytest.mark.parametrize("side, depth", [("human", 12), ("robot", 8)])
def test_default_layer_counts(side, depth):
    cfg = TrainConfig()
    assert cfg.depth(side) == depth == DEFAULT_DEPTH[side]
    net = build_network(cfg.spec(side).input_dim, 9, cfg.depth(side), cfg.width, dropout=0.1)
    linears = hidden_linears(net)
    assert len(linears) == depth + 1  # hidden layers + output layer
    assert sum(isinstance(m, nn.ReLU) for m in net) == depth
    assert sum(isinstance(m, nn.Dropout) for m in net) == depth
    assert all(layer.out_features == 100 for layer in linears[:-1])
    assert linears[0].in_features == 2 * 10 * 9 and linears[-1].out_features == 9
    # order: Linear, ReLU, Dropout per hidden layer, then the output Linear
    assert isinstance(net[0], nn.Linear) and isinstance(net[1], nn.ReLU) and isinstance(net[2], nn.Dropout)
    assert isinstance(net[-1], nn.Linear)


def test_he_init_variance_and_zero_bias():
    torch.manual_seed(0)
    net = build_network(180, 9, 12, 100, dropout=0.0)
    for layer in hidden_linears(net):
        w = layer.weight.detach().numpy()
        expected = 2.0 / layer.in_features
        # sampling error of a variance from N weights ~ sqrt(2/N); ≥ 900 weights per layer
        assert abs(w.var() / expected - 1) < 5 * np.sqrt(2 / w.size)
        assert abs(w.mean()) < 5 * np.sqrt(expected / w.size)
        assert np.all(layer.bias.detach().numpy() == 0)


def test_activation_scale_is_kept_through_depth():
    # He init's purpose: the mean squared activation neither explodes nor vanishes with depth
    torch.manual_seed(1)
    net = build_network(100, 9, 12, 100, dropout=0.0)
    x = torch.randn(4000, 100)
    h, sq = x, []
    with torch.no_grad():
        for m in net[:-1]:
            h = m(h)
            if isinstance(m, nn.ReLU):
                sq.append(float((h ** 2).mean()))
    assert 0.3 < sq[-1] / sq[0] < 3.0


@pytest.mark.parametrize("kwargs", [dict(depth=0), dict(width=0), dict(dropout=1.0), dict(input_dim=0)])
def test_bad_arguments(kwargs):
    args = dict(input_dim=10, output_dim=9, depth=2, width=8, dropout=0.1) | kwargs
    with pytest.raises(ConfigError):
        build_network(**args)
