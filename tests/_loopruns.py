"""Synthetic LoopRuns for the yardstick and sweep tests (closed forms, no simulator)."""

from __future__ import annotations

import numpy as np

from lefo.conceal.run import LoopRun, ReceiverRun
from lefo.trace import Trace


def runs_of(concealed: np.ndarray) -> np.ndarray:
    """horizon k = 1, 2, … inside each run of True, 0 elsewhere."""
    k = np.zeros(concealed.shape[0], dtype=np.int64)
    for i, c in enumerate(concealed):
        k[i] = (k[i - 1] + 1 if i else 1) if c else 0
    return k


def receiver(side: str, method: str, true: np.ndarray, err: np.ndarray, concealed: np.ndarray,
             warmup: int = 0) -> ReceiverRun:
    """used = true + err where concealed, = true elsewhere."""
    used = true + np.where(concealed[:, None], err, 0.0)
    scored = np.arange(true.shape[0]) >= warmup
    return ReceiverRun(side=side, method=method, used=used, true=true, concealed=concealed.copy(),
                       horizon=runs_of(concealed), scored=scored)


def loop_run(human: np.ndarray, robot: np.ndarray, receivers: dict, *, mode: str = "closed-loop",
             reference: Trace | None = None, config: dict | None = None) -> LoopRun:
    n = human.shape[0]
    trace = Trace(np.arange(n) / 1000.0, human, robot, name="synthetic")
    if mode == "closed-loop" and reference is None:
        reference = trace
    return LoopRun(mode=mode, trace=trace, receivers=receivers, reference=reference,
                   transport={}, boundary=None if mode == "closed-loop" else {"human": [], "robot": []},
                   config=config or {})
