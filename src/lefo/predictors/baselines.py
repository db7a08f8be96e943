"""The trivial baselines every accuracy must be shown beside: hold, extrapolation, Kalman.

Each predicts the target side's next sample s[t] (the other side's signal) from that side's
own past samples s[t-w] … s[t-1] alone, feature by feature; the predicting side's own
signal is not used. At 1 kHz these are strong one step ahead (data-and-metrics.md).

- :class:`HoldLast` (``hold``): zero-order hold, ŝ[t] = s[t-1], what a receiver does today.
- :class:`LinearExtrapolation` (``extrapolation``): the least-squares line through the last
  L samples, evaluated one step on; L = 2 is the two-point rule ŝ[t] = 2 s[t-1] − s[t-2].
- :class:`KalmanCV` (``kalman``): a constant-velocity Kalman filter per feature run over the
  window, its noise ratio fitted on the training part.
"""

from __future__ import annotations

import logging

import numpy as np

from ..conceal.k_linear import linear_kernel
from ..conceal.kernel import ConcealKernel, hold_kernel
from ..errors import ConfigError, DataError
from ..features import FEATURES, N_FEATURES
from ..trace import Trace
from ..windows import WindowSpec
from .base import Predictor

__all__ = ["HoldLast", "LinearExtrapolation", "KalmanCV", "target_window"]

logger = logging.getLogger(__name__)


