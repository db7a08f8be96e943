"""Compiled shadow of the robot's receiver on the operator side (for ``mirror``).

While the transport's acknowledgements say the robot's receiver is behind on the operator's
stream, the robot's proxy follows the robot's own concealment of the operator's rows, not the
rows the operator sent. The operator side has what that concealment reads: the operator rows the
robot held before the loss (the forward sender's log of what it sent, delayed by the link's lag),
and the robot's own rows (the replica's). So, given a copy of the robot's fitted kernel, it runs
that kernel on those rows and the replica's proxy follows the result (:mod:`lefo.conceal.k_mirror`).

The kinds it can run are the robot side's stateless-between-losses ones: ``DIRECT`` (the ridge,
robot side, with or without its own rows) and ``REACH`` (the minimum-jerk segment blended with
that ridge), then the robot kernel's own guard, through the same code as
:func:`lefo.conceal.kernel.k_predict` (:func:`~lefo.conceal.kernel.predict_direct_or_hold`);
``HOLD`` holds. The robot's backward sender log is not known on the operator side, so the
copy's display replica (:mod:`lefo.conceal.k_replica`) runs its deadband copy instead.

The block sits at the end of the mirror kernel's ``ip``: [kind, ip offset, fp offset, st offset,
st size] (:data:`SHADOW_HEAD` entries; kind −1: no shadow), the copied kernel's ``ip`` before it,
its ``fp`` at the end of ``fp``, its ``st`` at [st offset, st offset + st size) of the mirror's.
"""

from __future__ import annotations

import numba as nb

from .k_direct import direct_reset
from .k_reach import reach_reset
from .kernel import DIRECT, HOLD, REACH, predict_direct_or_hold

__all__ = ["SHADOW_HEAD", "NO_SHADOW", "SHADOW_KINDS", "shadow_kind", "shadow_reset", "shadow_predict"]

#: Entries of the block's header at the end of ``ip``.
SHADOW_HEAD = 5
#: The header's kind when the mirror has no shadow.
NO_SHADOW = -1
#: The robot kernels a shadow can run.
SHADOW_KINDS = (HOLD, DIRECT, REACH)


@nb.njit(cache=True, nogil=True, inline="always")
def shadow_kind(ip):  # pragma: no cover - compiled
    """The copied kernel's kind (:data:`NO_SHADOW` when there is none)."""
    return ip[ip.shape[0] - SHADOW_HEAD]


@nb.njit(cache=True, nogil=True)
def shadow_reset(ip, st):  # pragma: no cover - compiled
    """A new stream: the copied kernel's state reset as its own receiver's would be."""
    h = ip.shape[0] - SHADOW_HEAD
    kind = ip[h]
    sip = ip[ip[h + 1]:h]
    sst = st[ip[h + 3]:ip[h + 3] + ip[h + 4]]
    if kind == DIRECT:
        direct_reset(sip, sst)
    elif kind == REACH:
        reach_reset(sip, sst)


@nb.njit(cache=True, nogil=True)
def shadow_predict(ip, fp, st, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """The robot receiver's concealment of its remote (operator) row r from real rows ≤ j of
    ``rem`` and its own rows ≤ o of ``own``, into out (9,), as its kernel computes it."""
    h = ip.shape[0] - SHADOW_HEAD
    predict_direct_or_hold(ip[h], ip[ip[h + 1]:h], fp[ip[h + 2]:], st[ip[h + 3]:ip[h + 3] + ip[h + 4]], own, rem, j, o,
                           r, out)
