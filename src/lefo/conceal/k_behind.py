"""Compiled episodes of "the remote receiver is behind on this side's stream", from the transport's
acknowledgements (the closed loop's ``k_link``), for the kinds that model the other side as
following this side's rows (``mirror``: the robot follows the operator's rows).

While the other side's receiver is behind on this side's stream (a loss in the other direction),
the other side acts on its own concealment of this side, not on what this side sent, and the
expected value of what the model renders is closer to hold. The episodes are memoryless, of the
mean length seen so far (from a prior of :data:`BEHIND_PRIOR` slots with the weight of
:data:`BEHIND_PRIOR_N` episodes): at row r, with the acknowledgement from the other side's slot
s, p = exp(−(r − s) / m) is the chance that it is still behind, and a modelled change from hold is
kept × (1 − p) (× 1 when the acknowledgements say it is not behind).

Tried on the robot side and not kept (``ridge-direct`` and ``reach``, whose operator force is the
robot's own force as the operator's device displays it, and is the operator side's concealment
while that side is behind): in the closed loop (tapping, 10 % loss, burst 20, both sides
ridge-direct, 4 seeds) 67 % of the robot side's squared force error came from the runs that began
with the operator side behind, where the replica was 3.9 × worse than hold, and the rule halved
that dataset's pooled error; but over the full sweep the robot side's force got worse at burst 5
(ridge-direct 0.55 → 0.57, contact / reach 0.52 → 0.56 × hold, mean of the nine datasets) and at
burst 20 on contact / reach (0.68 → 0.71): the operator side's own concealer follows the robot's
force in short episodes, so hold is the wrong guess there.

The same p weighs ``mirror``'s shadow of the robot's concealer against the sent rows
(:mod:`lefo.conceal.k_mirror`): there the replica's goal is p × the robot's concealment + (1 − p) ×
the sent row, and the force no longer leans.

State (:data:`BEHIND_STATE` entries): [behind (0/1), s (the slot heard), the slot the episode
began, the total length of the episodes seen, their number].
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["BEHIND_PRIOR", "BEHIND_PRIOR_N", "BEHIND_STATE", "behind_update", "behind_keep"]

#: The prior mean length of an episode (slots) and its weight (episodes).
BEHIND_PRIOR, BEHIND_PRIOR_N = 10.0, 2.0
#: Entries of the state.
BEHIND_STATE = 5


@nb.njit(cache=True, nogil=True)
def behind_update(lk, behind, heard):  # pragma: no cover - compiled
    """The acknowledgements at this tick: ``behind`` = 1 while the other side's receiver is
    behind on this side's stream, as of its slot ``heard``; an episode's length is counted when it
    ends."""
    was = lk[0] != 0.0
    if behind != 0 and not was:
        lk[2] = heard
    elif behind == 0 and was:
        lk[3] += heard - lk[2]
        lk[4] += 1.0
    lk[0] = 1.0 if behind != 0 else 0.0
    lk[1] = heard


@nb.njit(cache=True, nogil=True)
def behind_keep(lk, r):  # pragma: no cover - compiled
    """The share of a modelled change from hold to keep at row ``r``: 1 − p while behind (p the
    chance that the other side is still behind at r), else 1."""
    if lk[0] == 0.0:
        return 1.0
    mean = (BEHIND_PRIOR * BEHIND_PRIOR_N + lk[3]) / (BEHIND_PRIOR_N + lk[4])
    return 1.0 - math.exp(-max(r - lk[1], 0.0) / mean)
