"""Fitting helpers of the operator-side replica (:mod:`lefo.conceal.k_mirror`): a loss-free
receiver run over whole arrays, and the same with a loss started at every anchor row.
"""

from __future__ import annotations

import numba as nb

from . import k_mirror

__all__ = ["mirror_trace", "mirror_sweep"]

@nb.njit(cache=True, nogil=True)
def mirror_trace(ip, fp, st, own, rem, rows, regime):  # pragma: no cover - compiled
    """Fitting helper: a loss-free receiver over full arrays own, rem (n, 9): observe every row j
    (own rows ≤ j − 1, the closed loop's), the replica's row j into rows[j], its regime."""
    k_mirror.mirror_reset(ip, fp, st)
    c = st[k_mirror.REPLICA_STATE:k_mirror.REPLICA_STATE + 9]
    for j in range(rem.shape[0]):
        k_mirror.mirror_observe(ip, fp, st, own, rem, j, j - 1 if j > 0 else 0)
        regime[j] = k_mirror.mirror_render(ip, fp, st, j, c)
        for f in range(9):
            rows[j, f] = c[f]


@nb.njit(cache=True, nogil=True)
def mirror_sweep(ip, fp, st, st2, own, rem, first, H, pred, regime):  # pragma: no cover - compiled
    """Fitting helper: observe every row of full arrays own, rem (n, 9) (own rows ≤ j − 1); at
    each anchor j = first + m, a copy of the state runs a loss from j + 1 on as the closed loop
    does (own rows ≤ r − 1 for row r): replica rows j + 1 … j + H into pred[m] (H, 9), their
    regimes into regime[m] (H,)."""
    k_mirror.mirror_reset(ip, fp, st)
    n = rem.shape[0]
    c = st2[k_mirror.REPLICA_STATE:k_mirror.REPLICA_STATE + 9]
    for j in range(n - H):
        k_mirror.mirror_observe(ip, fp, st, own, rem, j, j - 1 if j > 0 else 0)
        m = j - first
        if m < 0:
            continue
        for i in range(k_mirror.REPLICA_STATE):
            st2[i] = st[i]
        for h in range(1, H + 1):
            k_mirror.mirror_advance(ip, fp, st2, own, j + h - 1)
            regime[m, h - 1] = k_mirror.mirror_render(ip, fp, st2, j + h, c)
            for f in range(9):
                pred[m, h - 1, f] = c[f]
