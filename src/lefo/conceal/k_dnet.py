"""Compiled form of LeFo's networks with direct multi-horizon heads (kind ``DIRECT_NET``).

The concealment of remote row r from real remote rows ≤ j and own rows ≤ o is

    Δ[h, f] = skip(x)[h, f] + scale[h, f] · mlp(z)[h, f]          h = min(r − j, H)
    out[f]  = rem[j, f] + α[h, f] · Δ[h, f]                      (hold outside the envelope)

``x`` is the direct feature vector of :mod:`lefo.conceal.k_direct` (D values at j, b = min(j, o)
and r) and ``skip`` its per-horizon linear model, computed by :func:`~lefo.conceal.k_direct.direct_predict`
itself (this kind's ``ip``/``fp`` begin with a whole direct block, whose α is the shrinkage of the
net). ``z = (x[:D₀] − mean) / std`` are the first D₀ features, the ones that depend on j and b only
(not on r), so the MLP's hidden layers (depth × width ReLU, float32) run once per (j, b) — at
the first concealed row after a new real row — and the last hidden layer's activations are
cached in ``st``. Each tick then computes only the 9 outputs of its own horizon h from the
cache (9 · width multiply-adds), × scale (= out_std, 0 for constant targets). A real row
stored (``k_observe``) drops the cache. So the first concealed row pays the hidden layers and
no tick pays the H · 9-output layer (for the leader at H = 64: 1.45 · 10⁵ of 2.1 · 10⁵
multiply-adds).

``ip`` = [direct ip | D₀, depth, width, n = H · 9, f₀] (this block is the last five entries)
``fp`` = [direct fp | mean (D₀) | 1 / std (D₀) | scale (n)], f₀ = the length of the direct fp
``wp`` = per layer W then b (n_out): W transposed (n_in × n_out) for the hidden layers after the
first, row-major (n_out × n_in) for the first and the output layer; the output layer's mean
rows only (n = H · 9, horizon-major)
``st`` = [cached j, cached b, last hidden layer (width), x scratch (D + 9)];
``sw`` = [z (D₀), h₀, h₁ (width each)]

Each layer runs in float32 with reassociation allowed (:data:`~lefo.realtime.lean.SIMD_SUMS`, so SIMD): a strict left-to-right
float sum is bound by the add latency (~4 cycles per term). Weights are indexed through views
that start at 0: an index ``p + i·n + k`` with a run-time ``p`` may be negative for all the
compiler knows, and the wrap-around check it then inserts kept the loops scalar (50 µs for the
leader's whole MLP; 7 µs for its hidden layers now).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..realtime.lean import SIMD_SUMS, dot_layer
from .k_direct import direct_predict, direct_reset, direct_sent
from .kernel import ENVELOPE

__all__ = ["pack_dnet", "dnet_reset", "dnet_sent", "dnet_observe", "dnet_predict", "CACHE"]

#: Offset of the cached last hidden layer in ``st`` (after the cached j and b).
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
    last = len(weights) - 1  # the hidden layers stored transposed (:func:`_layer_t`)
    wp = np.concatenate([np.concatenate([(w.T if 0 < i < last else w).ravel(), b.ravel()])
                         for i, (w, b) in enumerate(zip(weights, biases))]).astype(np.float32)
    st0 = np.full(CACHE + width + scratch, 0.0)
    st0[0] = st0[1] = -1.0
    return ip, fp, wp, st0, d0 + 2 * width


@nb.njit(cache=True, nogil=True)
def dnet_reset(ip, st):  # pragma: no cover - compiled
    """A new stream: no hidden layer cached; the skip's state (its sent log) reset."""
    st[0] = -1.0
    st[1] = -1.0
    direct_reset(ip, _skip_scratch(ip, st))


@nb.njit(cache=True, nogil=True, inline="always")
def _skip_scratch(ip, st):  # pragma: no cover - compiled
    """The skip's scratch (its direct_predict's x): after the cache and the hidden layer."""
    return st[CACHE + ip[ip.shape[0] - 5 + 2]:]