def target_window(spec: WindowSpec, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
    """(m, w, 9) past samples of ``spec.target_side`` (rows t-w … t-1), shape-checked."""
    win = np.asarray(robot_win if spec.target_side == "robot" else human_win, dtype=np.float64)
    if win.ndim != 3 or win.shape[1] != spec.window or win.shape[2] != N_FEATURES:
        raise DataError(
            f"{spec.target_side} window must have shape (m, {spec.window}, {N_FEATURES}) for a "
            f"window of {spec.window}; got {win.shape}"
        )
    return win


def _check_train(pred: Predictor, train: Trace) -> None:
    if not isinstance(train, Trace):
        raise DataError(f"{pred.name}.fit needs a lefo.trace.Trace; got {type(train).__name__}")
    train.require_length(pred.spec.window + 1, f"fitting {pred.name} with a window of {pred.spec.window}")


class HoldLast(Predictor):
    """Zero-order hold: the newest target-side sample, ŝ[t] = s[t-1]."""

    name = "hold"

    def fit(self, train: Trace, val: Trace | None = None) -> "HoldLast":
        _check_train(self, train)
        return self

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        return target_window(self.spec, human_win, robot_win)[:, -1, :].copy()

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        """The concealer kernel: zero-order hold (:mod:`lefo.conceal.kernel`)."""
        return hold_kernel(self.side, lo, hi)


def extrapolation_weights(length: int) -> np.ndarray:
    """(length,) weights w with ŝ[t] = Σ_j w_j s[t-length+j]: the LS line through the samples at t."""
    tau = np.arange(length, dtype=np.float64)  # sample times t-L … t-1, shifted to 0 … L-1
    centred = tau - tau.mean()
    # ŝ(L) = mean(s) + slope·(L − τ̄), slope = Σ (τ_j − τ̄) s_j / Σ (τ_j − τ̄)²
    return 1.0 / length + (length - tau.mean()) * centred / (centred**2).sum()


class LinearExtrapolation(Predictor):
    """Linear extrapolation from the last ``fit_window`` samples (2: the two-point rule).

    Args:
        spec: the window; ``fit_window`` must not exceed ``spec.window``.
        fit_window: samples the line is fitted to by least squares (>= 2).
    """

    name = "extrapolation"

    def __init__(self, spec: WindowSpec, fit_window: int = 2) -> None:
        super().__init__(spec)
        if not isinstance(fit_window, (int, np.integer)) or not 2 <= fit_window <= spec.window:
            raise ConfigError(
                f"fit_window must be an integer from 2 to the window length {spec.window}; got {fit_window!r}"
            )
        self.fit_window = int(fit_window)
        self._weights = extrapolation_weights(self.fit_window)

    def fit(self, train: Trace, val: Trace | None = None) -> "LinearExtrapolation":
        _check_train(self, train)
        return self

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        win = target_window(self.spec, human_win, robot_win)[:, -self.fit_window:, :]  # (m, L, 9)
        return np.einsum("l,mlf->mf", self._weights, win)

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        """The concealer kernel: these weights rolled forward (:mod:`lefo.conceal.k_linear`)."""
        return linear_kernel(self, lo, hi)


#: Process-to-measurement noise ratios q / r tried when fitting :class:`KalmanCV`.
DEFAULT_RATIOS: np.ndarray = np.logspace(-8, 4, 49)

# Constant-velocity model, one step = one sample: state x = [value, rate per sample].
_F = np.array([[1.0, 1.0], [0.0, 1.0]])
# Q for white-noise acceleration of unit intensity over one step (q multiplies it).
_Q0 = np.array([[1.0 / 3.0, 0.5], [0.5, 1.0]])


class KalmanCV(Predictor):
    """Constant-velocity Kalman filter per feature, run over the target side's window.

    Model per feature (one step = one sample, the rate is in units per sample):
    x = [s, ṡ], x[t] = F x[t-1] + w, w ~ N(0, Q), Q = q·[[1/3, 1/2], [1/2, 1]]; z[t] = H x[t] + v,
    H = [1, 0], v ~ N(0, r). Each prediction starts from the window's first two samples
    (x = [s₁, s₁ − s₀], P = r·[[1, 1], [1, 2]]: the posterior of those two measurements),
    filters the rest and predicts one step on: ŝ[t] = H F x. The gains depend only on the ratio
    λ = q / r, and P does not depend on the data, so one P serves all m windows.

    Fitting (training part only): for every λ in ``ratios`` the filter predicts the training
    windows; λ is the one that maximises the Gaussian likelihood of the one-step errors with r
    concentrated out, r̂ = mean(e²) / S₁ (S₁ = the predictive variance in units of r, the same for
    every window), which leaves −m/2·(ln mean(e²) + 1): the λ of least mean squared error.

    Args:
        spec: the window. A longer one than the paper's 10 is allowed; on simulated traces
            (tapping, 30 s) a window of 30 gave the same errors as 10 (measured), so the
            registry's default spec is kept.
        ratios: candidate λ = q / r (positive).
        max_fit_windows: at most this many training windows, evenly spaced, are used to fit.

    Learned: ``ratio_`` (9,) λ, ``r_`` (9,) measurement noise variance, ``q_`` (9,) process noise
    intensity (feature units², per sample), ``fit_mse_`` (9,) training one-step MSE.
    """

    name = "kalman"

    def __init__(self, spec: WindowSpec, ratios: np.ndarray | None = None, max_fit_windows: int = 20000) -> None:
        super().__init__(spec)
        if spec.window < 2:
            raise ConfigError(f"KalmanCV needs a window of at least 2 samples; got {spec.window}")
        self.ratios = DEFAULT_RATIOS if ratios is None else np.asarray(ratios, dtype=np.float64)
        if self.ratios.ndim != 1 or self.ratios.size == 0 or not np.all(self.ratios > 0):
            raise ConfigError(f"ratios must be a non-empty 1-D array of positive q/r values; got {ratios!r}")
        if not isinstance(max_fit_windows, (int, np.integer)) or max_fit_windows < 1:
            raise ConfigError(f"max_fit_windows must be an integer >= 1; got {max_fit_windows!r}")
        self.max_fit_windows = int(max_fit_windows)

    @staticmethod
    def filter_windows(win: np.ndarray, ratio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Run the filter over (m, w, d) windows with per-feature λ (d,), in units of r = 1.

        Returns the (m, d) one-step predictions and the (d,) predictive variance S₁ of the
        next sample (in units of r).
        """
        m, w, d = win.shape
        lam = np.broadcast_to(np.asarray(ratio, dtype=np.float64), (d,))
        Q = lam[:, None, None] * _Q0  # (d, 2, 2)
        # Initial state from the first two samples: x = [s₁, s₁ − s₀]
        x = np.stack([win[:, 1, :], win[:, 1, :] - win[:, 0, :]], axis=-1)  # (m, d, 2)
        # P = R·[[1, 1], [1, 2]] (covariance of [s₁, s₁ − s₀] under measurement noise), R = 1
        P = np.broadcast_to(np.array([[1.0, 1.0], [1.0, 2.0]]), (d, 2, 2)).copy()
        for j in range(2, w):
            # x⁻ = F x
            x = x @ _F.T
            # P⁻ = F P Fᵀ + Q
            P = _F @ P @ _F.T + Q
            # S = H P⁻ Hᵀ + R
            S = P[:, 0, 0] + 1.0  # (d,)
            # K = P⁻ Hᵀ S⁻¹
            K = P[:, :, 0] / S[:, None]  # (d, 2)
            # ν = z − H x⁻ ; x = x⁻ + K ν
            nu = win[:, j, :] - x[..., 0]  # (m, d)
            x = x + K[None, :, :] * nu[..., None]
            # P = (I − K H) P⁻
            P = P - K[:, :, None] * P[:, None, 0, :]
        # One step on: x⁻ = F x, ŝ = H x⁻, S₁ = H (F P Fᵀ + Q) Hᵀ + R
        pred = x[..., 0] + x[..., 1]
        S1 = (_F @ P @ _F.T + Q)[:, 0, 0] + 1.0
        return pred, S1

    def weights(self, ratio: np.ndarray) -> np.ndarray:
        """(w, g) window weights of the filter for each of g ratios: ŝ[t] = Σ_j W[j] s[t-w+j].

        The filter is linear in the measurements and its gains do not depend on them, so its
        prediction is a fixed weighted sum of the window: W is the filter's output for the
        unit impulses (tested against :meth:`filter_windows`).
        """
        return self._impulse_response(ratio)[0]

    def _impulse_response(self, ratio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        ratio = np.atleast_1d(np.asarray(ratio, dtype=np.float64))
        w = self.spec.window
        impulses = np.broadcast_to(np.eye(w)[:, :, None], (w, w, ratio.size))  # (w, w, g)
        return self.filter_windows(np.ascontiguousarray(impulses), ratio)

    def fit(self, train: Trace, val: Trace | None = None) -> "KalmanCV":
        _check_train(self, train)
        win = self.spec.build_trace(train)
        past, target = win.target_window, win.target  # (m, w, 9), (m, 9)
        if len(win) > self.max_fit_windows:
            pick = np.linspace(0, len(win) - 1, self.max_fit_windows).round().astype(int)
            past, target = past[pick], target[pick]
        weights, s1 = self._impulse_response(self.ratios)  # (w, g) window weights, (g,) S₁
        sq = np.zeros((N_FEATURES, self.ratios.size))
        for a in range(0, len(past), 4096):  # blocks of windows bound the memory
            block = np.ascontiguousarray(past[a:a + 4096].transpose(0, 2, 1))  # (b, 9, w)
            pred = block @ weights  # (b, 9, g): every ratio's prediction at once
            sq += ((pred - target[a:a + 4096, :, None]) ** 2).sum(axis=0)
        mse = sq.T / len(past)  # (g, 9)
        best = mse.argmin(axis=0)  # (9,) λ of the largest concentrated likelihood = least MSE
        cols = np.arange(N_FEATURES)
        self.ratio_ = self.ratios[best]
        self.fit_mse_ = mse[best, cols]
        # r̂ = mean(e²) / S₁, q = λ r̂
        self.r_ = self.fit_mse_ / s1[best]
        self.q_ = self.ratio_ * self.r_
        edge = (best == 0) | (best == self.ratios.size - 1)
        for j in np.flatnonzero(edge & (self.fit_mse_ > 0)):
            logger.info("kalman (%s side): %s chose the edge ratio %.3g of the grid", self.side, FEATURES[j], self.ratio_[j])
        return self

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        if not hasattr(self, "ratio_"):
            raise ConfigError("KalmanCV is not fitted: call fit(train) first")
        pred, _ = self.filter_windows(target_window(self.spec, human_win, robot_win), self.ratio_)
        return pred

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        """The concealer kernel: the filter's FIR window weights rolled forward (:mod:`lefo.conceal.k_linear`)."""
        if not hasattr(self, "ratio_"):
            raise ConfigError("KalmanCV is not fitted: call fit(train) first")
        return linear_kernel(self, lo, hi)
