"""The one interface every predictor implements: baselines, VAR, and the LeFo networks.

A predictor belongs to one side (``spec.side``) and predicts the other side's next sample
from the windows :class:`~lefo.windows.WindowSpec` allows. Subclasses implement
``fit`` and ``predict_batch``; this base class turns them into whole-trace predictions at
any horizon by rolling the predictor forward on its own outputs.

Horizon H, target row t: the target side's samples are known up to row t-H (the ones after
it are lost in transit and replaced by the predictor's own outputs for t-H+1 … t-1); the
predicting side's own samples are local and stay true (the human side keeps seeing its own
next move when ``leader_sees_next``). H = 1 is the paper's one-step prediction.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import TYPE_CHECKING

import numpy as np

from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..trace import Trace
from ..windows import WindowSpec

if TYPE_CHECKING:  # the kernel module compiles numba code; the base class only names its type
    from ..conceal.kernel import ConcealKernel

__all__ = ["Predictor"]


class Predictor(ABC):
    """Base class. ``name`` is the method's short name used in tables (``hold``, ``lefo`` …)."""

    name: str = "predictor"

    def __init__(self, spec: WindowSpec) -> None:
        self.spec = spec

    # --- to implement -------------------------------------------------------------------
    @abstractmethod
    def fit(self, train: Trace, val: Trace | None = None) -> "Predictor":
        """Learn from the training part (and, where useful, the validation part); return self."""

    @abstractmethod
    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """(m, 9) predictions of the target side's next sample from (m, rows, 9) windows."""

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> "ConcealKernel":
        """This predictor's streaming / closed-loop form (a :class:`~lefo.conceal.kernel.ConcealKernel`).

        ``lo`` / ``hi`` (9,) are the envelope its concealment is clipped to (None: unguarded).
        Each method that can conceal in a running system overrides this.
        """
        raise ConfigError(
            f"method {self.name!r} ({type(self).__name__}) has no streaming form (kernel()) yet, so it "
            "cannot conceal in the closed loop, the replay or a live session; choose another --methods entry"
        )

    # --- provided -----------------------------------------------------------------------
    @property
    def side(self) -> str:
        return self.spec.side

    def predict_series(self, trace: Trace, horizon: int = 1) -> np.ndarray:
        """(n, 9) predictions of ``trace``'s target side; rows without enough history are NaN."""
        if not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ConfigError(f"horizon must be an integer >= 1; got {horizon!r}")
        spec = self.spec
        n = len(trace)
        first = spec.first_target + horizon - 1
        trace.require_length(first + 1, f"prediction at horizon {horizon} with a window of {spec.window}")
        out = np.full((n, N_FEATURES), np.nan)
        win = spec.build(trace.human, trace.robot)  # rows t = w … n-1
        if horizon == 1:
            out[win.index] = self._checked(self.predict_batch(win.human, win.robot), len(win))
            return out
        # Rollout: start rows c = t - H, for all t = first … n-1 at once (vectorised over t).
        w = spec.window
        starts = np.arange(first - horizon, n - horizon)  # c
        preds = np.empty((starts.size, horizon, N_FEATURES))
        for j in range(1, horizon + 1):
            t = starts + j  # the row predicted at this step
            rows = win.index.searchsorted(t)  # windows for target row t
            hw = win.human[rows].copy()
            rw = win.robot[rows].copy()
            tw = hw if spec.target_side == "human" else rw
            k = min(j - 1, w)  # how many of the newest target rows are our own outputs
            if k:
                tw[:, w - k:, :] = preds[:, j - 1 - k:j - 1, :]
            preds[:, j - 1, :] = self._checked(self.predict_batch(hw, rw), starts.size)
        out[starts + horizon] = preds[:, -1, :]
        return out

    def _checked(self, pred: np.ndarray, m: int) -> np.ndarray:
        pred = np.asarray(pred, dtype=np.float64)
        if pred.shape != (m, N_FEATURES):
            raise AssertionError(f"{type(self).__name__}.predict_batch returned {pred.shape}, expected {(m, N_FEATURES)}")
        if not np.isfinite(pred).all():
            raise DataError(
                f"{self.name} ({self.side} side) produced non-finite predictions; the model has "
                "diverged or was fitted on data with another scale (refit it, or lower the learning rate)"
            )
        return pred
