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

import collections
import copy
import logging
import threading

import numpy as np
import scipy.linalg
from threadpoolctl import threadpool_limits

from ..conceal.k_replica import SENT_STATE
from ..conceal.k_direct import GATE_STATE, n_direct_features, n_robot_own_features, pack_direct, pack_robot_own
from ..conceal.kernel import DIRECT, ConcealKernel, envelope_prefix
from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..trace import Trace
from ..windows import WindowSpec
from .base import Predictor
from .gating import Envelope, shrinkage
from .receiver import ReceiverPart
from .replica import ReplicaParams, fit_lag, replica_features, replica_force

__all__ = ["DirectRidge", "HorizonFeatures", "direct_features", "features_at", "horizon_groups", "register_methods"]

logger = logging.getLogger(__name__)

#: Own-motion offsets d of the human side's "own row r − d" features.
HUMAN_OFFSETS = (0, 1, 2, 3, 5, 8)
#: Offsets d of the robot side's "own force at row r − d" features (with ``own_rows``).
ROBOT_OFFSETS = (1, 2, 3, 5)
#: Fits kept for reuse (:meth:`DirectRidge.fit_parts`): the settings and the parts' digests → the fitted state.
_FITS: "collections.OrderedDict[tuple, dict]" = collections.OrderedDict()
FIT_CACHE = 4
_FITS_LOCK = threading.Lock()
#: Held by a fit while it limits the process's BLAS to one thread.
_BLAS_LOCK = threading.RLock()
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
                offsets: tuple[int, ...] | None, replica: ReplicaParams | None = None) -> np.ndarray:
    """(m, D) features of the concealment of rows r from real remote rows ≤ j and own rows ≤ o
    (``replica``: the robot side's own-row block 6r of :mod:`lefo.conceal.k_direct`, ``offsets``
    then its own-force offsets)."""
    j, o, r = (np.asarray(a, dtype=np.int64) for a in (j, o, r))
    b = np.minimum(j, o)
    rem_hist = rem[j[:, None] + np.arange(-window + 1, 1)]
    own_hist = own[b[:, None] + np.arange(-window + 2, 1)]
    future = None
    q = np.clip(r[:, None] - np.asarray(offsets or (0,))[None, :], b[:, None], o[:, None])
    if offsets and replica is None:
        future = own[q][:, :, 0:6]
    x = direct_features(rem_hist, own_hist, future)
    if replica is None:
        return x
    own_force = (own[q][:, :, 6:9] - own[b][:, None, 6:9]).reshape(j.size, -1) if offsets else np.zeros((j.size, 0))
    return np.concatenate([x, own_force, replica_features(own, rem, j, o, r, replica)], axis=1)


