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

Prediction: Δ[f] = bias[h, f] + Σ_i x[i] · W[h, i, f]; concealment = rem[j] + α[h, f] · Δ[f]
where α ∈ [0, 1] is the per-horizon, per-feature shrinkage toward hold chosen on validation.
When any feature leaves its training envelope [xlo, xhi], the concealment is hold. Beyond H
the H-th model is used.

``ip`` = [w, H, D, human, n_off, off_0 … off_{n_off−1}]
``fp`` = [envelope (18) | bias (H·9) | α (H·9) | W (H·D·9) | xlo (D) | xhi (D)]
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..features import N_FEATURES

__all__ = ["n_direct_features", "pack_direct", "direct_predict", "direct_features_into", "IP_HEAD"]

#: Leading entries of ``ip`` before the offsets.
IP_HEAD = 5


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
    if human:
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
def direct_predict(ip, fp, own, rem, j, o, r, x, out):  # pragma: no cover - compiled
    """Concealment of row r into out (9,); x is float64 scratch of length ≥ D + 9. Returns 1 if gated to hold."""
    w = ip[0]
    H = ip[1]
    D = ip[2]
    jj = j % rem.shape[0]
    for f in range(9):
        out[f] = rem[jj, f]
    if j < w or (j if j < o else o) < w:
        return 1  # not enough history yet: hold
    direct_features_into(ip, own, rem, j, o, r, x)
    e = 18
    n_w = H * D * 9
    lo = e + 2 * H * 9 + n_w
    hi = lo + D
    for i in range(D):
        if x[i] < fp[lo + i] or x[i] > fp[hi + i]:
            return 1  # outside the training envelope: hold
    h = r - j
    if h > H:
        h = H
    h -= 1
    base_b = e + h * 9
    base_a = e + H * 9 + h * 9
    base_w = e + 2 * H * 9 + h * D * 9
    for f in range(9):
        x[D + f] = fp[base_b + f]
    for i in range(D):
        xi = x[i]
        row = base_w + i * 9
        for f in range(9):
            x[D + f] += xi * fp[row + f]
    for f in range(9):
        out[f] += fp[base_a + f] * x[D + f]
    return 0
