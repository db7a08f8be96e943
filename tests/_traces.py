"""Synthetic traces shared by the real-time tests."""

import numpy as np

from lefo.trace import Trace


def smooth_trace(n: int = 3000, seed: int = 0) -> Trace:
    """A smooth random human signal and a delayed (3 ticks), scaled, slightly noisy robot response."""
    rng = np.random.default_rng(seed)
    human = np.cumsum(np.cumsum(rng.normal(scale=1e-5, size=(n, 9)), axis=0), axis=0)
    robot = np.roll(human, 3, axis=0) * 0.9 + rng.normal(scale=1e-6, size=(n, 9))
    return Trace(np.arange(n) / 1000.0, human, robot, name="smooth")
