"""Compiled form of the direct multi-step linear concealer (kind ``DIRECT``).

One linear model per horizon h = 1 … H, applied to a feature vector built at the newest real
remote row j (nothing predicted is fed back). The features, in order (w = window):

1. remote increments ``rem[j−i] − rem[j]``, i = 1 … w−1, all 9 features (i-major);
2. the remote row's velocity and force, ``rem[j, 3:9]``;
3. own increments ``own[b−i] − own[b]``, i = 1 … w−2, with b = min(j, o);
4. ``own[b, 3:9]``;
5. ``own[b, 0:3] − rem[j, 0:3]`` (m): where this side is relative to the remote one;
6. human side only (the leader's advantage): for each offset d, the own position and
   velocity at row q = clamp(r − d, b, o), as ``own[q, 0:6] − own[b, 0:6]``. The own force
   is never read after b (it is the lost signal itself).
6r. robot side with own rows (``human`` = 2, :data:`ROBOT_OWN`): for each offset d, the own
   force at q = clamp(r − d, b, o), as ``own[q, 6:9] − own[b, 6:9]``; then the replica of
   the force the operator's device displays and the arm's response to it
   (:mod:`lefo.conceal.k_replica`), from own rows ≤ o. The human's displayed force is the
   robot's own force, sent and delayed: the robot knows it.

Prediction: Δ[f] = bias[h, f] + Σ_i x[i] · W[h, i, f]; concealment = rem[j] + α[h, f] · Δ[f]
where α ∈ [0, 1] is the per-horizon, per-feature shrinkage toward hold chosen on validation.
When any feature leaves its training envelope [xlo, xhi], the concealment is hold (robot side
with own rows: its force is hold + α_rep[h] · (F̂(r) − hold), the replica's own shrinkage, since
the replica extrapolates nothing). Beyond H the H-th model is used.

**Online gate of the operator side's force** (kind ``DIRECT``, human side; :func:`direct_observe`
/ :func:`direct_gate`): on every real row t that is a new sample (not the same row again, as a
deadband transport holds its last update) the receiver also predicts it from row t − h_s
(h_s = :data:`GATE_H`), as if that had been the last real one, and keeps, per force feature,
exponentially forgotten sums (time constant :data:`GATE_TAU` rows) of Δ̂·Δ and Δ̂² of that shadow
prediction's change Δ̂ and the true one Δ. A concealment's force change from hold is then
× g = clip(ΣΔ̂Δ / ΣΔ̂², 0, 1), the least-squares scale on the signal as it is now (1 until
there is data). Where the model's force changes stopped meaning anything (a recording's
free-motion trial, whose force stands still about an offset while the fit was made on contact),
g falls toward 0 and the force toward hold; where they track it, g ≈ 1. The shadow reads what the
receiver has: its remote rows ≤ t − h_s and own rows ≤ t − 1 (the operator's own motion, and as
its force what its device displayed). Position and velocity, and the robot side, are not gated
(there a gate measured in the closed loop held what the model predicts well). The state is the
last ``GATE_STATE`` entries of ``st``.

``ip`` = [w, H, D, human, n_off, off_0 … off_{n_off−1}] (+ the replica's ip when human = 2)
``fp`` = [envelope (ENVELOPE) | bias (H·9) | α (H·9) | W (H·D·9) | xlo (D) | xhi (D)] (+ the
replica's fp and α_rep (H·3) when human = 2)
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..features import N_FEATURES
from .k_replica import (REPLICA_FP_HEAD, REPLICA_IP, log_kept, n_replica_features, replica_features_into, replica_fp_size,
                        sent_mark, sent_reset)

__all__ = ["n_direct_features", "n_robot_own_features", "pack_direct", "pack_robot_own", "direct_predict", "direct_features_into",
           "direct_observe", "direct_gate", "direct_reset", "direct_sent", "sent_log_at", "IP_HEAD", "ROBOT_OWN", "GATE_H", "GATE_TAU", "GATE_STATE"]

#: Leading entries of ``ip`` before the offsets.
IP_HEAD = 5
#: The online gate's shadow horizon (rows) and its forgetting time constant (rows).
GATE_H = 10
GATE_TAU = 250.0
#: The gate's entries at the end of a DIRECT kernel's ``st``: Σ Δ̂Δ (9), Σ Δ̂² (9), shadow row (9)
#: (the force's 3 of each used).
GATE_STATE = 27
#: The features the gate scales: the force.
_GATED = (6, 7, 8)
#: ``ip[3]``: 0 robot side (own rows ≤ b only), 1 human side, 2 robot side reading own rows ≤ o.
ROBOT_OWN = 2


def n_robot_own_features(n_offsets: int, n_grip: int) -> int:
    """Features the robot side's own-row block (6r) adds to :func:`n_direct_features`'s."""
    return 3 * n_offsets + n_replica_features(n_grip)


def n_direct_features(window: int, n_offsets: int) -> int:
    """Length D of the feature vector (``n_offsets`` = 0 on the robot side)."""
    return 9 * (window - 1) + 6 + 9 * (window - 2) + 6 + 3 + 6 * n_offsets


def pack_direct(window: int, horizons: int, human: bool, offsets: np.ndarray, envelope: np.ndarray,
                bias: np.ndarray, alpha: np.ndarray, weights: np.ndarray, xlo: np.ndarray,
                xhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ip, fp) of one fitted model; shapes: bias, alpha (H, 9), weights (H, D, 9), xlo/xhi (D,)."""
    offsets = np.asarray(offsets, dtype=np.int64)
    d = n_direct_features(window, offsets.size)
    assert weights.shape == (horizons, d, N_FEATURES), weights.shape
    ip = np.concatenate([np.array([window, horizons, d, int(human), offsets.size], dtype=np.int64), offsets])
    fp = np.concatenate([envelope, bias.ravel(), alpha.ravel(), weights.ravel(), xlo, xhi]).astype(np.float64)
    return ip, fp


