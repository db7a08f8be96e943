"""Compiled form of LeFo's networks with direct multi-horizon heads (kind ``DIRECT_NET``).

The concealment of remote row r from real remote rows ≤ j and own rows ≤ o is

    Δ[h, f] = skip(x)[h, f] + scale[h, f] · mlp(z)[h, f]          h = min(r − j, H)
    out[f]  = rem[j, f] + α[h, f] · Δ[h, f]                      (hold outside the envelope)

``x`` is the direct feature vector of :mod:`lefo.conceal.k_direct` (D values at j, b = min(j, o)
and r) and ``skip`` its per-horizon linear model, computed by :func:`~lefo.conceal.k_direct.direct_predict`
itself (this kind's ``ip``/``fp`` begin with a whole direct block, whose α is the shrinkage of the
net). ``z = (x[:D₀] − mean) / std`` are the first D₀ features, the ones that depend on j and b only
(not on r), so the MLP (depth × width ReLU, float32) runs once per (j, b) — at the first concealed
row after a new real row — and its H · 9 outputs, already × scale (= out_std, 0 for constant
targets), are cached in ``st``; every other tick is the skip path plus a lookup. A real row
stored (``k_observe``) drops the cache.

``ip`` = [direct ip | D₀, depth, width, n = H · 9, f₀] (this block is the last five entries)
``fp`` = [direct fp | mean (D₀) | 1 / std (D₀) | scale (n)], f₀ = the length of the direct fp
``wp`` = per layer W (n_out × n_in, row-major) then b (n_out); the output layer's mean rows only
``st`` = [cached j, cached b, cache (n), x scratch (D + 9)];  ``sw`` = [z (D₀), h₀, h₁ (width each), y (n)]

Each layer's dot products run in float32 with ``fastmath`` (reassociated, so SIMD): a strict
left-to-right float sum is bound by the add latency (~4 cycles per term, ~80 µs for the
leader's 2 · 10⁵ multiply-adds).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .k_direct import direct_predict
from .kernel import ENVELOPE

__all__ = ["pack_dnet", "dnet_reset", "dnet_observe", "dnet_predict", "CACHE"]

#: Offset of the cached outputs in ``st`` (after the cached j and b).
CACHE = 2


def pack_dnet(ip_direct: np.ndarray, fp_direct: np.ndarray, scratch: int, mean: np.ndarray, std: np.ndarray,
              scale: np.ndarray, weights: list[np.ndarray], biases: list[np.ndarray]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, int]:
    """(ip, fp, wp, st0, sw_size) of one fitted network on a fitted direct block (ip, fp and the
    float64 scratch length its ``direct_predict`` needs). ``weights``/``biases``: the MLP's
    layers (out, in) / (out,), the last one cut to the n mean outputs."""
    horizons, d = int(ip_direct[1]), int(ip_direct[2])
    n, d0, width = horizons * 9, int(mean.shape[0]), int(weights[0].shape[0])
    assert weights[0].shape[1] == d0 and weights[-1].shape[0] == n and d0 <= d, (weights[0].shape, d0)
    assert fp_direct[ENVELOPE + n:ENVELOPE + 2 * n].shape == (n,) and scratch >= d + 9
    ip = np.concatenate([ip_direct, np.array([d0, len(weights) - 1, width, n, fp_direct.size])]).astype(np.int64)
    fp = np.concatenate([fp_direct, mean, 1.0 / std, scale]).astype(np.float64)
    wp = np.concatenate([np.concatenate([w.ravel(), b.ravel()]) for w, b in zip(weights, biases)]).astype(np.float32)
    st0 = np.full(CACHE + n + scratch, 0.0)
    st0[0] = st0[1] = -1.0
    return ip, fp, wp, st0, d0 + 2 * width + n


@nb.njit(cache=True, nogil=True)
def dnet_reset(st):  # pragma: no cover - compiled
    st[0] = -1.0
    st[1] = -1.0


@nb.njit(cache=True, nogil=True)
def dnet_observe(st):  # pragma: no cover - compiled
    """A real remote row was stored: the cached MLP outputs may be stale."""
    st[0] = -1.0


@nb.njit(cache=True, nogil=True, fastmath=True)
def _layer(wp, p, inp, n_in, outb, n_out, relu):  # pragma: no cover - compiled
    """outb = W inp + b (ReLU if relu) with W, b at wp[p:]; returns the next layer's offset."""
    pb = p + n_out * n_in
    for i in range(n_out):
        acc = wp[pb + i]
        row = p + i * n_in
        for k in range(n_in):
            acc += wp[row + k] * inp[k]
        outb[i] = max(acc, np.float32(0.0)) if relu else acc
    return pb + n_out


@nb.njit(cache=True, nogil=True)
def _mlp(ip, fp, wp, st, sw, x):  # pragma: no cover - compiled
    """The cached outputs st[CACHE:CACHE + n] = scale · mlp((x[:D₀] − mean) / std)."""
    base = ip.shape[0] - 5
    d0, depth, width, n, fb = ip[base], ip[base + 1], ip[base + 2], ip[base + 3], ip[base + 4]
    z = sw[0:d0]
    cur = sw[d0:d0 + width]
    nxt = sw[d0 + width:d0 + 2 * width]
    for i in range(d0):
        z[i] = np.float32((x[i] - fp[fb + i]) * fp[fb + d0 + i])
    p = _layer(wp, 0, z, d0, cur, width, True)
    for _ in range(depth - 1):
        p = _layer(wp, p, cur, width, nxt, width, True)
        cur, nxt = nxt, cur
    y = sw[d0 + 2 * width:d0 + 2 * width + n]
    _layer(wp, p, cur, width, y, n, False)
    sc = fb + 2 * d0
    for i in range(n):  # into the cache, × scale (float64 from here)
        st[CACHE + i] = fp[sc + i] * y[i]


@nb.njit(cache=True, nogil=True)
def dnet_predict(ip, fp, wp, st, sw, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """Concealment of remote row r > j into out (9,) (see the module docstring)."""
    n = ip[1] * 9
    x = st[CACHE + n:]
    if direct_predict(ip, fp, own, rem, j, o, r, x, out) == 1:
        return  # hold: too little history, or a feature outside the training envelope
    b = j if j < o else o
    if st[0] != j or st[1] != b:
        _mlp(ip, fp, wp, st, sw, x)
        st[0] = j
        st[1] = b
    h = r - j
    if h > ip[1]:
        h = ip[1]
    c = CACHE + (h - 1) * 9
    for f in range(9):
        out[f] += st[c + f]
