"""Robot-side operator-motion predictor (``reach``): a minimum-jerk segment fitted online, gated.

Human reaching is smooth: a chain of minimum-jerk segments. At the last received human row the
robot side fits one segment (duration, phase, amplitude per axis) to the recent positions and
reported velocities (:mod:`lefo.conceal.k_reach`) and extrapolates it over the loss run, which
a linear predictor on a short window cannot do at long horizons (it does not know where in the
bell-shaped velocity profile the hand is). Blended per horizon and feature with the direct
ridge predictor (:mod:`lefo.predictors.direct`) by weights fitted on the validation part
(never worse there than hold, the model alone or the ridge alone); the force is the ridge's.
"""

from __future__ import annotations

import logging

import numpy as np

from ..conceal import k_reach
from ..conceal.kernel import REACH, ConcealKernel, envelope_prefix
from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..trace import Trace
from ..windows import WindowSpec
from .base import Predictor
from .direct import DirectRidge
from .gating import blend
from .receiver import ReceiverPart, joined

__all__ = ["ReachModel", "register_methods"]

logger = logging.getLogger(__name__)


class ReachModel(Predictor):
    """Minimum-jerk extrapolation of the operator's motion (robot side), gated to ridge-direct.

    Args:
        spec: the run's window spec; its side must be ``"robot"``.
        horizons: H of the blend weights and of the direct fallback.
        fit_rows: received rows the segment is fitted to (L).
        stride: every ``stride``-th of them is used.
        velocity_window: rows of the device's backward-difference velocity (Chai3D: 15 ms).
        w_vel: weight of a velocity residual against a position one, s (σ_position / σ_velocity).
        durations: candidate segment durations, s.
        phases: candidate phases τ(j) in (0, 1].
    """

    name = "reach"

    def __init__(self, spec: WindowSpec, horizons: int = 64, fit_rows: int = 120, stride: int = 4,
                 velocity_window: int = 15, w_vel: float = 0.01,
                 durations: tuple[float, ...] = tuple(np.geomspace(0.1, 2.5, 8)),
                 phases: tuple[float, ...] = tuple(np.linspace(0.0625, 1.0, 16))) -> None:
        super().__init__(spec)
        if spec.side != "robot":
            raise ConfigError(f"{self.name} predicts the operator's motion: it runs on the robot side only; "
                              f"got side {spec.side!r}")
        for arg, val in (("fit_rows", fit_rows), ("stride", stride), ("velocity_window", velocity_window),
                         ("horizons", horizons)):
            if not isinstance(val, (int, np.integer)) or val < 1:
                raise ConfigError(f"{self.name}: {arg} must be an integer >= 1; got {val!r}")
        if not (len(durations) and min(durations) > 0 and len(phases) and 0 < min(phases) and max(phases) <= 1):
            raise ConfigError(f"{self.name}: durations must be > 0 s and phases in (0, 1]; got {durations}, {phases}")
        self.horizons, self.fit_rows, self.stride = int(horizons), int(fit_rows), int(stride)
        self.velocity_window, self.w_vel = int(velocity_window), float(w_vel)
        self.durations, self.phases = tuple(map(float, durations)), tuple(map(float, phases))

    def _pack(self, lo=None, hi=None) -> tuple[np.ndarray, np.ndarray]:
        dk = self.direct_.kernel(lo, hi)
        head = np.array([self.fit_rows, self.stride, self.velocity_window, len(self.durations), len(self.phases),
                         self.horizons, k_reach.IP_HEAD, 0], dtype=np.int64)
        fp = np.concatenate([envelope_prefix(lo, hi), [self.dt_, self.w_vel], self.durations, self.phases,
                             self.beta_m_.ravel(), self.beta_d_.ravel(), dk.fp])
        head[7] = fp.size - dk.fp.size
        return np.concatenate([head, dk.ip]), fp

    def _state(self, ip: np.ndarray) -> np.ndarray:
        st = np.zeros(k_reach.ST_SIZE + 9 + self.direct_.kernel().st0.size)
        k_reach.reach_reset(ip, st)
        return st

    def fit(self, train: Trace, val: Trace | None = None) -> "ReachModel":
        if not isinstance(train, Trace) or not isinstance(val, Trace):
            raise DataError(f"{self.name}.fit needs the training and validation parts as lefo Traces")
        return self.fit_parts(ReceiverPart.from_trace(train, "robot"), ReceiverPart.from_trace(val, "robot"))

    def fit_parts(self, train: ReceiverPart, val: ReceiverPart) -> "ReachModel":
        """Fit on what the receiver had (see :class:`~lefo.predictors.receiver.ReceiverPart`)."""
        H = self.horizons
        self.dt_ = 1.0 / float(train.sample_rate_hz)
        self.direct_ = DirectRidge(self.spec, horizons=H).fit_parts(train, val)
        self.beta_m_ = np.zeros((H, N_FEATURES))
        self.beta_d_ = np.ones((H, N_FEATURES))
        both = joined(train, val)
        own, view, true = both.own, both.view, both.true
        back = max(self.fit_rows + self.velocity_window, self.spec.window)
        first = max(len(train), back)
        m = len(view) - H - first
        keep = both.within(first + np.arange(max(m, 0)), back, H)  # the segment fit and the horizons in one trial
        if m <= 10 or keep.sum() <= 10:
            raise DataError(f"{self.name}: the validation part ({len(val)} rows) is too short for {H} horizons "
                            f"within one trial")
        ip, fp = self._pack()
        pred = np.zeros((m, H, 6))
        k_reach.reach_sweep(ip, fp, self._state(ip), view, first, H, pred)
        j = first + np.flatnonzero(keep)
        pred = pred[keep]
        hold = view[j]
        direct = self.direct_.predict_horizons(own, view, j)  # own rows as the loop's receiver reads them
        for h in range(1, H + 1):
            d = direct(h)
            bm, bd = blend(pred[:, h - 1], (d - hold)[:, :6], (true[j + h] - hold)[:, :6])
            bd = np.where((bm == 0) & (bd == 0), 1.0, bd)  # no consistent mix: the (gated) ridge alone
            self.beta_m_[h - 1, :6], self.beta_d_[h - 1, :6] = bm, bd
        logger.info("%s: beta_m mean %.2f (position %.2f)", self.name, self.beta_m_[:, :6].mean(),
                    self.beta_m_[:, :3].mean())
        return self

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """One step from windows (the segment is fitted to each window's rows only; the
        streaming form, :meth:`kernel`, fits it to the last ``fit_rows`` received rows)."""
        kern = self.kernel()
        m, w = human_win.shape[0], human_win.shape[1]
        out = np.empty((m, N_FEATURES))
        row = np.empty(N_FEATURES)
        for i in range(m):
            st = kern.st0.copy()
            k_reach.reach_predict(kern.ip, kern.fp, st, robot_win[i], human_win[i], w - 1, w - 1, w, row)
            out[i] = row
        return out

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        ip, fp = self._pack(lo, hi)
        return ConcealKernel(name=self.name, side=self.side, kind=REACH, window=self.fit_rows + self.velocity_window,
                             ip=ip, fp=fp, wp=np.zeros(1, dtype=np.float32), st0=self._state(ip))


def register_methods(register, method) -> None:
    """Register this module's methods (called once by :mod:`lefo.registry`)."""
    register(method("reach", "robot-side minimum-jerk extrapolation of the operator's motion, gated to "
                    "ridge-direct and hold", ReachModel, fitted_on="train+val"))
