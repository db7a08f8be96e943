"""A plain-Python receiver over the concealer protocol, for the predictors' tests.

Independent of any compiled driver: it stores rows in the two rings and calls k_reset /
k_observe / k_predict exactly as a receiver does, with the information boundary of replay:
the robot side sees none of its own rows during a loss run (o = j); the human side sees its
own rows up to the concealed one, and as its own force what its device displays (the
concealment).
"""

import numpy as np

from lefo.conceal.kernel import RING, k_observe, k_predict, k_reset


def receive(kern, own_true: np.ndarray, rem_true: np.ndarray, lost: np.ndarray) -> np.ndarray:
    """(n, 9) the remote values the receiver used at each row (real where received)."""
    human = kern.side == "human"
    st, sw, si = kern.buffers()
    own, rem = np.zeros((RING, 9)), np.zeros((RING, 9))
    out, used = np.zeros(9), np.zeros_like(rem_true)
    k_reset(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
    j = -1
    for t in range(len(rem_true)):
        own[t % RING] = own_true[t]
        if not lost[t] or j < 0:
            rem[t % RING] = rem_true[t]
            j = t
            k_observe(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, t)
        else:
            k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, t if human else j, t, out)
            rem[t % RING] = out
            if human:
                own[t % RING, 6:9] = out[6:9]
        used[t] = rem[t % RING]
    return used


def bursts(n: int, length: int, every: int, start: int = 60) -> np.ndarray:
    """Loss runs of ``length`` rows every ``every`` rows from ``start``."""
    lost = np.zeros(n, dtype=bool)
    for s in range(start, n - length, every):
        lost[s:s + length] = True
    return lost


def hidden_perturbed(own: np.ndarray, rem: np.ndarray, lost: np.ndarray, human: bool, rng) -> tuple:
    """Copies with every value the receiver may not see during a loss run replaced by noise."""
    own2, rem2 = own.copy(), rem.copy()
    rem2[lost] += rng.normal(scale=1.0, size=rem2[lost].shape)
    if human:
        own2[lost, 6:9] += rng.normal(scale=1.0, size=(lost.sum(), 3))
    else:
        own2[lost] += rng.normal(scale=1.0, size=own2[lost].shape)
    return own2, rem2
