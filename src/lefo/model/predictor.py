"""A trained LeFo network of one side behind the common :class:`~lefo.predictors.base.Predictor`
interface (its forward pass: :mod:`lefo.model.forward`)."""

from __future__ import annotations

import dataclasses
import logging
from typing import Any

import numpy as np
import torch

from ..conceal.k_lean import lean_kernel
from ..conceal.kernel import ConcealKernel
from ..errors import ConfigError
from ..features import FEATURES, N_FEATURES
from ..predictors.base import Predictor
from ..realtime.lean import LeanModel
from ..trace import Trace
from ..windows import WindowSpec
from .config import TrainConfig
from .forward import PREPROCESSING_RULE, forward_numpy, postprocess, preprocess
from .game import METHODS, play
from .losses import LOG_VAR_RANGE
from .nets import hidden_linears
from .normalise import Normaliser

__all__ = ["LefoPredictor", "preprocess", "postprocess", "forward_numpy", "PREPROCESSING_RULE"]  # the last four: forward.py

log = logging.getLogger(__name__)

class LefoPredictor(Predictor):
    """One side's trained network with its normalisation.

    Args:
        spec: the windows this side sees.
        network: the trained ``torch.nn.Sequential`` (``None`` until :meth:`fit`).
        normaliser: training-part statistics (``None`` until :meth:`fit`).
        method: ``"lefo"`` (game-trained) or ``"mse"`` (the ablation); also the table name.
        config: the training configuration as a JSON dict (kept in checkpoints).
        history: per-iteration training history (kept in checkpoints).
        seed: the training seed.
    """

    def __init__(self, spec: WindowSpec, network: torch.nn.Sequential | None = None,
                 normaliser: Normaliser | None = None, method: str = "lefo",
                 config: dict[str, Any] | None = None, history: dict[str, Any] | None = None,
                 seed: int | None = None) -> None:
        super().__init__(spec)
        if method not in METHODS:
            raise ConfigError(f"method must be one of {METHODS}; got {method!r}")
        self.network = network
        self.normaliser = normaliser
        self.method = method
        self.name = method
        self.config = dict(config or {})
        self.history = dict(history or {})
        self.seed = seed

    def fit(self, train: Trace, val: Trace | None = None) -> "LefoPredictor":
        """Train this side alone with its own utility (KL for the robot side, MI for the
        human side; the players' utilities are separable, so this equals its part of the game)."""
        config = TrainConfig.from_json(self.config) if self.config else TrainConfig()
        # the predictor's own window spec wins over the config's
        config = dataclasses.replace(config, window=self.spec.window, leader_sees_next=self.spec.leader_sees_next)
        players, history = play((self.side,), train, val, config, self.seed or 0, self.method)
        _, self.normaliser, self.network = players[self.side]
        self.config, self.history = config.to_json(), history
        return self

    def _require_fitted(self) -> tuple[torch.nn.Sequential, Normaliser]:
        if self.network is None or self.normaliser is None:
            raise ConfigError(f"the {self.side}-side LefoPredictor is not trained: call fit() or load a checkpoint")
        return self.network, self.normaliser

    def _forward(self, human_win: np.ndarray, robot_win: np.ndarray) -> tuple[np.ndarray, np.ndarray, Normaliser]:
        net, norm = self._require_fitted()
        z, ref = preprocess(human_win, robot_win, self.spec, norm)
        net.eval()
        with torch.no_grad():
            out = net(torch.from_numpy(z)).numpy()
        return out, ref, norm

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """(m, 9) predictions in physical units (eval mode, no gradient)."""
        out, ref, norm = self._forward(human_win, robot_win)
        return postprocess(out, ref, norm)

    def predict_std(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """(m, 9) the follower's predicted standard deviation in physical units (LeFo robot side only)."""
        out, _, norm = self._forward(human_win, robot_win)
        if out.shape[1] != 2 * N_FEATURES:
            raise ConfigError(f"the {self.method} {self.side}-side network predicts a mean only, not a distribution")
        log_var = np.clip(out[:, N_FEATURES:], *LOG_VAR_RANGE)
        return np.exp(0.5 * log_var) * norm.out_scale

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        """The concealer kernel: this network on the lean kernel, rolled forward (:mod:`lefo.conceal.k_lean`)."""
        return lean_kernel(LeanModel.from_predictor(self), lo, hi, name=self.method)

    def export_arrays(self) -> dict[str, Any]:
        """Everything a NumPy-only forward pass needs (see :func:`forward_numpy`, ``rule``)."""
        net, norm = self._require_fitted()
        linears = hidden_linears(net)
        return {
            "weights": [layer.weight.detach().numpy().astype(np.float32) for layer in linears],  # (out, in)
            "biases": [layer.bias.detach().numpy().astype(np.float32) for layer in linears],
            "activation": "relu",
            "in_mean": norm.in_mean.copy(), "in_std": norm.in_std.copy(),
            "out_mean": norm.out_mean.copy(), "out_std": norm.out_std.copy(), "out_scale": norm.out_scale,
            "target": norm.target,
            "mean_outputs": list(range(N_FEATURES)),
            "side": self.side, "window": self.spec.window, "leader_sees_next": self.spec.leader_sees_next,
            "features": list(FEATURES),
            "rule": PREPROCESSING_RULE,
        }