def pack_robot_own(window: int, horizons: int, offsets: np.ndarray, replica_ip: np.ndarray, replica_fp: np.ndarray,
                   replica_alpha: np.ndarray, envelope: np.ndarray, bias: np.ndarray, alpha: np.ndarray,
                   weights: np.ndarray, xlo: np.ndarray, xhi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(ip, fp) of a robot-side model that reads own rows ≤ o (block 6r): as :func:`pack_direct`
    with ``human`` = :data:`ROBOT_OWN`, the own-force offsets, and the replica's parameters
    (:mod:`lefo.conceal.k_replica`) and its own shrinkage ``replica_alpha`` (H, 3) appended to ip
    and fp."""
    offsets = np.asarray(offsets, dtype=np.int64)
    n_grip = int(replica_ip[2])
    d = n_direct_features(window, 0) + n_robot_own_features(offsets.size, n_grip)
    assert weights.shape == (horizons, d, N_FEATURES), weights.shape
    assert replica_ip.size == REPLICA_IP and replica_fp.size == replica_fp_size(n_grip)
    assert replica_alpha.shape == (horizons, 3), replica_alpha.shape
    ip = np.concatenate([np.array([window, horizons, d, ROBOT_OWN, offsets.size], dtype=np.int64), offsets,
                         np.asarray(replica_ip, dtype=np.int64)])
    fp = np.concatenate([envelope, bias.ravel(), alpha.ravel(), weights.ravel(), xlo, xhi, replica_fp,
                         replica_alpha.ravel()])
    return ip, fp.astype(np.float64)


@nb.njit(cache=True, nogil=True)
def direct_features_into(ip, own, rem, j, o, r, x):  # pragma: no cover - compiled
    """Fill x (D,) with the features of the concealment of row r (see the module docstring)."""
    ring = rem.shape[0]
    w = ip[0]
    human = ip[3]
    n_off = ip[4]
    jj = j % ring
    b = j if j < o else o
    bb = b % ring
    k = 0
    for i in range(1, w):
        ri = (j - i) % ring
        for f in range(9):
            x[k] = rem[ri, f] - rem[jj, f]
            k += 1
    for f in range(3, 9):
        x[k] = rem[jj, f]
        k += 1
    for i in range(1, w - 1):
        oi = (b - i) % ring
        for f in range(9):
            x[k] = own[oi, f] - own[bb, f]
            k += 1
    for f in range(3, 9):
        x[k] = own[bb, f]
        k += 1
    for f in range(3):
        x[k] = own[bb, f] - rem[jj, f]
        k += 1
    if human == 1:
        for m in range(n_off):
            q = r - ip[IP_HEAD + m]
            if q < b:
                q = b
            if q > o:
                q = o
            qq = q % ring
            for f in range(6):
                x[k] = own[qq, f] - own[bb, f]
                k += 1
    return k


@nb.njit(cache=True, nogil=True)
def robot_own_into(ip, fp, fpo, own, rem, j, o, r, x, k):  # pragma: no cover - compiled
    """Block 6r into x[k:] (the replica's fp starts at fp[fpo]); return the new k."""
    ring = rem.shape[0]
    n_off = ip[4]
    b = j if j < o else o
    bb = b % ring
    for m in range(n_off):
        q = r - ip[IP_HEAD + m]
        if q < b:
            q = b
        if q > o:
            q = o
        qq = q % ring
        for f in range(6, 9):
            x[k] = own[qq, f] - own[bb, f]
            k += 1
    return replica_features_into(ip, IP_HEAD + n_off, fp, fpo, own, rem, j, o, r, x, k, x[sent_log_at(ip):])


@nb.njit(cache=True, nogil=True, inline="always")
def sent_log_at(ip):  # pragma: no cover - compiled
    """Where the robot side's sent log (:mod:`lefo.conceal.k_replica`) starts in the scratch x:
    after the D features, the 9 sums and the replica's 6 · n_grip (``human`` = 2 only)."""
    return ip[2] + 9 + 6 * ip[IP_HEAD + ip[4] + 2]


@nb.njit(cache=True, nogil=True)
def direct_sent(ip, x, t):  # pragma: no cover - compiled
    """The co-located backward sender sent own row t: into the sent log (robot side with own rows;
    ``x`` is the scratch :func:`direct_predict` gets)."""
    if ip[3] == ROBOT_OWN:
        sent_mark(x[sent_log_at(ip):], t)


@nb.njit(cache=True, nogil=True)
def replica_fallback(ip, fp, fpo, h, x, out):  # pragma: no cover - compiled
    """Outside the envelope, robot side with own rows: force = hold + α_rep[h] · (F̂(r) − hold)."""
    w, H, n_off = ip[0], ip[1], ip[4]
    n_grip = ip[IP_HEAD + n_off + 2]
    k = n_direct_features_nb(w) + 3 * n_off  # where F̂(r) − rem[j, 6:9] is
    if h > H:
        h = H
    base = fpo + REPLICA_FP_HEAD + 2 * n_grip + (h - 1) * 3
    for i in range(3):
        out[6 + i] += fp[base + i] * x[k + i]


@nb.njit(cache=True, nogil=True, inline="always")
def n_direct_features_nb(w):  # pragma: no cover - compiled
    """:func:`n_direct_features` without offsets (compiled)."""
    return 9 * (w - 1) + 6 + 9 * (w - 2) + 6 + 3


@nb.njit(cache=True, nogil=True)
def direct_predict(ip, fp, own, rem, j, o, r, x, out):  # pragma: no cover - compiled
    """Concealment of row r into out (9,); x is float64 scratch of length ≥ D + 9 (robot side with own
    rows: D + 9 + 6 · n_grip, then the sent log's ``SENT_STATE``, which is state). Returns 1 if
    gated to hold."""
    w = ip[0]
    H = ip[1]
    D = ip[2]
    jj = j % rem.shape[0]
    for f in range(9):
        out[f] = rem[jj, f]
    if j < w or (j if j < o else o) < w:
        return 1  # not enough history yet: hold
    k = direct_features_into(ip, own, rem, j, o, r, x)
    e = ENVELOPE
    n_w = H * D * 9
    lo = e + 2 * H * 9 + n_w
    hi = lo + D
    if ip[3] == ROBOT_OWN:
        robot_own_into(ip, fp, hi + D, own, rem, j, o, r, x, k)
    xlo = fp[lo:lo + D]
    xhi = fp[hi:hi + D]
    for i in range(D):
        if x[i] < xlo[i] or x[i] > xhi[i]:
            if ip[3] == ROBOT_OWN:  # the replica is no extrapolation: the force still follows it
                replica_fallback(ip, fp, hi + D, r - j, x, out)
            return 1  # outside the training envelope: hold
    if ip[3] == ROBOT_OWN and log_kept(x[sent_log_at(ip):]):
        # the sender's log makes the replica exact but for the link's jitter, and the ridge was
        # fitted where no re-send happened: the force follows the replica alone
        _ridge(fp, x, D, H, r - j, out, 6)
        replica_fallback(ip, fp, hi + D, r - j, x, out)
        return 0
    _ridge(fp, x, D, H, r - j, out, 9)
    return 0


@nb.njit(cache=True, nogil=True, inline="always")
def _ridge(fp, x, D, H, h, out, nf):  # pragma: no cover - compiled
    """out[f] += α[h, f] · (bias[h, f] + Σ_i x[i] · W[h, i, f]) for the first ``nf`` features."""
    e = ENVELOPE
    if h > H:
        h = H
    h -= 1
    base_b = e + h * 9
    base_a = e + H * 9 + h * 9
    base_w = e + 2 * H * 9 + h * D * 9
    w = fp[base_w:base_w + D * 9]  # a view from 0: no wrap-around check on every index
    acc = x[D:D + 9]
    for f in range(9):
        acc[f] = fp[base_b + f]
    for i in range(D):
        xi = x[i]
        row = i * 9
        for f in range(nf):
            acc[f] += xi * w[row + f]
    for f in range(nf):
        out[f] += fp[base_a + f] * acc[f]


@nb.njit(cache=True, nogil=True)
def direct_observe(ip, fp, st, own, rem, t, o):  # pragma: no cover - compiled
    """Real remote row t arrived (own rows ≤ o stored): on the human side, the online gate's shadow
    prediction of it from row t − h_s updates the gate's sums (see the module docstring)."""
    if ip[3] != 1:
        return
    hs = GATE_H if GATE_H < ip[1] else ip[1]
    j = t - hs
    if j < ip[0]:
        return
    ring = rem.shape[0]
    tt, tp = t % ring, (t - 1) % ring
    same = True
    for f in range(9):
        same = same and rem[tt, f] == rem[tp, f]
    if same:
        return  # the same row again (a deadband transport between updates): no new sample
    g0 = st.shape[0] - GATE_STATE
    shadow = st[g0 + 18:g0 + 27]
    oo = o if o < t - 1 else t - 1
    if direct_predict(ip, fp, own, rem, j, oo, t, st[:g0], shadow) == 1:
        return  # gated to hold there: nothing to learn about the model
    keep = 1.0 - 1.0 / GATE_TAU
    jj = j % ring
    for f in _GATED:
        dp = shadow[f] - rem[jj, f]
        d = rem[tt, f] - rem[jj, f]
        st[g0 + f] = keep * st[g0 + f] + dp * d
        st[g0 + 9 + f] = keep * st[g0 + 9 + f] + dp * dp


@nb.njit(cache=True, nogil=True)
def direct_gate(st, rem, j, out):  # pragma: no cover - compiled
    """out's force change from rem[j] × the online gate's g (see the module docstring; 1 while
    the gate has no data, always on the robot side, whose sums stay 0)."""
    g0 = st.shape[0] - GATE_STATE
    jj = j % rem.shape[0]
    for f in _GATED:
        spp = st[g0 + 9 + f]
        if spp > 0.0:
            g = st[g0 + f] / spp
            g = 0.0 if g < 0.0 else (1.0 if g > 1.0 else g)
            out[f] = rem[jj, f] + g * (out[f] - rem[jj, f])


@nb.njit(cache=True, nogil=True)
def direct_reset(ip, st):  # pragma: no cover - compiled
    """A new stream: the gate's sums empty (the last ``GATE_STATE`` entries; g = 1 again); on the
    robot side with own rows, the sent log unkept (``st`` begins with the scratch)."""
    n = st.shape[0]
    for i in range(n - GATE_STATE, n):
        st[i] = 0.0
    if ip[3] == ROBOT_OWN:
        sent_reset(st[sent_log_at(ip):])


# after the definitions: the dispatch (kernel) imports the kinds, which import this module
from .kernel import ENVELOPE  # noqa: E402
