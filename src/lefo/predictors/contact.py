"""Operator-side environment model (``contact``): an online contact model, gated.

The human side knows its own motion without delay; only the remote environment's response
is missing. This predictor estimates, online at every received robot row, one contact
surface (position, normal), its stiffness and damping and the friction coefficient
(recursive least squares with forgetting, :mod:`lefo.conceal.k_contact`), and during a loss
renders the robot's proxy position and force from the operator's own motion. It is gated
three ways: the model's own confidence (a-priori force error, contact samples seen) — when
it is low the direct ridge predictor (:mod:`lefo.predictors.direct`) conceals alone; per
horizon and feature a blend of the model's and the direct predictor's change from hold,
fitted on the validation part (never worse on it than hold, the model alone or the direct
predictor alone); and the direct predictor's own shrinkage and envelope.

Fitted from the training part: the goal lag (the link delay in rows, by least squares of
F = k (p − g) over contact rows) and the force limit (the largest force seen). Everything
else is estimated online, from a fresh state at the start of each stream.
"""

from __future__ import annotations

import logging

import numpy as np

from ..conceal import k_contact
from ..conceal.pydriver import windows_one_step
from ..conceal.kernel import CONTACT, ConcealKernel, envelope_prefix
from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..trace import Trace
from ..windows import WindowSpec
from .base import Predictor
from .direct import DirectRidge
from .gating import blend
from .receiver import ReceiverPart, validation_sweep

__all__ = ["ContactModel", "register_methods"]

logger = logging.getLogger(__name__)

#: (λ forgetting, f_on N, ema rate, conf_max, μ0, p0_k, p0_plane, v_slip m/s), see k_contact.
DEFAULTS = dict(forgetting=0.999, f_on=0.2, ema=0.01, conf_max=0.25, mu0=0.5, p0_k=1e9, p0_plane=1e-2,
                v_slip=0.005, n_min=50)
_GROUPS = (0, 1, 2, 6, 7, 8)  # the features the model renders: proxy position and force


