"""Test helpers around the plain-Python receiver (:mod:`lefo.conceal.pydriver`): loss patterns
and the perturbation of what a receiver may not see."""

import numpy as np

from lefo.conceal.kernel import RING, k_predict
from lefo.conceal.pydriver import receive

__all__ = ["receive", "bursts", "hidden_perturbed", "conceal_past"]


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


def conceal_past(kern, st0, own, rem, own_rows, rem_rows, j, rng, noisy, rows=29) -> np.ndarray:
    """A kernel's concealment of remote rows j + 1 … j + ``rows`` from state ``st0`` and the rings
    ``own``, ``rem`` (real rows up to j), own row r − 1 stored before row r; every row beyond own o
    and remote j (which the receiver does not have) is the truth, or noise where ``noisy``."""
    st, o_ring, r_ring = st0.copy(), own.copy(), rem.copy()
    sw, si = kern.buffers()[1:]
    out, got = np.zeros(9), []
    for r in range(j + 1, j + 1 + rows):
        o = r - 1
        o_ring[o % RING] = own_rows[o]
        for q in range(o + 1, o + 60):
            o_ring[q % RING] = rng.normal(size=9) if noisy else own_rows[q]
        for q in range(j + 1, j + 60):
            r_ring[q % RING] = rng.normal(size=9) if noisy else rem_rows[q]
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, o_ring, r_ring, j, o, r, out)
        got.append(out.copy())
    return np.array(got)
