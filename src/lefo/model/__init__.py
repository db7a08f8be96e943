"""LeFo itself: the players' networks, their utilities, the game (Algorithm 1), training
and checkpoints.

- :mod:`~lefo.model.nets`: ``build_network`` (ReLU MLP, He init);
- :mod:`~lefo.model.losses`: the follower's Gaussian KL, the leader's differentiable MI, ``side_loss``;
- :mod:`~lefo.model.normalise`: training-part statistics, residual / absolute targets;
- :mod:`~lefo.model.predictor`: ``LefoPredictor`` and the NumPy forward pass;
- :mod:`~lefo.model.trainer`, :mod:`~lefo.model.game`, :mod:`~lefo.model.train`: SGD per
  player, the MiniMax game, ``TrainConfig`` / ``train_pair``;
- :mod:`~lefo.model.checkpoint`: safetensors + JSON.
"""

from __future__ import annotations

from .checkpoint import load_checkpoint, save_checkpoint
from .nets import build_network
from .predictor import LefoPredictor, forward_numpy, preprocess
from .train import TrainConfig, TrainResult, prepare_side, train_pair, train_side

__all__ = [
    "build_network", "LefoPredictor", "preprocess", "forward_numpy", "TrainConfig", "TrainResult",
    "prepare_side", "train_pair", "train_side", "save_checkpoint", "load_checkpoint",
]
