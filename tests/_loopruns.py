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


#: error of each synthetic method relative to hold's (hold's error at horizon k is 1e-3·k per feature)
FACTORS = {"hold": 1.0, "good": 0.3, "worse": 1.2}
#: packet counters of synthetic transports, per direction (of 600 ticks)
TRANSPORTS = {"plain": {"packets": 100, "data_packets": 100, "deadband_updates": 100, "resends": 0, "keepalives": 0,
                        "acks": 0, "phantom_max_ms": 500.0},
              "model": {"packets": 105, "data_packets": 102, "deadband_updates": 100, "resends": 2, "keepalives": 1,
                        "acks": 2, "phantom_max_ms": 12.0}}


def synthetic_runner(cell, method: str) -> LoopRun:
    """A sweep runner without a simulator: losses drawn from the cell's seed, rate and burst;
    a method's error is FACTORS[method] × hold's, which grows linearly with the horizon."""
    n = 600
    rng = np.random.default_rng([cell.seed, int(1000 * cell.rate), int(cell.burst)])
    t = np.arange(n) / 1000.0
    human = np.zeros((n, 9))
    human[:, 0] = 0.01 * np.sin(2 * np.pi * t + cell.seed)
    human[:, 3] = 0.02 * np.pi * np.cos(2 * np.pi * t + cell.seed)
    robot = human.copy()
    robot[:, 8] = 1.0 + 0.5 * np.sin(2 * np.pi * t)
    concealed = np.zeros(n, dtype=bool)
    starts = rng.choice(np.arange(50, n - 30), size=max(1, int(cell.rate * n / cell.burst)), replace=False)
    for s in starts:
        concealed[s:s + int(cell.burst)] = True
    k = runs_of(concealed)[:, None].astype(float)
    err = FACTORS[method] * 1e-3 * k * np.ones((1, 9))
    ran_h = human.copy()
    ran_h[:, 8] += np.where(concealed, err[:, 8], 0.0)  # the operator feels the concealed force
    recs = {"human": receiver("human", method, robot, err, concealed, warmup=20),
            "robot": receiver("robot", method, human, err, concealed, warmup=20)}
    reference = Trace(t, human, robot, name=cell.source)
    return LoopRun(mode=cell.mode, trace=Trace(t, ran_h, robot, name=cell.source), receivers=recs,
                   reference=reference if cell.mode == "closed-loop" else None,
                   transport={d: {"scheme": cell.transport, "ticks": n, **TRANSPORTS.get(cell.transport, {})}
                              for d in ("forward", "backward")},
                   boundary=None if cell.mode == "closed-loop" else {"human": ["force"], "robot": ["all"]},
                   config={"method": method})
