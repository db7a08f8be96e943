"""Vector autoregression (statsmodels ``VAR``) over both sides' 18 signals: the linear baseline.

The joint signal y[t] = (human[t], robot[t]) (18 values) is modelled as
y[t] = c + Σ_{i=1..p} A_i y[t-i] + u[t], u ~ N(0, Σ_u) (the AR part of the paper's Eq. 4),
fitted by least squares on the training part, p fixed or chosen by AIC up to the lags the
window holds. The predictor returns the target side's part of the one-step forecast.

The human side (leader) also knows its own h[t] when it predicts r[t]
(``spec.sees_own_next``); the forecast is then conditioned on it under the model's Gaussian
innovations: r̂ += Σ_rh Σ_hh⁺ (h[t] − ĥ[t]) (the conditional mean of a joint Gaussian).

Columns the VAR cannot hold are taken out and predicted from the others: a constant column
(e.g. zero force in free air) is predicted as its constant, and a column that is an exact
affine function of other columns on the training part (e.g. a robot position that equals the
device position while nothing is touched) through that relation; otherwise Σ_u is singular.
"""

from __future__ import annotations

import logging

import numpy as np
import scipy.linalg

from statsmodels.tsa.api import VAR

from ..conceal.k_linear import linear_kernel
from ..conceal.kernel import ConcealKernel
from ..errors import ConfigError, DataError
from ..features import N_FEATURES, side_columns
from ..trace import Trace
from ..windows import WindowSpec
from .base import Predictor

__all__ = ["VARPredictor", "select_order_aic"]

logger = logging.getLogger(__name__)

_JOINT = 2 * N_FEATURES  # human 0 … 8, robot 9 … 17
#: RMS residual (in standard deviations) below which a column counts as an affine function of earlier ones.
_RANK_TOL = 1e-9
#: Eigenvalues of the innovation covariance below this fraction of the largest count as this fraction
#: in AIC's log-determinant (see :func:`select_order_aic`).
_LOGDET_FLOOR = 1e-12


def _boundary_dummies(n: int, starts: list[int], order: int) -> np.ndarray | None:
    """(n, m) indicators of the rows s … s + order − 1 after each segment start s (None if none):
    each absorbs its row's residual, so the fit equals one that leaves out every row whose lags
    reach into the trial before (Frisch–Waugh), with statsmodels' own VAR."""
    rows = sorted({s + i for s in starts for i in range(order) if order <= s + i < n})
    if not rows:
        return None
    out = np.zeros((n, len(rows)))
    out[rows, np.arange(len(rows))] = 1.0
    return out


def select_order_aic(data: np.ndarray, max_order: int, trend: str = "c") -> int:
    """The lag order p in 0 … ``max_order`` of least AIC, as statsmodels' ``select_order`` computes it.

    Every order is fitted by statsmodels on the same target rows (``data[max_order:]``), and
    AIC(p) = ln det Σ̂_u(p) + 2 (p k² + k·k_trend) / T (statsmodels' ``info_criteria``). The one
    difference: the log-determinant is taken from the eigenvalues of Σ̂_u with those below
    ``_LOGDET_FLOOR`` × the largest raised to it. With a long window a simulated signal is an
    almost exact linear function of its own lags (position integrates velocity), Σ̂_u turns
    numerically singular at high orders and statsmodels' Cholesky fails ("k-th leading minor
    … not positive definite"); there AIC would be −∞ and the floor keeps it finite. Where no
    eigenvalue is below the floor the result equals statsmodels'.
    """
    k = data.shape[1]
    k_trend = 1 if trend == "c" else 0
    best_p, best_aic = 0, np.inf
    for p in range(max_order + 1):
        res = VAR(data[max_order - p:]).fit(p, trend=trend)
        eig = np.linalg.eigvalsh(np.asarray(res.sigma_u_mle, dtype=np.float64))
        eig = np.maximum(eig, _LOGDET_FLOOR * max(float(eig.max()), np.finfo(float).tiny))
        aic = float(np.log(eig).sum()) + 2.0 * (p * k * k + k * k_trend) / res.nobs
        if aic < best_aic:
            best_p, best_aic = p, aic
    return best_p