class HorizonFeatures:
    """The features of :func:`features_at` and the targets at anchors ``j`` of one part, for the
    concealment of rows j + h, h = 1 … ``horizons``, as :meth:`DirectRidge.fit_parts` reads them
    (own rows up to o = max(j + h − own_delay, j), or j; so b = min(j, o) = j).

    What does not depend on h is built once: the window blocks, and the replica's display along
    each anchor's whole path (its value at row j + h is the same whichever later row is
    concealed: the deadband's sends up to j + h and the rows visible to it do not depend on the
    rows after, since the replica's lag ≥ 1 ≥ own_delay). :meth:`at` then gives, bit for bit,
    what :func:`features_at` gives for that horizon (tested); the per-horizon calls had made the
    replica's fit quadratic in H. With an arm response (``grips``) the replica is still built per
    horizon."""

    def __init__(self, pred: "DirectRidge", own: np.ndarray, view: np.ndarray, j: np.ndarray,
                 true: np.ndarray | None = None, own_delay: int | None = None) -> None:
        self.own, self.view, self.true, self.j = own, view, true, np.asarray(j, dtype=np.int64)
        self.window, self.offsets, self.replica = pred.spec.window, pred.offsets, pred.replica_
        self.pred = pred
        self.own_delay = pred.own_delay if own_delay is None else int(own_delay)
        w, j = self.window, self.j
        rem_hist = view[j[:, None] + np.arange(-w + 1, 1)]
        own_hist = own[j[:, None] + np.arange(-w + 2, 1)]
        self.static = direct_features(rem_hist, own_hist, None)
        self.force = None
        if (self.replica is not None and not self.replica.grips and self.replica.lag >= self.own_delay
                and j.size and int(j.max()) + pred.horizons < len(own)):
            r = j + pred.horizons  # (with an arm response: per horizon)
            self.force = replica_force(own, view, j, self.own_bound(r), r, self.replica)

    @classmethod
    def of_part(cls, pred: "DirectRidge", part: ReceiverPart, j: np.ndarray) -> "HorizonFeatures":
        """Features and targets of a fitting part's anchors."""
        return cls(pred, part.own, part.view, j, part.true)

    def own_bound(self, r: np.ndarray) -> np.ndarray:
        """The newest own row o the receiver reads when concealing rows r."""
        return self.pred.own_bound(self.j, r, self.own_delay)

    def at(self, h: int) -> tuple[np.ndarray, np.ndarray | None]:
        """(x, y): the features of the concealment of rows j + h, and its targets (None without
        the truth)."""
        own, view, j = self.own, self.view, self.j
        r = j + h
        o = self.own_bound(r)
        y = None if self.true is None else self.true[r] - view[j]
        if self.replica is None and not self.offsets:
            return self.static, y
        q = np.clip(r[:, None] - np.asarray(self.offsets or (0,))[None, :], j[:, None], o[:, None])
        own_q = own[q]
        if self.replica is None:
            dyn = (own_q[:, :, 0:6] - own[j][:, None, 0:6]).reshape(j.size, -1)
            return np.concatenate([self.static, dyn], axis=1), y
        own_force = ((own_q[:, :, 6:9] - own[j][:, None, 6:9]).reshape(j.size, -1) if self.offsets
                     else np.zeros((j.size, 0)))
        if self.force is None:
            rep = replica_features(own, view, j, o, r, self.replica)
        else:
            rep = self.force[np.arange(j.size), h] - view[j, 6:9]
        return np.concatenate([self.static, own_force, rep], axis=1), y


def horizon_groups(j: np.ndarray, o: np.ndarray, r: np.ndarray, horizons: int, window: int):
    """(k, sel) for each model index k = min(r − j, H) − 1 in use: sel the indices of the rows
    concealed with it, among those with a full window behind j and min(j, o) (the others hold)."""
    hh = np.minimum(r - j, horizons) - 1
    ok = (j >= window) & (np.minimum(j, o) >= window)
    for k in np.unique(hh[ok]):
        yield int(k), np.flatnonzero(ok & (hh == k))


