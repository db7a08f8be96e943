"""The LeFo network as a concealer kernel: the lean forward pass (:mod:`lefo.realtime.lean`), one
step at a time, rolled forward on its own outputs over a burst.

One step predicts remote row q from the window the network was trained on (human rows
q−w+s … q−1+s, robot rows q−w … q−1; s = 1 when the leader sees its own next sample): remote rows
after ``j`` are the kernel's own earlier outputs, own rows after ``o`` (not known yet) are held at
row ``o``. The step is :func:`lefo.realtime.lean.predict_ring` on two small scratch rings (w + 1
rows) filled from the receiver's rings, so the arithmetic is the lean kernel's, operation for
operation. Each rolled row's change from row ``j`` is clipped to the guard; rolled rows are cached as in
:mod:`lefo.conceal.k_linear`, so tick-by-tick concealment costs one forward pass per tick.

A run's first row (and any row whose whole window is real and in the receiver's rings) is
predicted from the receiver's rings themselves, without the copy.

Layout: ip = [w, w + 1, own is human, s, residual, n dims, dims…, offsets…, w, RING, own is
human, s, residual] (the last five: the configuration for the receiver's rings); fp = [guard (18),
norm]; wp = the packed float32 weights; st = [cached j, cached last row, rolled rows (RING × 9),
own scratch ring ((w+1) × 9), remote scratch ring ((w+1) × 9), xbuf (D + 9)]; sw = the float32
work buffer; si = the int64 index buffer.
"""

from __future__ import annotations

import numba as nb
import numpy as np

from ..features import N_FEATURES
from ..realtime.lean import LeanModel, predict_ring
from .kernel import ENVELOPE, guard_clip, LEAN, RING, ConcealKernel, envelope_prefix

__all__ = ["lean_kernel", "lean_reset", "lean_predict"]

_F = N_FEATURES
_ROLLED = 2  # offset of the rolled rows in st


def lean_kernel(model: LeanModel, lo: np.ndarray | None = None, hi: np.ndarray | None = None,
                name: str | None = None) -> ConcealKernel:
    """The kernel of one side's lean network."""
    w = int(model.window)
    shift = 1 if (model.side == "human" and model.leader_sees_next) else 0
    nd = int(model.dims.shape[0])
    human = int(model.side == "human")
    ip = np.concatenate([np.array([w, w + 1, human, shift, int(model.residual), nd]),
                         model.dims, model.offsets, [w, RING, human, shift, int(model.residual)]]).astype(np.int64)
    fp = np.concatenate([envelope_prefix(lo, hi), model.norm]).astype(np.float64)
    xbuf, work, idx = model.scratch()
    st0 = np.zeros(_ROLLED + RING * _F + 2 * (w + 1) * _F + xbuf.size)
    st0[0] = st0[1] = -1.0
    return ConcealKernel(name=name or model.method, side=model.side, kind=LEAN, window=w, ip=ip, fp=fp,
                         wp=np.ascontiguousarray(model.params, dtype=np.float32), st0=st0,
                         sw_size=int(work.size), si_size=int(idx.size))


@nb.njit(cache=True, nogil=True)
def lean_reset(ip, fp, wp, st):  # pragma: no cover - compiled
    st[0] = -1.0
    st[1] = -1.0


@nb.njit(cache=True, nogil=True)
def _step(ip, fp, wp, st, sw, si, own, rem, j, o, q, out):  # pragma: no cover - compiled
    w, ring, shift = ip[0], ip[1], ip[3]
    nd = ip[5]
    a = _ROLLED + RING * 9
    if q - 1 <= j and q - 1 + shift <= o and q - w >= 0:
        # every row of the window is in the receiver's rings as they stand (a run's first row):
        # the network reads them there (the cfg at the end of ip has the receiver's ring)
        predict_ring(own, rem, q, ip[ip.shape[0] - 5:], fp[ENVELOPE:], wp, ip[6:6 + nd], ip[6 + nd:6 + 2 * nd],
                     st[a + 2 * ring * 9:], sw, si, out)
        guard_clip(fp, rem, j, out)
        return
    own_s = st[a:a + ring * 9].reshape((ring, 9))
    rem_s = st[a + ring * 9:a + 2 * ring * 9].reshape((ring, 9))
    xbuf = st[a + 2 * ring * 9:]
    for l in range(w):
        oi = q - w + shift + l
        src = min(max(oi, 0), o) if o >= 0 else 0
        for f in range(9):
            own_s[oi % ring, f] = own[src % RING, f]
        ri = q - w + l
        for f in range(9):
            if ri <= j:
                rem_s[ri % ring, f] = rem[max(ri, 0) % RING, f]
            else:
                rem_s[ri % ring, f] = st[_ROLLED + (ri % RING) * 9 + f]
    predict_ring(own_s, rem_s, q, ip[0:5], fp[ENVELOPE:], wp, ip[6:6 + nd], ip[6 + nd:6 + 2 * nd],
                 xbuf, sw, si, out)
    guard_clip(fp, rem, j, out)


@nb.njit(cache=True, nogil=True)
def lean_predict(ip, fp, wp, st, sw, si, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """Remote row r > j, rolled forward from j + 1 (or on from the cached rows of the same j)."""
    # rows j+1 … cached are in st; row r itself is always recomputed (own rows may have changed)
    cached = min(int(st[1]) if st[0] == j else j, r - 1)
    for q in range(cached + 1, r + 1):
        _step(ip, fp, wp, st, sw, si, own, rem, j, o, q, out)
        base = _ROLLED + (q % RING) * 9
        for f in range(9):
            st[base + f] = out[f]
    st[0] = j
    st[1] = r