class VARPredictor(Predictor):
    """statsmodels VAR on the joint 18-dimensional signal.

    Args:
        spec: the window; the model uses at most the lags it holds (``window``, or
            ``window - 1`` on the human side when it sees its own next sample).
        order: fixed lag order p >= 1; ``None`` selects p by AIC from 0 … ``max_order``.
        max_order: the largest order AIC may pick (default: the most the window holds).
        trend: statsmodels trend term (``"c"`` constant, ``"n"`` none).
        condition_on_own_next: on the human side with ``spec.sees_own_next``, condition the
            forecast of the robot on the human's known next sample (see the module note).
        select_samples: AIC compares the orders on the last this many training samples (each
            order is one least-squares fit; on the whole of a long trace that takes minutes);
            the chosen order is then fitted on the whole training part.

    Learned: ``order_`` (p), ``intercept_`` (18,) and ``coefs_`` (p, 18, 18) of the model in
    physical units (rows and columns in the order human_position_x … robot_force_z),
    ``sigma_u_`` (18, 18) innovation covariance, ``modelled_`` the names of the columns in
    the VAR, ``derived_`` the names predicted from the others.
    """

    name = "var"

    def __init__(self, spec: WindowSpec, order: int | None = None, max_order: int | None = None,
                 trend: str = "c", condition_on_own_next: bool = True, select_samples: int = 10000) -> None:
        super().__init__(spec)
        self.available_lags = spec.window - 1 if spec.sees_own_next else spec.window
        for label, value in (("order", order), ("max_order", max_order)):
            if value is None:
                continue
            if not isinstance(value, (int, np.integer)) or not 1 <= value <= self.available_lags:
                raise ConfigError(
                    f"{label} must be an integer from 1 to {self.available_lags} (the lags a window "
                    f"of {spec.window} holds on the {spec.side} side); got {value!r}"
                )
        if trend not in ("c", "n"):
            raise ConfigError(f"trend must be 'c' (constant) or 'n' (none); got {trend!r}")
        if not isinstance(select_samples, (int, np.integer)) or select_samples < 100:
            raise ConfigError(f"select_samples must be an integer >= 100; got {select_samples!r}")
        self.select_samples = int(select_samples)
        self.order = order
        self.max_order = max_order
        self.trend = trend
        self.condition_on_own_next = condition_on_own_next

    # --- fitting ------------------------------------------------------------------------
    def fit(self, train: Trace, val: Trace | None = None) -> "VARPredictor":
        if not isinstance(train, Trace):
            raise DataError(f"var.fit needs a lefo.trace.Trace; got {type(train).__name__}")
        names = side_columns("human") + side_columns("robot")
        y = np.hstack([train.human, train.robot])  # (n, 18)
        p_max = self.order or self.max_order or self.available_lags
        n_min = max(self.spec.window + 1, 2 * (1 + _JOINT * p_max))
        train.require_length(n_min, f"fitting a VAR of order up to {p_max} on 18 signals")

        mean = y.mean(axis=0)
        scale = y.std(axis=0)
        # statsmodels needs every lagged column to move: a signal that changes only within the
        # first or last p_max rows (a held stream's lone update) is constant in some lag of the
        # design matrix, so it is treated as constant (predicted at its mean) like a flat one.
        core = y[p_max - 1: len(y) - p_max]
        constant = (scale == 0) | (np.ptp(core, axis=0) == 0 if len(core) else True)
        scale[constant] = 1.0
        z = (y - mean) / scale  # (n, 18) standardised; constant columns are 0
        live = np.flatnonzero(~constant)
        if live.size == 0:
            raise DataError(f"trace {train.name!r}: all 18 signals are constant on the training part; "
                            "a VAR has nothing to model (use the hold baseline)")
        # QR in column order (human first): a column whose residual against the columns before
        # it vanishes is an affine function of them. Human columns are kept before robot ones, so
        # a derived human column depends on human columns only (which the leader observes).
        r_fac = scipy.linalg.qr(z[:, live], mode="r")[0]
        resid = np.abs(np.diag(r_fac)) / np.sqrt(len(z))  # the residual's RMS (columns have RMS 1)
        indep = live[resid > _RANK_TOL]
        dep = live[resid <= _RANK_TOL]
        # M (18, r): z_full = M z_indep; identity rows for the modelled, LS rows for the derived
        mix = np.zeros((_JOINT, indep.size))
        mix[indep, np.arange(indep.size)] = 1.0
        if dep.size:
            mix[dep] = np.linalg.lstsq(z[:, indep], z[:, dep], rcond=None)[0].T
            logger.info("var: %s predicted from other columns (exact affine relation on the training part)",
                        ", ".join(names[j] for j in dep))

        data = z[:, indep]
        starts = [s for s in train.segment_starts() if s > 0]  # trials joined: no lag reaches across
        order = self.order if self.order is not None else self._select_order(data, starts, p_max, n_min)
        res = VAR(data, exog=_boundary_dummies(len(data), starts, order)).fit(order, trend=self.trend)
        p = int(res.k_ar)
        b = np.asarray(res.coefs, dtype=np.float64).reshape(p, indep.size, indep.size)  # (p, r, r)
        c_z = np.asarray(res.intercept, dtype=np.float64) if self.trend == "c" else np.zeros(indep.size)
        sigma_z = np.asarray(res.sigma_u, dtype=np.float64)

        self.order_ = p
        self.mean_, self.scale_ = mean, scale
        self.indep_, self.mix_ = indep, mix
        self._b, self._c = b, c_z
        self.modelled_ = [names[j] for j in indep]
        self.derived_ = [names[j] for j in dep]
        self.constant_ = [names[j] for j in np.flatnonzero(constant)]
        # Physical units: y = μ + σ ⊙ M (c_z + Σ B_i S (y[t-i] − μ) / σ), S selecting the modelled
        sel = np.zeros((indep.size, _JOINT))
        sel[np.arange(indep.size), indep] = 1.0
        lin = scale[:, None] * mix  # (18, r)
        self.coefs_ = np.einsum("ar,irs,sb->iab", lin, b, sel / scale[None, :])  # (p, 18, 18)
        self.intercept_ = mean + lin @ c_z - self.coefs_.sum(axis=0) @ mean
        self.sigma_u_ = lin @ sigma_z @ lin.T

        # Conditioning gain on the human side's own next sample (standardised units).
        self._gain = None
        if self.spec.sees_own_next and self.condition_on_own_next:
            h = indep < N_FEATURES
            s_hh = sigma_z[np.ix_(h, h)]
            s_rh = sigma_z[np.ix_(~h, h)]
            # r̂ += Σ_rh Σ_hh⁺ (h − ĥ): the Gaussian conditional mean
            self._gain = s_rh @ np.linalg.pinv(s_hh, rcond=1e-10, hermitian=True)
        logger.debug("var (%s side): order %d, %d modelled columns", self.side, p, indep.size)
        return self

    def _select_order(self, data: np.ndarray, starts: list[int], p_max: int, n_min: int) -> int:
        """The AIC order on the last ``select_samples`` rows of the longest trial of ``data``."""
        bounds = [0, *starts, len(data)]
        a, b = max(zip(bounds[:-1], bounds[1:]), key=lambda ab: (ab[1] - ab[0], ab[0]))  # the longest trial
        recent = data[max(a, b - max(self.select_samples, n_min)):b]
        # A column can be constant on the recent stretch only (e.g. a contact axis held
        # still late in a drag): compare the orders on the columns that move there.
        moving = np.ptp(recent, axis=0) > 0
        enough = moving.any() and len(recent) > 2 * p_max + 2
        return select_order_aic(recent[:, moving], p_max, self.trend) if enough else 1

    # --- prediction ---------------------------------------------------------------------
    def _lags(self, human_win: np.ndarray, robot_win: np.ndarray, p: int) -> np.ndarray:
        """(m, p, 18) joint samples y[t-1] … y[t-p] (lag i at [:, i-1])."""
        w = self.spec.window
        h_off = 1 if self.spec.sees_own_next else 0  # the human window ends at row t, not t-1
        lag_rows_h = [w - 1 - h_off - (i - 1) for i in range(1, p + 1)]
        lag_rows_r = [w - 1 - (i - 1) for i in range(1, p + 1)]
        return np.concatenate([human_win[:, lag_rows_h, :], robot_win[:, lag_rows_r, :]], axis=2)

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        if not hasattr(self, "order_"):
            raise ConfigError("VARPredictor is not fitted: call fit(train) first")
        hw = np.asarray(human_win, dtype=np.float64)
        rw = np.asarray(robot_win, dtype=np.float64)
        want = (self.spec.window, N_FEATURES)
        if hw.ndim != 3 or rw.ndim != 3 or hw.shape[1:] != want or rw.shape[1:] != want or hw.shape[0] != rw.shape[0]:
            raise DataError(f"human and robot windows must both have shape (m, {want[0]}, {want[1]}); "
                            f"got {hw.shape} and {rw.shape}")
        m = hw.shape[0]
        zhat = np.broadcast_to(self._c, (m, self._c.size)).copy()  # (m, r)
        if self.order_:
            lags = (self._lags(hw, rw, self.order_) - self.mean_) / self.scale_  # (m, p, 18)
            # ẑ[t] = c + Σ_i B_i z[t-i]  (Eq. 4, AR part)
            zhat += np.einsum("irs,mis->mr", self._b, lags[:, :, self.indep_])
        if self._gain is not None:
            h = self.indep_ < N_FEATURES
            z_now = (hw[:, -1, :] - self.mean_[:N_FEATURES]) / self.scale_[:N_FEATURES]  # h[t], known
            innov = z_now[:, self.indep_[h]] - zhat[:, h]
            zhat[:, ~h] += innov @ self._gain.T
            zhat[:, h] = z_now[:, self.indep_[h]]
        y = self.mean_ + (zhat @ self.mix_.T) * self.scale_  # (m, 18)
        return y[:, N_FEATURES:] if self.spec.target_side == "robot" else y[:, :N_FEATURES]

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        """The concealer kernel: the VAR's one-step forecast (with its conditioning on the leader's
        own next sample) as window weights, rolled forward (:mod:`lefo.conceal.k_linear`)."""
        if not hasattr(self, "order_"):
            raise ConfigError("VARPredictor is not fitted: call fit(train) first")
        return linear_kernel(self, lo, hi)
