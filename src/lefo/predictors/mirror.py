"""Operator-side replica of the remote side (``mirror``): model-mediated teleoperation.

The human side knows what the robot does with the human's stream: the robot's proxy goal is
the position the robot receiver holds, i.e. the human's own deadband-sent position, one link
delay later; in free air the proxy is that goal; in contact it rests on the surface (finger
proxy with friction) and F = k (proxy − goal). This predictor runs that replica
(:mod:`lefo.conceal.k_mirror`) from its own rows, with the contact faces estimated online from
the robot rows it receives, and conceals a lost robot row with the replica's row, mixed with the
direct ridge predictor (:mod:`lefo.predictors.direct`) and hold per regime (no face seen, free,
in contact), horizon and feature by weights fitted on the validation part (the replica's
shrinkage toward hold, then the ridge's on what is left: on that part never worse than hold).

Fitted from the training part (on what the receiver had and the remote truth): the forward lag
lag_f (rows), the weight of the goal a row older (the forward jitter: lag and weight together)
and the friction coefficients (μs, μd) of the replica proxy from grids, by the replica's position
error; then the stiffness k by least squares of F = k (P − G) on the rows the replica has in
contact. The sender's deadband parameters and the force limit are the human
side's own (:class:`~lefo.sim.link.LinkParams`' and :class:`~lefo.sim.device.FalconParams`'
defaults unless given).
"""

from __future__ import annotations

import itertools
import logging

import numpy as np

from ..conceal import k_mirror, k_mirror_fit, k_shadow
from ..conceal.pydriver import windows_one_step
from ..conceal.kernel import MIRROR, RING, ConcealKernel, envelope_prefix
from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..sim.device import FalconParams
from ..sim.link import LinkParams
from ..sim.proxy import ContactParams
from ..trace import Trace
from ..windows import WindowSpec
from .base import Predictor
from .direct import DirectRidge
from .gating import shrinkage
from .receiver import ReceiverPart, validation_sweep

__all__ = ["MirrorModel"]

logger = logging.getLogger(__name__)

_LINK = LinkParams()
#: Fixed parameters: the sender's deadband and the device's force limit (the human side's own), the
#: renderer's hysteresis and
#: ε (Chai3D's algorithm constants), the force threshold and normal ratio of a face, the Falcon's
#: velocity window (rows), the tick (s) and the depth (m) inside the solid that free space must
#: show before the solid is cut back, and the tolerance (m) within which the robot's goal told by a
#: contact row (P − F / k) matches the sender's copy (the device resolution is 64 µm); the backward
#: sender's Weber rule and the share of its threshold past which the replica's force says an update
#: was sent in a slot not heard yet (``suspect``: the row is shown concealed, :func:`lefo.conceal.k_mirror.mirror_suspect`; 0: never).
DEFAULTS = dict(velocity_k=_LINK.velocity_deadband.k, velocity_floor=_LINK.velocity_deadband.floor,
                position_cap=_LINK.position_cap_m, hysteresis=ContactParams().hysteresis,
                epsilon=ContactParams().epsilon_m, f_on=0.2, normal_ratio=1.2, velocity_window=15, dt=1e-3,
                cut_margin=5e-4, goal_tol=2e-5, f_max=FalconParams().max_force_n,
                force_k=_LINK.force_deadband.k, force_floor=_LINK.force_deadband.floor, suspect=1.0)
#: Candidate forward lags (rows) and friction coefficients tried on the training part.
LAGS = (1, 2, 3)
MU_STATIC = (0.3, 0.6, 1.0, 1.5)
MU_DYNAMIC_FRACTION = (0.5, 0.7, 0.9)
#: Candidate weights of the goal one row older than lag_f (the forward jitter), tried with each lag.
JITTER_WEIGHTS = (0.0, 0.25, 0.5, 0.75)
#: Fewest validation rows of a (regime, horizon) for its own blend weights (else the ridge alone).
MIN_ROWS = 30


