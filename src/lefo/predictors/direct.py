"""Direct multi-step ridge concealer (``ridge-direct``): one linear model per horizon.

A burst of lost samples is filled from the window at the newest real remote row j, with a
separate ridge regression for each horizon h = 1 … H (so no guess is fed back, which is what
makes a recursive roll-out drift on long bursts); beyond H the H-th model is used. The target
is the change since the last received sample, ``rem[j+h] − rem[j]``; the features are listed
in :mod:`lefo.conceal.k_direct` (increments over the window on both sides; on the human side
also its own motion up to the concealed row, the leader's advantage; never its own force
after j, which is the lost signal displayed).

Fitting: on a :class:`~lefo.predictors.receiver.ReceiverPart` — the receiver's own rows, its
view of the remote rows (features and the hold it improves on) and the remote truth (targets);
``fit(train, val)`` on traces takes the trace's rows as the view (replay semantics),
``fit_parts`` on a loss-free closed-loop run takes what the receiver had (delayed, held between
deadband updates), which is what it sees in the loop. Features standardised on the training part; ridge solved through one eigendecomposition
per horizon (SciPy), its regularisation chosen per horizon and feature on the validation part
from a grid; the training envelope of every feature (outside it: hold); then the shrinkage
toward hold (:mod:`lefo.predictors.gating`) of the gated model on the validation part, so on
that part it is never worse than hold, per horizon and feature.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.linalg

from ..conceal.k_direct import n_direct_features, pack_direct
from ..conceal.kernel import DIRECT, ConcealKernel, envelope_prefix
from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..trace import Trace
from ..windows import WindowSpec
from .base import Predictor
from .gating import Envelope, shrinkage
from .receiver import ReceiverPart

__all__ = ["DirectRidge", "direct_features", "features_at", "register_methods"]

logger = logging.getLogger(__name__)

#: Own-motion offsets d of the human side's "own row r − d" features.
HUMAN_OFFSETS = (0, 1, 2, 3, 5, 8)
#: Ridge strengths tried, × the number of training rows (features are standardised).
LAMBDA_GRID = tuple(10.0 ** np.arange(-6, 2))


def direct_features(rem_hist: np.ndarray, own_hist: np.ndarray, own_future: np.ndarray | None) -> np.ndarray:
    """(m, D) features from windows: rem rows j−w+1 … j (m, w, 9), own rows b−w+2 … b (m, w−1, 9),
    own position/velocity at the offset rows (m, n_off, 6) or None (robot side)."""
    m, w, _ = rem_hist.shape
    rem_last = rem_hist[:, -1, :]
    own_last = own_hist[:, -1, :]
    parts = [
        (rem_hist[:, -2::-1, :] - rem_last[:, None, :]).reshape(m, -1),  # i = 1 … w−1
        rem_last[:, 3:9],
        (own_hist[:, -2::-1, :] - own_last[:, None, :]).reshape(m, -1),  # i = 1 … w−2
        own_last[:, 3:9],
        own_last[:, 0:3] - rem_last[:, 0:3],
    ]
    if own_future is not None:
        parts.append((own_future - own_last[:, None, 0:6]).reshape(m, -1))
    return np.concatenate(parts, axis=1)


def features_at(own: np.ndarray, rem: np.ndarray, j: np.ndarray, o: np.ndarray, r: np.ndarray, window: int,
                offsets: tuple[int, ...] | None) -> np.ndarray:
    """(m, D) features of the concealment of rows r from real remote rows ≤ j and own rows ≤ o."""
    j, o, r = (np.asarray(a, dtype=np.int64) for a in (j, o, r))
    b = np.minimum(j, o)
    rem_hist = rem[j[:, None] + np.arange(-window + 1, 1)]
    own_hist = own[b[:, None] + np.arange(-window + 2, 1)]
    future = None
    if offsets:
        q = np.clip(r[:, None] - np.asarray(offsets)[None, :], b[:, None], o[:, None])
        future = own[q][:, :, 0:6]
    return direct_features(rem_hist, own_hist, future)


class DirectRidge(Predictor):
    """Ridge regression per horizon on increments at the last received sample, gated to hold.

    Args:
        spec: the run's window spec (its ``window`` is the history w, ≥ 3).
        horizons: H, the number of per-horizon models (beyond H the H-th is used).
        stride: use every ``stride``-th training row as an anchor (1: all).
        margin: envelope margin (× the training range of each feature).
        own_delay: the human side is fitted to see its own rows up to r − own_delay when
            concealing row r (1: the closed loop's receivers, which decide row r's force before
            storing own row r; 0: the replay boundary, own motion up to the concealed row).
    """

    name = "ridge-direct"

    def __init__(self, spec: WindowSpec, horizons: int = 64, stride: int = 1, margin: float = 0.25,
                 own_delay: int = 1) -> None:
        super().__init__(spec)
        for arg, val, low in (("horizons", horizons, 1), ("stride", stride, 1)):
            if not isinstance(val, (int, np.integer)) or val < low:
                raise ConfigError(f"{self.name}: {arg} must be an integer >= {low}; got {val!r}")
        if spec.window < 3:
            raise ConfigError(f"{self.name} needs a window of at least 3 samples; got {spec.window} (use --window 20)")
        self.horizons = int(horizons)
        self.stride = int(stride)
        self.margin = float(margin)
        if own_delay not in (0, 1):
            raise ConfigError(f"{self.name}: own_delay must be 0 or 1; got {own_delay!r}")
        self.own_delay = int(own_delay)

    @property
    def offsets(self) -> tuple[int, ...] | None:
        return HUMAN_OFFSETS if self.side == "human" else None

    def _anchors(self, part: ReceiverPart) -> np.ndarray:
        w, n = self.spec.window, len(part)
        if n < w + self.horizons + 2:
            raise DataError(f"fitting {self.name} with a window of {w} and {self.horizons} horizons needs at "
                            f"least {w + self.horizons + 2} rows per part; got {n}")
        return np.arange(w, n - self.horizons)

    def _xy(self, part: ReceiverPart, j, h) -> tuple[np.ndarray, np.ndarray]:
        r = j + h
        o = np.maximum(r - self.own_delay, j) if self.side == "human" else j  # the leader's own motion
        x = features_at(part.own, part.view, j, o, r, self.spec.window, self.offsets)
        return x, part.true[r] - part.view[j]

    def fit(self, train: Trace, val: Trace | None = None) -> "DirectRidge":
        if not isinstance(train, Trace) or not isinstance(val, Trace):
            raise DataError(f"{self.name}.fit needs the training and validation parts as lefo Traces "
                            f"(the validation part picks the ridge strength and the shrinkage)")
        return self.fit_parts(ReceiverPart.from_trace(train, self.side), ReceiverPart.from_trace(val, self.side))

    def fit_parts(self, train: ReceiverPart, val: ReceiverPart) -> "DirectRidge":
        """Fit on what a receiver had (:class:`~lefo.predictors.receiver.ReceiverPart`): features
        from its own rows and its view of the remote rows, targets the remote truth."""
        j_tr = self._anchors(train)[:: self.stride]
        j_va = self._anchors(val)
        H, d = self.horizons, n_direct_features(self.spec.window, len(self.offsets or ()))
        self.bias_ = np.zeros((H, N_FEATURES))
        self.weights_ = np.zeros((H, d, N_FEATURES))
        self.alpha_ = np.zeros((H, N_FEATURES))
        self.lam_ = np.zeros((H, N_FEATURES))
        env = None
        for h in range(1, H + 1):
            x, y = self._xy(train, j_tr, h)
            xv, yv = self._xy(val, j_va, h)
            e = Envelope.of(x, self.margin)
            env = e if env is None else env.union(e)
            self._fit_horizon(h - 1, x, y, xv, yv)
        self.envelope_ = env
        for h in range(1, H + 1):  # the shrinkage of the gated model: rows outside the envelope are hold
            xv, yv = self._xy(val, j_va, h)
            pred = np.where(env.inside(xv)[:, None], xv @ self.weights_[h - 1] + self.bias_[h - 1], 0.0)
            self.alpha_[h - 1] = shrinkage(pred, yv)
        logger.info("%s (%s side): lambda/n per horizon %s, alpha mean %.2f", self.name, self.side,
                    np.round(np.log10(self.lam_.mean(axis=1)), 1), self.alpha_.mean())
        return self

    def _fit_horizon(self, k: int, x, y, xv, yv) -> None:
        mu, sd = x.mean(0), x.std(0)
        sd = np.where(sd > 1e-12 * np.maximum(np.abs(mu), 1e-300), sd, np.inf)  # constant: no weight
        xs, ym = (x - mu) / sd, y.mean(0)
        gram = xs.T @ xs
        evals, evecs = scipy.linalg.eigh(gram)
        proj = evecs.T @ (xs.T @ (y - ym))  # (D, 9)
        xvs = (xv - mu) / sd @ evecs  # validation features in the eigenbasis
        n = x.shape[0]
        best = np.full(N_FEATURES, np.inf)
        coef = np.zeros((x.shape[1], N_FEATURES))
        for lam in LAMBDA_GRID:
            c = proj / (np.maximum(evals, 0.0)[:, None] + lam * n)  # eigenbasis coefficients
            err = ((xvs @ c + ym - yv) ** 2).mean(0)
            better = err < best
            best = np.where(better, err, best)
            coef[:, better] = c[:, better]
            self.lam_[k, better] = lam
        w_std = evecs @ coef  # standardised-feature weights
        self.weights_[k] = w_std / sd[:, None]
        self.bias_[k] = ym - (mu / sd) @ w_std

    # --- predictions --------------------------------------------------------------------
    def predict_at(self, own: np.ndarray, rem: np.ndarray, j, o, r) -> np.ndarray:
        """(m, 9) concealments of rows r (numpy path of the kernel; rem rows after j unused)."""
        j, o, r = (np.atleast_1d(np.asarray(a, dtype=np.int64)) for a in (j, o, r))
        out = rem[j].astype(np.float64)
        hh = np.minimum(r - j, self.horizons) - 1
        ok = (j >= self.spec.window) & (np.minimum(j, o) >= self.spec.window)
        for k in np.unique(hh[ok]):
            sel = np.flatnonzero(ok & (hh == k))
            x = features_at(own, rem, j[sel], o[sel], r[sel], self.spec.window, self.offsets)
            inside = self.envelope_.inside(x)
            delta = self.alpha_[k] * (x @ self.weights_[k] + self.bias_[k])
            out[sel[inside]] += delta[inside]
        return out

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        w = self.spec.window
        if self.side == "human":  # rem = robot rows t−w … t−1; own = human rows t−w+1 … t
            rem_hist, own_hist = robot_win, human_win[:, :-1]
            # own rows up to o = t − own_delay; offsets d ≥ 1 (and all when own_delay = 1) clamp to b = t − 1
            future = np.repeat(human_win[:, :, 0:6][:, [-2]], len(HUMAN_OFFSETS), axis=1)
            if self.own_delay == 0:
                future[:, 0] = human_win[:, -1, 0:6]
        else:  # rem = human rows t−w … t−1; own = robot rows t−w+1 … t−1
            rem_hist, own_hist, future = human_win, robot_win[:, 1:], None
        if rem_hist.shape[1] != w or own_hist.shape[1] != w - 1:
            raise DataError(f"{self.name}: windows must have {w} rows; got {human_win.shape}, {robot_win.shape}")
        x = direct_features(rem_hist, own_hist, future)
        delta = self.alpha_[0] * (x @ self.weights_[0] + self.bias_[0])
        return rem_hist[:, -1, :] + np.where(self.envelope_.inside(x)[:, None], delta, 0.0)

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        offsets = np.asarray(self.offsets or (), dtype=np.int64)
        ip, fp = pack_direct(self.spec.window, self.horizons, self.side == "human", offsets,
                             envelope_prefix(lo, hi), self.bias_, self.alpha_, self.weights_,
                             self.envelope_.lo, self.envelope_.hi)
        d = self.weights_.shape[1]
        return ConcealKernel(name=self.name, side=self.side, kind=DIRECT, window=self.spec.window,
                             ip=ip, fp=fp, wp=np.zeros(1, dtype=np.float32), st0=np.zeros(d + N_FEATURES))


def register_methods(register, method) -> None:
    """Register this module's methods (called once by :mod:`lefo.registry`)."""
    register(method("ridge-direct", "ridge per horizon 1…H on increments at the last received sample, "
                    "gated to hold (validation shrinkage + training envelope)", DirectRidge, fitted_on="train+val"))