class DirectRidge(Predictor):
    """Ridge regression per horizon on increments at the last received sample, gated to hold.

    Args:
        spec: the run's window spec (its ``window`` is the history w, ≥ 3).
        horizons: H, the number of per-horizon models (beyond H the H-th is used).
        stride: use every ``stride``-th training row as an anchor (1: all), on top of the parts' own
            ``anchor_stride`` (:class:`~lefo.predictors.receiver.ReceiverPart`), which also thins
            the validation anchors.
        margin: envelope margin (× the training range of each feature).
        own_delay: the side is fitted to see its own rows up to r − own_delay when concealing
            row r (1: the closed loop's receivers, which decide row r before storing own row r;
            0: the replay boundary, own rows up to the concealed row).
        own_rows: robot side: also read own rows up to o (block 6r of
            :mod:`lefo.conceal.k_direct`): the own force at ``ROBOT_OFFSETS`` and its replica as
            the operator's device displays it (:mod:`lefo.predictors.replica`), which predict the
            human row's force; and, with ``arm_grip``, the arm's response to that force, added
            to the position and velocity with the physics' weight 1 (a fitted weight would learn, from a loss-free
            run, the loop's echo of the true position in the robot's force, which a loss run
            does not have). False: own rows up to min(j, o) only.
        arm_grip: the grip level in [0, 1] of that arm response (None, the default: no arm
            response; in the closed loop, 10 % loss, 2 seeds, nine datasets, grip 0.5 was no better
            on the mean and up to 0.08 worse on tapping_max_stiffness_yz's position at burst 20).
    """

    name = "ridge-direct"

    def __init__(self, spec: WindowSpec, horizons: int = 64, stride: int = 1, margin: float = 0.25,
                 own_delay: int = 1, own_rows: bool = True, arm_grip: float | None = None) -> None:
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
        if arm_grip is not None and not (isinstance(arm_grip, (int, float)) and 0.0 <= arm_grip <= 1.0):
            raise ConfigError(f"{self.name}: arm_grip must be a grip level in [0, 1] or None; got {arm_grip!r}")
        self.own_rows = bool(own_rows) and self.side == "robot"
        self.arm_grip = None if arm_grip is None else float(arm_grip)
        self.replica_ = ReplicaParams(grips=() if arm_grip is None else (float(arm_grip),)) if self.own_rows else None

    @property
    def offsets(self) -> tuple[int, ...] | None:
        if self.side == "human":
            return HUMAN_OFFSETS
        return ROBOT_OFFSETS if self.own_rows else None

    @property
    def n_features(self) -> int:
        """D, the length of the feature vector."""
        w = self.spec.window
        if self.own_rows:
            return n_direct_features(w, 0) + n_robot_own_features(len(ROBOT_OFFSETS), len(self.replica_.grips))
        return n_direct_features(w, len(self.offsets or ()))

    def own_bound(self, j: np.ndarray, r: np.ndarray, own_delay: int | None = None) -> np.ndarray:
        """o, the newest own row the loop's receiver reads when concealing rows r from real remote
        rows ≤ j: r − own_delay (the fit's unless given), not before j, on the human side and the
        robot side with own rows; j otherwise."""
        if self.side == "human" or self.own_rows:
            return np.maximum(r - (self.own_delay if own_delay is None else own_delay), j)
        return j

    def _anchors(self, part: ReceiverPart) -> np.ndarray:
        w, n = self.spec.window, len(part)
        j = part.anchors(w, self.horizons)
        if n < w + self.horizons + 2 or j.size < 2:
            raise DataError(f"fitting {self.name} with a window of {w} and {self.horizons} horizons needs at "
                            f"least {w + self.horizons + 2} rows per part within one trial; got {n} rows"
                            + (f" in {len(part.starts)} trials" if part.starts else ""))
        return j

    def fit(self, train: Trace, val: Trace | None = None) -> "DirectRidge":
        if not isinstance(train, Trace) or not isinstance(val, Trace):
            raise DataError(f"{self.name}.fit needs the training and validation parts as lefo Traces "
                            f"(the validation part picks the ridge strength and the shrinkage)")
        return self.fit_parts(ReceiverPart.from_trace(train, self.side), ReceiverPart.from_trace(val, self.side))

    def fit_parts(self, train: ReceiverPart, val: ReceiverPart) -> "DirectRidge":
        """Fit on what a receiver had (:class:`~lefo.predictors.receiver.ReceiverPart`): features
        from its own rows and its view of the remote rows, targets the remote truth. The same
        fit on the same parts (the methods that blend with this one each fit it) is taken from
        a small cache of the last fits in this process, a copy of the fitted state."""
        key = (self._settings(), train.digest(), val.digest())
        with _FITS_LOCK:  # fits in threads of one process: one look-up or one insertion at a time
            cached = _FITS.get(key)
            if cached is not None:
                _FITS.move_to_end(key)
        if cached is not None:
            self.__dict__.update(copy.deepcopy(cached))
            return self
        # one BLAS thread: the fit is then the same whatever threads the caller's process has (a
        # threaded eigendecomposition rounds differently; the sweep's workers run one thread), and
        # faster: the 400 x 400 problems ran 2.4x slower on this machine's two threads, idle. The
        # limit is the process's, so fits in threads take turns (one thread's restoring it would
        # otherwise let another's fit finish on more threads)
        with _BLAS_LOCK, threadpool_limits(1):
            self._fit_parts(train, val)
        state = copy.deepcopy({k: v for k, v in vars(self).items() if k.endswith("_")})  # the fitted state
        with _FITS_LOCK:
            _FITS[key] = state
            while len(_FITS) > FIT_CACHE:
                _FITS.popitem(last=False)
        return self

    def _settings(self) -> tuple:
        """Everything besides the data that a fit depends on."""
        return (self.spec, self.horizons, self.stride, self.margin, self.own_delay, self.own_rows, self.arm_grip)

    def _fit_parts(self, train: ReceiverPart, val: ReceiverPart) -> None:
        j_tr = self._anchors(train)[:: self.stride * train.anchor_stride]
        j_va = self._anchors(val)[:: val.anchor_stride]
        if self.own_rows:  # the replica's lag: the delay of the human row's force behind the robot's
            self.replica_ = fit_lag(train.own, train.view, train.true, j_tr, self.own_delay, self.replica_)
        H, d = self.horizons, self.n_features
        self.bias_ = np.zeros((H, N_FEATURES))
        self.weights_ = np.zeros((H, d, N_FEATURES))
        self.alpha_ = np.zeros((H, N_FEATURES))
        self.lam_ = np.zeros((H, N_FEATURES))
        env = None
        f_tr, f_va = HorizonFeatures.of_part(self, train, j_tr), HorizonFeatures.of_part(self, val, j_va)
        for h in range(1, H + 1):
            x, y = f_tr.at(h)
            xv, yv = f_va.at(h)
            e = Envelope.of(x, self.margin)
            env = e if env is None else env.union(e)
            if self.own_rows:
                self._fit_horizon_own(h - 1, x, y, xv, yv)
            else:
                self._fit_horizon(h - 1, slice(None), slice(None), x, y, xv, yv)
        self.envelope_ = env
        self.replica_alpha_ = np.zeros((H, 3))
        for h in range(1, H + 1):  # the shrinkage of the gated model: rows outside the envelope are hold
            xv, yv = f_va.at(h)
            if self.own_rows:  # the replica alone, the force's fallback outside the envelope
                self.replica_alpha_[h - 1] = shrinkage(xv[:, self._replica_col + np.arange(3)], yv[:, 6:9])
            pred = np.where(env.inside(xv)[:, None], xv @ self.weights_[h - 1] + self.bias_[h - 1], 0.0)
            self.alpha_[h - 1] = shrinkage(pred, yv)
        logger.info("%s (%s side): lambda/n per horizon %s, alpha mean %.2f", self.name, self.side,
                    np.round(np.log10(self.lam_.mean(axis=1)), 1), self.alpha_.mean())

    @property
    def _replica_col(self) -> int:
        """The column of F̂(r) − rem[j, 6:9] (robot side with own rows)."""
        return n_direct_features(self.spec.window, 0) + 3 * len(ROBOT_OFFSETS)

    def _fit_horizon_own(self, k: int, x, y, xv, yv) -> None:
        """Robot side with own rows: force from every feature but the arm's; position and velocity
        from the features of rows ≤ b, on the target less the arm's response (weight 1)."""
        base = n_direct_features(self.spec.window, 0)
        arm = self._replica_col + 3  # the arm response's columns: Δe (3), its velocity (3)
        pv = slice(0, 6)
        if self.replica_.grips:
            y, yv = y.copy(), yv.copy()
            y[:, pv] -= x[:, arm:arm + 6]
            yv[:, pv] -= xv[:, arm:arm + 6]
            self.weights_[k, arm + np.arange(6), np.arange(6)] = 1.0
        self._fit_horizon(k, slice(0, base), pv, x, y, xv, yv)
        self._fit_horizon(k, slice(0, arm), slice(6, 9), x, y, xv, yv)

    def _fit_horizon(self, k: int, cols: slice, outs: slice, x, y, xv, yv) -> None:
        """Ridge of targets y[:, outs] on features x[:, cols] into weights_[k], bias_[k], lam_[k]."""
        x, xv, y, yv = x[:, cols], xv[:, cols], y[:, outs], yv[:, outs]
        mu, sd = x.mean(0), x.std(0)
        sd = np.where(sd > 1e-12 * np.maximum(np.abs(mu), 1e-300), sd, np.inf)  # constant: no weight
        xs, ym = (x - mu) / sd, y.mean(0)
        gram = xs.T @ xs
        evals, evecs = scipy.linalg.eigh(gram)
        proj = evecs.T @ (xs.T @ (y - ym))  # (D, outputs)
        xvs = (xv - mu) / sd @ evecs  # validation features in the eigenbasis
        n = x.shape[0]
        best = np.full(y.shape[1], np.inf)
        coef = np.zeros((x.shape[1], y.shape[1]))
        lam_k = np.zeros(y.shape[1])
        for lam in LAMBDA_GRID:
            c = proj / (np.maximum(evals, 0.0)[:, None] + lam * n)  # eigenbasis coefficients
            err = ((xvs @ c + ym - yv) ** 2).mean(0)
            better = err < best
            best = np.where(better, err, best)
            coef[:, better] = c[:, better]
            lam_k[better] = lam
        w_std = evecs @ coef  # standardised-feature weights
        self.weights_[k, cols, outs] = w_std / sd[:, None]
        self.bias_[k, outs] = ym - (mu / sd) @ w_std
        self.lam_[k, outs] = lam_k

    # --- predictions --------------------------------------------------------------------
    def predict_at(self, own: np.ndarray, rem: np.ndarray, j, o, r) -> np.ndarray:
        """(m, 9) concealments of rows r (numpy path of the kernel; rem rows after j unused)."""
        j, o, r = (np.atleast_1d(np.asarray(a, dtype=np.int64)) for a in (j, o, r))
        out = rem[j].astype(np.float64)
        for k, sel in horizon_groups(j, o, r, self.horizons, self.spec.window):
            x = features_at(own, rem, j[sel], o[sel], r[sel], self.spec.window, self.offsets, self.replica_)
            self._add_delta(out, sel, k, x)
        return out

    def predict_horizons(self, own: np.ndarray, rem: np.ndarray, j, own_delay: int | None = None):
        """A function h ↦ (m, 9) concealments of rows j + h, h = 1 … H, by the loop receiver's
        rule for its own rows (o = max(j + h − own_delay, j), or j; ``own_delay`` defaults to the
        fit's): what :meth:`predict_at` gives for them, bit for bit (tested), with the features
        that do not depend on h built once (:class:`HorizonFeatures`). The blended methods' fits
        read every horizon at the same anchors."""
        j = np.atleast_1d(np.asarray(j, dtype=np.int64))
        feats = HorizonFeatures(self, own, rem, j, own_delay=own_delay)

        def at(h: int) -> np.ndarray:
            r = j + h
            o = feats.own_bound(r)
            out = rem[j].astype(np.float64)
            x = feats.at(h)[0]
            for k, sel in horizon_groups(j, o, r, self.horizons, self.spec.window):  # one model k for all rows
                self._add_delta(out, sel, k, x if sel.size == j.size else x[sel])
            return out

        return at

    def _add_delta(self, out: np.ndarray, sel: np.ndarray, k: int, x: np.ndarray) -> None:
        """out[sel] += the gated model k's change from hold on features x (of rows sel)."""
        inside = self.envelope_.inside(x)
        delta = self.alpha_[k] * (x @ self.weights_[k] + self.bias_[k])
        out[sel[inside]] += delta[inside]
        if self.own_rows:  # outside: the force follows the replica alone
            rep = self.replica_alpha_[k] * x[:, self._replica_col + np.arange(3)]
            out[sel[~inside], 6:9] += rep[~inside]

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
        if self.own_rows:  # rows t − w … t − 1 of both sides, one window after the other: j = o = t − 1
            m = human_win.shape[0]
            j = np.arange(m) * w + w - 1
            own_flat, rem_flat = robot_win.reshape(m * w, -1), human_win.reshape(m * w, -1)
            x = np.concatenate([x, np.zeros((m, 3 * len(ROBOT_OFFSETS))),
                                replica_features(own_flat, rem_flat, j, j, j + 1, self.replica_)], axis=1)
        delta = self.alpha_[0] * (x @ self.weights_[0] + self.bias_[0])
        inside = self.envelope_.inside(x)[:, None]
        out = rem_hist[:, -1, :] + np.where(inside, delta, 0.0)
        if self.own_rows:
            out[:, 6:9] += np.where(inside, 0.0, self.replica_alpha_[0] * x[:, self._replica_col + np.arange(3)])
        return out

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        offsets = np.asarray(self.offsets or (), dtype=np.int64)
        fitted = (envelope_prefix(lo, hi), self.bias_, self.alpha_, self.weights_, self.envelope_.lo, self.envelope_.hi)
        if self.own_rows:
            ip, fp = pack_robot_own(self.spec.window, self.horizons, offsets, self.replica_.ip(), self.replica_.fp(),
                                    self.replica_alpha_, *fitted)
            scratch = N_FEATURES + 6 * len(self.replica_.grips) + SENT_STATE  # then the sent log
        else:
            ip, fp = pack_direct(self.spec.window, self.horizons, self.side == "human", offsets, *fitted)
            scratch = N_FEATURES
        d = self.weights_.shape[1]
        st0 = np.zeros(d + scratch + GATE_STATE)  # the online gate's sums start empty (g = 1)
        return ConcealKernel(name=self.name, side=self.side, kind=DIRECT, window=self.spec.window,
                             ip=ip, fp=fp, wp=np.zeros(1, dtype=np.float32), st0=st0)


def register_methods(register, method) -> None:
    """Register this module's methods (called once by :mod:`lefo.registry`)."""
    register(method("ridge-direct", "ridge per horizon 1…H on increments at the last received sample, "
                    "gated to hold (validation shrinkage + training envelope)", DirectRidge, fitted_on="train+val"))