class ContactModel(Predictor):
    """Online surface + Kelvin–Voigt + friction model of the robot's environment (human side).

    Args:
        spec: the run's window spec; its side must be ``"human"``.
        horizons: H of the blend weights and of the direct fallback.
        lags: candidate goal lags (rows) tried on the training part.
        own_delay: see :class:`~lefo.predictors.direct.DirectRidge` (own rows up to r − own_delay).
        **params: overrides of :data:`DEFAULTS`.
    """

    name = "contact"

    def __init__(self, spec: WindowSpec, horizons: int = 64, lags: tuple[int, ...] = (1, 2, 3, 4, 5),
                 own_delay: int = 1, **params) -> None:
        super().__init__(spec)
        if spec.side != "human":
            raise ConfigError(f"{self.name} models the robot's environment from the operator's motion: "
                              f"it runs on the human side only; got side {spec.side!r}")
        unknown = set(params) - set(DEFAULTS)
        if unknown:
            raise ConfigError(f"{self.name}: unknown parameters {sorted(unknown)}; expected some of {sorted(DEFAULTS)}")
        self.horizons = int(horizons)
        self.lags = tuple(int(x) for x in lags)
        self.own_delay = int(own_delay)
        self.params = {**DEFAULTS, **params}

    def _pick_lag(self, train: ReceiverPart) -> int:
        own, rem = train.own, train.view
        f = rem[:, 6:9]
        on = np.linalg.norm(f, axis=1) > self.params["f_on"]
        m = max(self.lags) + 1
        on &= train.continuous_rows(m)  # no lag reaching back before the part or into another trial
        if on.sum() < 10:
            return self.lags[0]
        best, best_lag = np.inf, self.lags[0]
        for lag in self.lags:
            d = (rem[:, 0:3] - np.roll(own[:, 0:3], lag, axis=0))[on]
            k = (d * f[on]).sum() / max((d * d).sum(), 1e-300)
            res = ((f[on] - k * d) ** 2).sum()
            if res < best:
                best, best_lag = res, lag
        return best_lag

    def _pack(self, lo=None, hi=None) -> tuple[np.ndarray, np.ndarray]:
        dk = self.direct_.kernel(lo, hi)
        p = self.params
        head = np.array([self.lag_, self.horizons, k_contact.IP_HEAD, 0, p["n_min"]], dtype=np.int64)
        fp_head = np.concatenate([envelope_prefix(lo, hi),
                                  [p["forgetting"], p["f_on"], p["ema"], p["conf_max"], self.fmax_, p["mu0"],
                                   p["p0_k"], p["p0_plane"], p["v_slip"]]])
        fp = np.concatenate([fp_head, self.beta_c_.ravel(), self.beta_d_.ravel(), dk.fp])
        head[3] = fp.size - dk.fp.size
        return np.concatenate([head, dk.ip]), fp

    def _state(self) -> np.ndarray:
        return np.zeros(k_contact.ST_SIZE + 12 + self.direct_.kernel().st0.size)

    def fit(self, train: Trace, val: Trace | None = None) -> "ContactModel":
        if not isinstance(train, Trace) or not isinstance(val, Trace):
            raise DataError(f"{self.name}.fit needs the training and validation parts as lefo Traces")
        return self.fit_parts(ReceiverPart.from_trace(train, "human"), ReceiverPart.from_trace(val, "human"))

    def fit_parts(self, train: ReceiverPart, val: ReceiverPart) -> "ContactModel":
        """Fit on what the receiver had (see :class:`~lefo.predictors.receiver.ReceiverPart`)."""
        H = self.horizons
        self.direct_ = DirectRidge(self.spec, horizons=H, own_delay=self.own_delay).fit_parts(train, val)
        self.lag_ = self._pick_lag(train)
        self.fmax_ = float(max(np.linalg.norm(train.true[:, 6:9], axis=1).max(), self.params["f_on"]))
        self.beta_c_ = np.zeros((H, N_FEATURES))
        self.beta_d_ = np.ones((H, N_FEATURES))
        both, first, m, keep = validation_sweep(self.name, train, val, H, self.spec.window)
        own, view, true = both.own, both.view, both.true
        ip, fp = self._pack()
        pred = np.zeros((m, H, N_FEATURES))
        conf = np.zeros(m, dtype=np.bool_)
        k_contact.contact_sweep(ip, fp, self._state(), own, view, first, H, self.own_delay, pred, conf)
        self.val_confident_ = float(conf[keep].mean())
        conf &= keep  # anchors whose window and horizons lie in one trial
        if conf.sum() >= 10:
            j = first + np.flatnonzero(conf)
            hold = view[j]
            direct = self.direct_.predict_horizons(own, view, j, own_delay=self.own_delay)
            for h in range(1, H + 1):
                d = direct(h)
                bc, bd = blend(pred[conf, h - 1] - hold, d - hold, true[j + h] - hold)
                bd = np.where((bc == 0) & (bd == 0), 1.0, bd)  # no consistent mix: the (gated) ridge alone
                self.beta_c_[h - 1, _GROUPS] = bc[list(_GROUPS)]
                self.beta_d_[h - 1, _GROUPS] = bd[list(_GROUPS)]
        logger.info("%s: lag %d, confident on %.0f %% of validation anchors, beta_c mean %.2f",
                    self.name, self.lag_, 100 * self.val_confident_, self.beta_c_[:, _GROUPS].mean())
        return self

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """One step from windows: the online model starts fresh and sees only each window's rows
        (in a stream it sees the whole history; use :meth:`kernel` there)."""
        return windows_one_step(self.kernel(), human_win, robot_win)

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        ip, fp = self._pack(lo, hi)
        return ConcealKernel(name=self.name, side=self.side, kind=CONTACT, window=self.spec.window, ip=ip, fp=fp,
                             wp=np.zeros(1, dtype=np.float32), st0=self._state())


def register_methods(register, method) -> None:
    """Register this module's methods (called once by :mod:`lefo.registry`)."""
    register(method("contact", "operator-side online contact model (surface, stiffness, damping, friction by "
                    "RLS), gated to the direct ridge predictor and hold", ContactModel, fitted_on="train+val"))
