"""Test helpers around the plain-Python receiver (:mod:`lefo.conceal.pydriver`): loss patterns
and the perturbation of what a receiver may not see."""

import numpy as np

from lefo.conceal.pydriver import receive

__all__ = ["receive", "bursts", "hidden_perturbed"]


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
