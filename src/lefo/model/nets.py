"""The players' networks: fully connected ReLU stacks with He initialisation (paper, Sec. 3).

The human side (leader) uses 12 hidden layers, the robot side (follower) 8, each of 100
ReLU units; dropout after every hidden activation while training.
"""

from __future__ import annotations

import torch
from torch import nn

from ..errors import ConfigError

__all__ = ["build_network", "DEFAULT_DEPTH", "hidden_linears"]

#: The paper's depths: 12 fully connected layers on the human side, 8 on the robot side.
DEFAULT_DEPTH: dict[str, int] = {"human": 12, "robot": 8}


def build_network(input_dim: int, output_dim: int, depth: int, width: int = 100,
                  dropout: float = 0.1) -> nn.Sequential:
    """``depth`` hidden layers Linear → ReLU (→ Dropout), then an output Linear.

    Weights: He / Kaiming normal (fan_in, ReLU gain), i.e. variance 2 / fan_in; biases zero.
    Draws from torch's global generator: seed it (``torch.manual_seed``) for reproducibility.
    """
    for name, value, low in (("input_dim", input_dim, 1), ("output_dim", output_dim, 1),
                             ("depth", depth, 1), ("width", width, 1)):
        if not isinstance(value, int) or value < low:
            raise ConfigError(f"{name} must be an integer >= {low}; got {value!r}")
    if not (0.0 <= dropout < 1.0):
        raise ConfigError(f"dropout must be in [0, 1); got {dropout!r}")
    layers: list[nn.Module] = []
    fan_in = input_dim
    for _ in range(depth):
        layers.append(nn.Linear(fan_in, width))
        layers.append(nn.ReLU())
        if dropout > 0:
            layers.append(nn.Dropout(dropout))
        fan_in = width
    layers.append(nn.Linear(fan_in, output_dim))
    net = nn.Sequential(*layers)
    with torch.no_grad():
        for layer in net:
            if isinstance(layer, nn.Linear):
                # He et al. 2015: W ~ N(0, 2 / fan_in) keeps the activation variance constant.
                nn.init.kaiming_normal_(layer.weight, mode="fan_in", nonlinearity="relu")
                nn.init.zeros_(layer.bias)
    return net


def hidden_linears(net: nn.Sequential) -> list[nn.Linear]:
    """The Linear layers of a network in order (hidden layers, then the output layer)."""
    return [m for m in net if isinstance(m, nn.Linear)]
