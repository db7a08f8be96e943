"""LeFo itself: the players' networks, their utilities, the game (Algorithm 1), training
and checkpoints.

- :mod:`~lefo.model.nets`: ``build_network`` (ReLU MLP, He init);
- :mod:`~lefo.model.losses`: the follower's Gaussian KL, the leader's differentiable MI, ``side_loss``;
- :mod:`~lefo.model.normalise`: training-part statistics, residual / absolute targets;
- :mod:`~lefo.model.forward`: the forward pass (``preprocess``, ``postprocess``, NumPy only);
- :mod:`~lefo.model.predictor`: ``LefoPredictor``;
- :mod:`~lefo.model.config`: ``TrainConfig`` (imported by everything below, importing none of it);
- :mod:`~lefo.model.trainer`, :mod:`~lefo.model.game`, :mod:`~lefo.model.train`: one side's
  tensors and SGD step (the one training step and schedule), the MiniMax game, ``train_pair``;
- :mod:`~lefo.model.checkpoint`: safetensors + JSON.
"""

from __future__ import annotations

from .checkpoint import load_checkpoint, save_checkpoint
from .nets import build_network
from .config import TrainConfig
from .forward import forward_numpy, preprocess
from .predictor import LefoPredictor
from .train import TrainResult, train_pair, train_side
from .trainer import prepare_side

__all__ = [
    "build_network", "LefoPredictor", "preprocess", "forward_numpy", "TrainConfig", "TrainResult",
    "prepare_side", "train_pair", "train_side", "save_checkpoint", "load_checkpoint",
]
