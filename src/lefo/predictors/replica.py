"""The robot side's replica of the force the operator's device displays, and the hand's response.

The human row's force is the robot's own force as the human's receiver holds it: sent by the
backward Weber deadband, delayed by the link. The robot side knows its own force rows, so while
the human stream is lost it rebuilds that force from them (:class:`ReplicaParams`, the compiled
form in :mod:`lefo.conceal.k_replica`, whose docstring defines the features) and the deviation of
the hand it drives through the arm's impedance M ë + B ė + K e = F_displayed.

This module is the numpy path (vectorised over concealments, written independently of the
compiled one; ``sent`` gives it the sender's log the compiled path reads from the kernel's
state) and the fit of the replica's lag and jitter mix: the delay, in rows, between the robot's
force and the human row that shows it, and the weight of one row more, chosen on the training
part (which has no log: a loss-free run, with no re-sends for the copy to miss).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..conceal.k_replica import REPLICA_IP, SENT_RING, n_replica_features, replica_fp_size
from ..conceal.kernel import RING
from ..errors import ConfigError
from ..network.deadband import DeadbandConfig
from ..sim.link import LinkParams
from ..sim.operator import OperatorParams

__all__ = ["ReplicaParams", "replica_features", "fit_lag", "LAGS"]

#: Lags (rows) the fit chooses from: the backward link's 1–2 ms, and one more for the receiver.
LAGS = (1, 2, 3)


@dataclass(frozen=True)
class ReplicaParams:
    """Parameters of the replica (defaults: the simulator's link and operator)."""

    lag: int = 2                      # rows between the robot's force and the human row showing it
    velocity_window: int = 15         # rows of the device's backward-difference velocity
    deadband: DeadbandConfig = LinkParams().force_deadband  # the backward sender's Weber rule (N)
    dt_s: float = 1e-3
    mass_kg: float = OperatorParams().mass_kg
    grips: tuple[float, ...] = (0.5,)  # grip levels in [0, 1] whose arm response is a feature
    mix: float = 0.0                  # weight of the display lag + 1 rows behind (the link's jitter)

    def __post_init__(self) -> None:
        if not (isinstance(self.lag, int) and self.lag >= 1 and isinstance(self.velocity_window, int)
                and self.velocity_window >= 1):
            raise ConfigError(f"ReplicaParams: lag and velocity_window must be integers >= 1 (rows); got "
                              f"{self.lag!r}, {self.velocity_window!r}")
        if not all(0.0 <= g <= 1.0 for g in self.grips):
            raise ConfigError(f"ReplicaParams.grips must lie in [0, 1]; got {self.grips!r}")
        if not 0.0 <= self.mix <= 1.0:
            raise ConfigError(f"ReplicaParams.mix must lie in [0, 1]; got {self.mix!r}")

    def arm(self) -> np.ndarray:
        """(n_grip, 2): (B N·s/m, K N/m) per grip level."""
        op = OperatorParams()
        return np.array([[op.damping_at(g), op.stiffness_at(g)] for g in self.grips], dtype=np.float64)

    @property
    def n_features(self) -> int:
        return n_replica_features(len(self.grips))

    def ip(self) -> np.ndarray:
        out = np.array([self.lag, self.velocity_window, len(self.grips)], dtype=np.int64)
        assert out.size == REPLICA_IP
        return out

    def fp(self) -> np.ndarray:
        out = np.concatenate([[self.deadband.k, self.deadband.floor, self.dt_s, self.mass_kg, self.mix],
                              self.arm().ravel()])
        assert out.size == replica_fp_size(len(self.grips))
        return out.astype(np.float64)


def _weber(f: np.ndarray, last: np.ndarray, cfg: DeadbandConfig) -> np.ndarray:
    """(m,) ‖f − last‖ > max(k‖last‖, floor)."""
    thr = np.maximum(cfg.k * np.linalg.norm(last, axis=1), cfg.floor)
    return np.linalg.norm(f - last, axis=1) > thr


def _display(own: np.ndarray, rem: np.ndarray, j: np.ndarray, o: np.ndarray, h: np.ndarray, lag: int,
             cfg: DeadbandConfig, sent: np.ndarray | None) -> np.ndarray:
    """(m, h_max + 1, 3) the display lag rows behind the robot's sends, D(j + u)."""
    last = rem[j, 6:9].copy()
    if sent is not None:  # D(j): the newest own row sent by j − lag, where there is one
        top = np.minimum(j - lag, o)
        newest = np.maximum.accumulate(np.where(sent, np.arange(len(sent)), -1))
        p = np.where(top >= 0, newest[np.clip(top, 0, len(sent) - 1)], -1)
        found = (p >= 0) & (top - p < SENT_RING) & (o - p < RING)  # as far back as the rings reach
        last[found] = own[p[found], 6:9]
    out = np.empty((j.size, int(h.max()) + 1, 3))
    out[:, 0] = last
    for u in range(1, int(h.max()) + 1):
        q = j + u - lag  # the one own row that becomes visible to the replica at j + u
        seen = (u <= h) & (q <= o)
        qc = np.clip(q, 0, len(own) - 1)
        fire = seen & (sent[qc] if sent is not None else _weber(own[qc, 6:9], last, cfg))
        last[fire] = own[q[fire], 6:9]
        out[:, u] = last
    return out


def replica_force(own: np.ndarray, rem: np.ndarray, j: np.ndarray, o: np.ndarray, r: np.ndarray,
                  params: ReplicaParams, sent: np.ndarray | None = None) -> np.ndarray:
    """(m, h_max + 1, 3) the replica F̂(j + u), u = 0 … max(r − j) (rows after r: undefined):
    the displays lag and lag + 1 rows behind, mixed by ``params.mix``.

    ``sent`` (bool, one per own row): the rows the backward sender sent, as its log says; None:
    the deadband's rule decides, as a copy of the sender."""
    h = r - j
    near = _display(own, rem, j, o, h, params.lag, params.deadband, sent)
    if params.mix == 0.0:
        return near
    far = _display(own, rem, j, o, h, params.lag + 1, params.deadband, sent)
    return (1.0 - params.mix) * near + params.mix * far


def replica_features(own: np.ndarray, rem: np.ndarray, j, o, r, params: ReplicaParams,
                     sent: np.ndarray | None = None) -> np.ndarray:
    """(m, 3 + 6 n_grip) the replica's features of the concealments of rows r (see
    :mod:`lefo.conceal.k_replica`): F̂(r) − rem[j, 6:9]; per grip Δe(r) and its device velocity
    (``sent``: as in :func:`replica_force`)."""
    j, o, r = (np.atleast_1d(np.asarray(a, dtype=np.int64)) for a in (j, o, r))
    h = r - j
    m = j.size
    force = replica_force(own, rem, j, o, r, params, sent)
    delta = force - force[:, :1]  # ΔF(j + u), 0 at u = 0
    rows = np.arange(m)
    parts = [force[rows, h] - rem[j, 6:9]]  # the change from hold
    dt, vw = params.dt_s, params.velocity_window
    for damp, stiff in params.arm():
        e = np.zeros((m, 3))
        de = np.zeros((m, 3))
        e_back = np.zeros((m, 3))
        for u in range(int(h.max())):  # step over [j + u, j + u + 1): e becomes the deviation at j + u + 1
            go = (u < h)[:, None]
            acc = (delta[:, u] - damp * de - stiff * e) / params.mass_kg
            de = np.where(go, de + acc * dt, de)
            e = np.where(go, e + de * dt, e)
            at_back = (j + u + 1 == r - vw)[:, None]
            e_back = np.where(at_back, e, e_back)
        parts += [e, (e - e_back) / (vw * dt)]
    return np.concatenate(parts, axis=1)


def fit_lag(own: np.ndarray, rem: np.ndarray, true: np.ndarray, anchors: np.ndarray, o_delay: int,
            params: ReplicaParams, horizons: tuple[int, ...] = (1, 4, 16)) -> ReplicaParams:
    """The lag of :data:`LAGS` and the jitter mix whose replica is nearest the true human force
    (training part): for each lag the mix is the least-squares weight of the display one row
    further behind, clipped to [0, 1]."""
    best, best_err = params, np.inf
    for lag in LAGS:
        near, far, y = [], [], []
        for h in horizons:
            j = anchors[anchors + h < len(true)]
            r = j + h
            o = np.maximum(r - o_delay, j)
            rows = np.arange(j.size)
            near.append(_display(own, rem, j, o, r - j, lag, params.deadband, None)[rows, h])
            far.append(_display(own, rem, j, o, r - j, lag + 1, params.deadband, None)[rows, h])
            y.append(true[r, 6:9])
        a, b, t = (np.concatenate(v) for v in (near, far, y))
        d = b - a
        dd = float((d * d).sum())
        mix = float(np.clip((d * (t - a)).sum() / dd, 0.0, 1.0)) if dd > 0.0 else 0.0
        err = float((((1.0 - mix) * a + mix * b - t) ** 2).sum())
        if err < best_err:
            chosen = (lag + 1, 0.0) if mix == 1.0 else (lag, mix)  # the same replica, named by its lag
            best = ReplicaParams(chosen[0], params.velocity_window, params.deadband, params.dt_s,
                                 params.mass_kg, params.grips, chosen[1])
            best_err = err
    return best