class MirrorModel(Predictor):
    """Replica of the robot side (deadband sender, link lag, finger proxy in the estimated solid).

    Args:
        spec: the run's window spec; its side must be ``"human"``.
        horizons: H of the blend weights and of the direct fallback.
        **params: overrides of :data:`DEFAULTS`.
    """

    name = "mirror"

    def __init__(self, spec: WindowSpec, horizons: int = 64, **params) -> None:
        super().__init__(spec)
        if spec.side != "human":
            raise ConfigError(f"{self.name} replicates the robot's side from the operator's own rows: it runs "
                              f"on the human side only; got side {spec.side!r}")
        unknown = set(params) - set(DEFAULTS)
        if unknown:
            raise ConfigError(f"{self.name}: unknown parameters {sorted(unknown)}; expected some of {sorted(DEFAULTS)}")
        if not isinstance(horizons, (int, np.integer)) or horizons < 1:
            raise ConfigError(f"{self.name}: horizons must be an integer >= 1; got {horizons!r}")
        self.horizons = int(horizons)
        self.params = {**DEFAULTS, **params}

    # --- packing ------------------------------------------------------------------------
    def _pack(self, lag, k, fmax, mus, mud, lo=None, hi=None, beta=None, jitter=0.0) -> tuple[np.ndarray, np.ndarray]:
        p, H = self.params, self.horizons
        dk = self.direct_.kernel(lo, hi)
        bm, bd = beta if beta is not None else (np.zeros((k_mirror.N_REGIMES, H, N_FEATURES)),) * 2
        head = np.array([lag, H, k_mirror.IP_HEAD, 0, p["velocity_window"]], dtype=np.int64)
        fp = np.concatenate([envelope_prefix(lo, hi),
                             [p["velocity_k"], p["velocity_floor"], p["position_cap"], k, fmax, mus, mud,
                              p["hysteresis"], p["epsilon"], p["f_on"], p["normal_ratio"], p["dt"], p["cut_margin"], jitter, p["goal_tol"],
                              p["force_k"], p["force_floor"], p["suspect"]],
                             bm.ravel(), bd.ravel(), dk.fp])
        head[3] = fp.size - dk.fp.size
        no_shadow = np.array([k_shadow.NO_SHADOW] + [0] * (k_shadow.SHADOW_HEAD - 1), dtype=np.int64)
        return np.concatenate([head, dk.ip, no_shadow]), fp

    def _state(self) -> np.ndarray:
        return np.zeros(k_mirror.state_size(self.direct_.kernel().st0.size))

    def _trace(self, part: ReceiverPart, ip, fp) -> tuple[np.ndarray, np.ndarray]:
        rows = np.zeros((len(part), N_FEATURES))
        regime = np.zeros(len(part), dtype=np.int64)
        k_mirror_fit.mirror_trace(ip, fp, self._state(), part.own, part.view, rows, regime)
        return rows, regime

    # --- fitting ------------------------------------------------------------------------
    def fit(self, train: Trace, val: Trace | None = None) -> "MirrorModel":
        if not isinstance(train, Trace) or not isinstance(val, Trace):
            raise DataError(f"{self.name}.fit needs the training and validation parts as lefo Traces")
        return self.fit_parts(ReceiverPart.from_trace(train, "human"), ReceiverPart.from_trace(val, "human"))

    def _position_error(self, train: ReceiverPart, ok: np.ndarray, ip, fp) -> float:
        """The replica fit's criterion: its squared position error on the rows ``ok`` of ``train``."""
        rows, _ = self._trace(train, ip, fp)
        return float(((rows[ok, 0:3] - train.true[ok, 0:3]) ** 2).sum())

    def _fit_replica(self, train: ReceiverPart) -> None:
        """lag_f, the jitter weight and (μs, μd) by the replica's position error on the training
        part; then k, f_max. (lag, weight) are chosen together: a link that delivers in 1 or 2 rows
        about equally is lag 1 with weight ½, which neither lag alone approaches (chosen one after
        the other, tapping_z took lag 2 and weight 0: the replica's contact force 0.071 N RMSE on
        validation against 0.056 N)."""
        w = self.spec.window
        ok = train.continuous_rows(w)  # rows with a window of their own trial behind

        def best_of(candidates, pack):
            best = (np.inf, None)
            for c in candidates:
                err = self._position_error(train, ok, *pack(*c))
                if err < best[0]:
                    best = (err, c)
            return best[1]

        # friction at each lag without the jitter's mix, then the lag and its mix together at that
        # friction, then the friction again at the lag and mix taken
        _, mus, mud = best_of([(lag, m, f * m) for lag, m, f in itertools.product(LAGS, MU_STATIC, MU_DYNAMIC_FRACTION)],
                              lambda lag, m, d: self._pack(lag, 0.0, np.inf, m, d))
        self.lag_, self.jitter_ = best_of(list(itertools.product(LAGS, JITTER_WEIGHTS)),
                                          lambda lag, wj: self._pack(lag, 0.0, np.inf, mus, mud, jitter=wj))
        self.mu_s_, self.mu_d_ = best_of([(m, f * m) for m, f in itertools.product(MU_STATIC, MU_DYNAMIC_FRACTION)],
                                         lambda m, d: self._pack(self.lag_, 0.0, np.inf, m, d, jitter=self.jitter_))
        # the device's limit, not the largest force of the training part: a closed loop with losses
        # presses harder (holding: 2.66 N in training, 3.8 N under loss; a clamp there cost 1.1 N)
        self.fmax_ = float(self.params["f_max"])
        rows, regime = self._trace(train, *self._pack(self.lag_, 1.0, np.inf, self.mu_s_, self.mu_d_, jitter=self.jitter_))
        d, f = rows[:, 6:9], train.true[:, 6:9]  # d = P − G (k = 1, unclamped)
        on = (regime == 2) & (np.linalg.norm(f, axis=1) < 0.98 * self.fmax_) & ok
        den = (d[on] ** 2).sum()
        self.k_ = float((d[on] * f[on]).sum() / den) if on.sum() >= 10 and den > 0 else 0.0

    def fit_parts(self, train: ReceiverPart, val: ReceiverPart) -> "MirrorModel":
        """Fit on what the receiver had (see :class:`~lefo.predictors.receiver.ReceiverPart`)."""
        if RING != k_mirror.RING_ROWS:
            raise ConfigError(f"{self.name}: the replica's rings ({k_mirror.RING_ROWS}) must match RING ({RING})")
        H = self.horizons
        self.direct_ = DirectRidge(self.spec, horizons=H, own_delay=1).fit_parts(train, val)
        self._fit_replica(train)
        both, first, m, keep = validation_sweep(self.name, train, val, H, self.spec.window)
        ip, fp = self._pack(self.lag_, self.k_, self.fmax_, self.mu_s_, self.mu_d_, jitter=self.jitter_)
        pred = np.zeros((m, H, N_FEATURES))
        regime = np.zeros((m, H), dtype=np.int64)
        k_mirror_fit.mirror_sweep(ip, fp, self._state(), self._state(), both.own, both.view, first, H, pred, regime)
        self.beta_ = self._blend(both.own, both.view, both.true, first + np.flatnonzero(keep), pred[keep], regime[keep])
        logger.info("%s: lag %d (+1 at %.2f), mu %.2f/%.2f, k %.0f N/m, f_max %.2f N, beta_m mean per regime %s",
                    self.name, self.lag_, self.jitter_, self.mu_s_, self.mu_d_, self.k_, self.fmax_,
                    np.round(self.beta_[0].mean(axis=(1, 2)), 2))
        return self

    def _blend(self, own, view, true, j, pred, regime) -> tuple[np.ndarray, np.ndarray]:
        """(βm, βd) (N_REGIMES, H, 9): per regime, horizon and feature, on the validation anchors.

        In two stages: βm shrinks the replica's change from hold toward hold
        (:func:`~lefo.predictors.gating.shrinkage`), then βd ≤ 1 − βm does the same for the ridge
        on what the replica left. A regime with fewer than MIN_ROWS validation anchors at a
        horizon takes the weights fitted on all of that horizon's anchors, except regime 0 (no
        face seen: the replica has no environment), which keeps the ridge alone. A joint
        least-squares mix (:func:`~lefo.predictors.gating.blend`) splits the weight between the two where both are near exact on validation, and where the
        ridge then meets inputs outside its envelope (it holds) only βm of the replica is left:
        measured on horizontal_movement_fast, 0.61 × hold's position error against 0.02."""
        H = self.horizons
        bm = np.zeros((k_mirror.N_REGIMES, H, N_FEATURES))
        bd = np.ones((k_mirror.N_REGIMES, H, N_FEATURES))  # too few rows in all: the (gated) ridge alone
        hold = view[j]
        direct = self.direct_.predict_horizons(own, view, j, own_delay=1)  # own rows up to j + h − 1
        for h in range(1, H + 1):
            d = direct(h)

            def fit(sel: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
                a, b, y = pred[sel, h - 1] - hold[sel], d[sel] - hold[sel], true[j[sel] + h] - hold[sel]
                m = shrinkage(a, y)  # the replica first: it models the cause
                return m, np.minimum(shrinkage(b, y - m * a), 1.0 - m)  # the ridge on the rest

            pooled = fit(np.ones(len(j), dtype=bool)) if len(j) >= MIN_ROWS else (bm[0, h - 1], bd[0, h - 1])
            for g in range(k_mirror.N_REGIMES):
                sel = regime[:, h - 1] == g
                if sel.sum() >= MIN_ROWS:
                    bm[g, h - 1], bd[g, h - 1] = fit(sel)
                elif g > 0:
                    # a regime validation barely saw (free air in a dataset that holds contact) takes
                    # the weights of all the horizon's rows; the ridge alone there had the slow
                    # tap-and-hold's operator force at 0.36 × hold at burst 20 (0.19 with these,
                    # the full closed-loop sweep)
                    bm[g, h - 1], bd[g, h - 1] = pooled
        return bm, bd

    # --- predictions --------------------------------------------------------------------
    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """One step from windows: the replica starts fresh and sees only each window's rows (in a
        stream it sees the whole history; use :meth:`kernel` there)."""
        return windows_one_step(self.kernel(), human_win, robot_win)

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        ip, fp = self._pack(self.lag_, self.k_, self.fmax_, self.mu_s_, self.mu_d_, lo, hi, self.beta_, self.jitter_)
        return ConcealKernel(name=self.name, side=self.side, kind=MIRROR, window=self.spec.window, ip=ip, fp=fp,
                             wp=np.zeros(1, dtype=np.float32), st0=self._state())