@nb.njit(cache=True, nogil=True)
def dnet_sent(ip, st, t):  # pragma: no cover - compiled
    """The co-located backward sender sent own row t (the skip's sent log)."""
    direct_sent(ip, _skip_scratch(ip, st), t)


@nb.njit(cache=True, nogil=True)
def dnet_observe(st):  # pragma: no cover - compiled
    """A real remote row was stored: the cached hidden layer may be stale."""
    st[0] = -1.0


@nb.njit(cache=True, nogil=True, fastmath=SIMD_SUMS)
def _layer_t(wp, p, inp, n_in, outb, n_out):  # pragma: no cover - compiled
    """outb = ReLU(W inp + b) with W stored transposed (n_in × n_out) and b at wp[p:]: outb +=
    W[k] · inp[k] per input, skipping the inputs a ReLU set to 0. For the hidden layers, where it is
    1.4 × the dot form. Returns the next layer's offset."""
    pb = p + n_out * n_in
    w = wp[p:pb]
    y = outb[:n_out]
    for i in range(n_out):
        y[i] = wp[pb + i]
    for k in range(n_in):
        v = inp[k]
        if v != 0.0:
            row = k * n_out
            for i in range(n_out):
                y[i] += w[row + i] * v
    for i in range(n_out):
        y[i] = max(y[i], np.float32(0.0))
    return pb + n_out


@nb.njit(cache=True, nogil=True)
def _hidden(ip, fp, wp, st, sw, x):  # pragma: no cover - compiled
    """The last hidden layer of the MLP at z = (x[:D₀] − mean) / std into st[CACHE:CACHE + width]."""
    base = ip.shape[0] - 5
    d0, depth, width, fb = ip[base], ip[base + 1], ip[base + 2], ip[base + 4]
    z = sw[0:d0]
    cur = sw[d0:d0 + width]
    nxt = sw[d0 + width:d0 + 2 * width]
    mean = fp[fb:fb + d0]
    inv_std = fp[fb + d0:fb + 2 * d0]
    for i in range(d0):
        z[i] = np.float32((x[i] - mean[i]) * inv_std[i])
    dot_layer(wp, d0, width, True, z, cur)  # the first layer, W₀ row-major at wp[0:]
    p = d0 * width + width
    for _ in range(depth - 1):
        p = _layer_t(wp, p, cur, width, nxt, width)
        cur, nxt = nxt, cur
    for i in range(width):
        st[CACHE + i] = cur[i]


@nb.njit(cache=True, nogil=True, fastmath=SIMD_SUMS)
def _head(ip, fp, wp, st, h, out):  # pragma: no cover - compiled
    """out[f] += scale[h, f] · (W_h · hidden + b_h)[f] for the 9 outputs of horizon h (1-based)."""
    base = ip.shape[0] - 5
    width, n, fb = ip[base + 2], ip[base + 3], ip[base + 4]
    po = wp.shape[0] - n * (width + 1)  # the output layer is the last block of wp
    w = wp[po:po + n * width]
    bias = wp[po + n * width:]
    hid = st[CACHE:CACHE + width]
    sc = fb + 2 * ip[base] + (h - 1) * 9
    for f in range(9):
        o = (h - 1) * 9 + f
        row = o * width
        acc = np.float64(bias[o])
        for k in range(width):
            acc += w[row + k] * hid[k]
        out[f] += fp[sc + f] * acc


@nb.njit(cache=True, nogil=True)
def dnet_predict(ip, fp, wp, st, sw, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """Concealment of remote row r > j into out (9,) (see the module docstring)."""
    x = _skip_scratch(ip, st)
    if direct_predict(ip, fp, own, rem, j, o, r, x, out) == 1:
        return  # hold: too little history, or a feature outside the training envelope
    b = j if j < o else o
    if st[0] != j or st[1] != b:
        _hidden(ip, fp, wp, st, sw, x)
        st[0] = j
        st[1] = b
    h = r - j
    if h > ip[1]:
        h = ip[1]
    _head(ip, fp, wp, st, h, out)
