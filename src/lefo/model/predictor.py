"""A trained LeFo network of one side behind the common :class:`~lefo.predictors.base.Predictor`
interface, plus the NumPy-only forward pass a lean runtime can use.

The forward pass, exactly (shared by PyTorch and NumPy paths through :func:`preprocess`):

    ref  = newest target-side sample (row t−1) if target == "residual" else 0      # (m, 9)
    x    = flatten(human_win, robot_win) − tile(ref)                               # (m, (hr+rr)·9)
    z    = (x − in_mean) / in_std
    y    = net(z)[:, :9]           # ReLU MLP; outputs 0..8 are the mean (9..17: log-variance, follower only)
    pred = ref + y · out_scale + out_mean      # physical units; out_scale = out_std, 0 for targets constant in training
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
import torch

from ..conceal.k_lean import lean_kernel
from ..conceal.kernel import ConcealKernel
from ..errors import ConfigError, DataError
from ..features import FEATURES, N_FEATURES
from ..predictors.base import Predictor
from ..realtime.lean import LeanModel
from ..trace import Trace
from ..windows import WindowSpec
from .losses import LOG_VAR_RANGE
from .nets import hidden_linears
from .normalise import Normaliser, reference

__all__ = ["LefoPredictor", "preprocess", "postprocess", "forward_numpy", "PREPROCESSING_RULE"]

log = logging.getLogger(__name__)

PREPROCESSING_RULE = (
    "ref = robot_win[:, -1] (human side) or human_win[:, -1] (robot side) if target == 'residual' "
    "else 0; x = concat(human_win.reshape(m, -1), robot_win.reshape(m, -1)) - tile(ref, rows); "
    "z = (x - in_mean) / in_std; h = relu(W_i h + b_i) for every hidden layer, y = W_out h + b_out; "
    "pred = ref + y[:, :9] * out_scale + out_mean (out_scale = out_std, 0 for targets constant in training)"
)


def _check_windows(human_win: np.ndarray, robot_win: np.ndarray, spec: WindowSpec) -> None:
    for name, win, rows in (("human_win", human_win, spec.human_rows), ("robot_win", robot_win, spec.robot_rows)):
        if win.ndim != 3 or win.shape[1:] != (rows, N_FEATURES):
            raise DataError(f"{name} must have shape (m, {rows}, {N_FEATURES}); got {win.shape}")
        bad = ~np.isfinite(win)
        if bad.any():
            row, step, col = np.argwhere(bad)[0]
            raise DataError(
                f"{name} of the {spec.side} side holds {win[row, step, col]!r} at batch row {row}, "
                f"window step {step}, feature {FEATURES[col]}; predictions need finite inputs "
                "(conceal or interpolate the lost sample first)"
            )
    if human_win.shape[0] != robot_win.shape[0]:
        raise DataError(f"human_win and robot_win have {human_win.shape[0]} and {robot_win.shape[0]} rows; they must match")


def preprocess(human_win: np.ndarray, robot_win: np.ndarray, spec: WindowSpec,
               normaliser: Normaliser) -> tuple[np.ndarray, np.ndarray]:
    """Windows (m, rows, 9) → normalised inputs z (m, input_dim) float32 and ref (m, 9) float64."""
    human_win = np.asarray(human_win, dtype=np.float64)
    robot_win = np.asarray(robot_win, dtype=np.float64)
    _check_windows(human_win, robot_win, spec)
    ref = reference(human_win, robot_win, spec.target_side, normaliser.target)
    rows = spec.human_rows + spec.robot_rows
    x = spec.flatten(human_win, robot_win) - np.tile(ref, rows)  # (m, rows·9)
    z = (x - normaliser.in_mean) / normaliser.in_std
    return z.astype(np.float32), ref


def postprocess(y: np.ndarray, ref: np.ndarray, normaliser: Normaliser) -> np.ndarray:
    """Network mean outputs (m, 9) in normalised units → predictions in physical units."""
    return ref + np.asarray(y[:, :N_FEATURES], dtype=np.float64) * normaliser.out_scale + normaliser.out_mean


def forward_numpy(arrays: dict[str, Any], human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
    """The whole prediction from :meth:`LefoPredictor.export_arrays` with NumPy only (m, 9)."""
    spec = WindowSpec(arrays["side"], int(arrays["window"]), bool(arrays["leader_sees_next"]))
    norm = Normaliser(arrays["in_mean"], arrays["in_std"], arrays["out_mean"], arrays["out_std"], arrays["target"],
                      np.asarray(arrays["out_scale"]) == 0)
    h, ref = preprocess(human_win, robot_win, spec, norm)
    weights, biases = arrays["weights"], arrays["biases"]
    for i, (w, b) in enumerate(zip(weights, biases)):
        h = h @ w.T + b
        if i < len(weights) - 1:
            h = np.maximum(h, 0.0)
    return postprocess(h, ref, norm)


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
        if method not in ("lefo", "mse"):
            raise ConfigError(f"method must be 'lefo' or 'mse'; got {method!r}")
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
        import dataclasses

        from .train import TrainConfig, train_side

        config = TrainConfig.from_json(self.config) if self.config else TrainConfig()
        # the predictor's own window spec wins over the config's
        config = dataclasses.replace(config, window=self.spec.window, leader_sees_next=self.spec.leader_sees_next)
        fitted = train_side(self.side, train, val, config, seed=self.seed or 0, method=self.method)
        self.network, self.normaliser = fitted.network, fitted.normaliser
        self.config, self.history = fitted.config, fitted.history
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
