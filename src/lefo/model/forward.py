"""The forward pass of a LeFo network, exactly, shared by the PyTorch and the NumPy paths:

    ref  = newest target-side sample (row t−1) if target == "residual" else 0      # (m, 9)
    x    = flatten(human_win, robot_win) − tile(ref)                               # (m, (hr+rr)·9)
    z    = (x − in_mean) / in_std
    y    = net(z)[:, :9]           # ReLU MLP; outputs 0..8 are the mean (9..17: log-variance, follower only)
    pred = ref + y · out_scale + out_mean      # physical units; out_scale = out_std, 0 for targets constant in training

:func:`preprocess` and :func:`postprocess` are the two ends (training prepares its tensors with
:func:`preprocess` too); :func:`forward_numpy` is the whole pass with NumPy only, for a lean runtime.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..errors import DataError
from ..features import FEATURES, N_FEATURES
from ..windows import WindowSpec
from .normalise import Normaliser, reference

__all__ = ["preprocess", "postprocess", "forward_numpy", "PREPROCESSING_RULE"]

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
