"""The linear concealer kernel: a one-step affine predictor on both sides' windows, rolled forward.

One step predicts remote row q from the w remote rows q−w … q−1 and the w own rows
q−w+s … q−1+s (s = 1 on the human side when it sees its own next sample, else 0):

    ŷ[q] = c + Σ_l W_own[l]ᵀ own[q−w+s+l] + Σ_l W_rem[l]ᵀ rem[q−w+l]     (l = 0 … w−1)

This covers linear extrapolation, the constant-velocity Kalman filter (its FIR window weights)
and the VAR (with its conditioning on the leader's own next sample): every predictor whose
``predict_batch`` is affine in its windows. :func:`linear_kernel` reads c and W off such a
predictor by probing ``predict_batch`` with unit impulses (exact for an affine map).

Over a burst (remote rows after ``j`` lost) the step is rolled forward on its own outputs; own
rows after ``o`` are not known yet and are held at row ``o``. Each rolled row's change from row ``j``
is clipped to the guard. The rolled rows are cached in the state, so a receiver that conceals r = j+1, j+2, …
tick by tick does one step per tick (row r itself is always recomputed from the rows before it, so
a changed own row r counts); a call with another j rolls from j + 1.

Layout: ip = [w, s]; fp = [guard (18), c (9), W_own (w·9·9), W_rem (w·9·9)], W[l, g, f] the
weight of input feature g at lag slot l on output f; st = [cached j, cached last row, the rolled
rows (RING × 9)].
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..features import N_FEATURES
from .kernel import ENVELOPE, guard_clip, LINEAR, RING, ConcealKernel, envelope_prefix

__all__ = ["linear_kernel", "linear_kernel_from_weights", "probe_affine", "lin_reset", "lin_predict"]

_F = N_FEATURES


def linear_kernel_from_weights(name: str, side: str, c: np.ndarray, w_own: np.ndarray, w_rem: np.ndarray,
                               own_shift: int, lo: np.ndarray | None = None,
                               hi: np.ndarray | None = None) -> ConcealKernel:
    """The kernel of ŷ = c + Σ W_ownᵀ own + Σ W_remᵀ rem (W (w, 9, 9), c (9,))."""
    w = int(w_rem.shape[0])
    assert w_own.shape == w_rem.shape == (w, _F, _F) and c.shape == (_F,)
    fp = np.concatenate([envelope_prefix(lo, hi), c, w_own.ravel(), w_rem.ravel()]).astype(np.float64)
    st0 = np.zeros(2 + RING * _F)
    st0[0] = st0[1] = -1.0
    return ConcealKernel(name=name, side=side, kind=LINEAR, window=w,
                         ip=np.array([w, int(own_shift)], dtype=np.int64), fp=fp,
                         wp=np.zeros(1, dtype=np.float32), st0=st0)


def probe_affine(predict_batch, window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(c, W_human, W_robot) of an affine ``predict_batch(human_win, robot_win)``: its output at
    zero windows and the change for a unit impulse at each (row, feature) of each window."""
    k = window * _F
    hw = np.zeros((1 + 2 * k, window, _F))
    rw = np.zeros((1 + 2 * k, window, _F))
    idx = np.arange(k)
    hw.reshape(1 + 2 * k, k)[1 + idx, idx] = 1.0
    rw.reshape(1 + 2 * k, k)[1 + k + idx, idx] = 1.0
    out = np.asarray(predict_batch(hw, rw), dtype=np.float64)  # (1 + 2k, 9)
    c = out[0]
    w_h = (out[1:1 + k] - c).reshape(window, _F, _F)
    w_r = (out[1 + k:] - c).reshape(window, _F, _F)
    return c.copy(), w_h, w_r


def linear_kernel(predictor, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
    """The kernel of a fitted predictor whose ``predict_batch`` is affine in its windows."""
    spec = predictor.spec
    c, w_h, w_r = probe_affine(predictor.predict_batch, spec.window)
    own, rem = (w_h, w_r) if spec.side == "human" else (w_r, w_h)
    return linear_kernel_from_weights(predictor.name, spec.side, c, own, rem,
                                      1 if spec.sees_own_next else 0, lo, hi)


# ---- compiled ----------------------------------------------------------------------------------
@nb.njit(cache=True, nogil=True)
def lin_reset(ip, fp, st):  # pragma: no cover - compiled
    st[0] = -1.0
    st[1] = -1.0


@nb.njit(cache=True, nogil=True)
def _step(ip, fp, st, own, rem, j, o, q, out):  # pragma: no cover - compiled
    """One step: row q from rem rows (real ≤ j, rolled in st after) and own rows (held after o)."""
    w, s = ip[0], ip[1]
    c0 = ENVELOPE
    wo = c0 + 9
    wr = wo + w * 81
    for f in range(9):
        out[f] = fp[c0 + f]
    for l in range(w):
        oi = q - w + s + l
        if oi > o:
            oi = o
        if oi < 0:
            oi = 0
        ri = q - w + l
        if ri < 0:
            ri = 0
        orow = oi % RING
        for g in range(9):
            xo = own[orow, g]
            if ri <= j:
                xr = rem[ri % RING, g]
            else:
                xr = st[2 + (ri % RING) * 9 + g]
            bo = wo + (l * 9 + g) * 9
            br = wr + (l * 9 + g) * 9
            for f in range(9):
                out[f] += fp[bo + f] * xo + fp[br + f] * xr
    guard_clip(fp, rem, j, out)


@nb.njit(cache=True, nogil=True)
def lin_predict(ip, fp, st, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """Remote row r > j, rolled forward from j + 1 (or on from the cached rows of the same j)."""
    # rows j+1 … cached are in st; row r itself is always recomputed (own rows may have changed)
    cached = min(int(st[1]) if st[0] == j else j, r - 1)
    for q in range(cached + 1, r + 1):
        _step(ip, fp, st, own, rem, j, o, q, out)
        base = 2 + (q % RING) * 9
        for f in range(9):
            st[base + f] = out[f]
    st[0] = j
    st[1] = r
