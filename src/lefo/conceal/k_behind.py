"""Compiled episodes of "the remote receiver is behind on this side's stream", from the transport's
acknowledgements (the closed loop's ``k_link``), shared by the kinds that use them.

While the other side's receiver is behind on this side's stream (a loss in the other direction),
the other side acts on its own concealment of this side, not on what this side sent: the robot
follows its concealment of the operator, and the operator's device displays its concealment of
the robot's force. A concealer that models the other side as following this side's own rows (the
operator side's replica of the robot, the robot side's replica of the displayed force) is then
wrong, and the expected value of what it models is closer to hold. The episodes are memoryless,
of the mean length seen so far (from a prior of :data:`BEHIND_PRIOR` slots with the weight of
:data:`BEHIND_PRIOR_N` episodes): at row r, with the acknowledgement from the other side's slot
s, p = exp(−(r − s) / m) is the chance that it is still behind, and a modelled change from hold is
kept × (1 − p) (× 1 when the acknowledgements say it is not behind).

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
