"""The result of one concealment run: what each receiver used, against what was true.

A :class:`LoopRun` comes from the closed-loop simulator (:mod:`lefo.conceal.loop`, the losses
inside the 1 kHz loop, with a loss-free reference run of the same intent and seeds) or from the
replay of a recorded trace with an information boundary (:mod:`lefo.conceal.replay`). It holds
one :class:`ReceiverRun` per receiving side. The yardsticks (:mod:`lefo.conceal.yardsticks`) are
computed from these arrays only.

Conventions: the ``"human"`` receiver receives the robot's rows (it conceals robot rows), the
``"robot"`` receiver receives the human's rows. ``used[t]`` is the remote row the receiver acted on
at tick t (the real row where it was current, else its concealment); ``true[t]`` the remote side's
actual row t of this run. Both are aligned by remote row index t.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..features import N_FEATURES, OTHER_SIDE, SIDES
from ..trace import Trace

__all__ = ["ReceiverRun", "LoopRun", "MODES"]

#: The two ways a run is made.
MODES: tuple[str, str] = ("closed-loop", "replay")


def _frozen(a: np.ndarray) -> np.ndarray:
    a = np.array(a, copy=True, order="C")
    a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class ReceiverRun:
    """One side's receiver over one run (arrays read-only, length n)."""

    side: str               # the receiving side ("human" receives the robot's rows)
    method: str
    used: np.ndarray        # (n, 9) remote values the receiver used at each row (real or concealed)
    true: np.ndarray        # (n, 9) the remote side's actual rows in this run, aligned with used
    concealed: np.ndarray   # (n,) bool: row was concealed (lost, late, or superseded update)
    horizon: np.ndarray     # (n,) int64: k = 1, 2, … inside a loss run (k-th concealed row), 0 elsewhere
    scored: np.ndarray      # (n,) bool: rows that count (after warm-up)

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ValueError(f"ReceiverRun.side must be one of {SIDES}; got {self.side!r}")
        used = np.asarray(self.used, dtype=np.float64)
        n = used.shape[0] if used.ndim == 2 else -1
        if used.shape != (n, N_FEATURES):
            raise ValueError(f"ReceiverRun.used must have shape (n, {N_FEATURES}); got {used.shape}")
        checks = (("true", np.float64, (n, N_FEATURES)), ("concealed", np.bool_, (n,)),
                  ("horizon", np.int64, (n,)), ("scored", np.bool_, (n,)))
        object.__setattr__(self, "used", _frozen(used))
        for name, dtype, shape in checks:
            a = np.asarray(getattr(self, name))
            if a.shape != shape:
                raise ValueError(f"ReceiverRun.{name} must have shape {shape}; got {a.shape}")
            object.__setattr__(self, name, _frozen(a.astype(dtype, copy=False)))
        if np.any((self.horizon > 0) != self.concealed):
            raise ValueError("ReceiverRun.horizon must be > 0 exactly on the concealed rows")

    def loss_runs(self) -> tuple[np.ndarray, np.ndarray]:
        """(first row, length) of each loss run (consecutive concealed rows), from ``horizon``."""
        h = self.horizon
        ends = np.flatnonzero((h > 0) & (np.r_[h[1:], 0] == 0))
        return ends - h[ends] + 1, h[ends]

    @property
    def remote(self) -> str:
        """The side whose rows this receiver receives."""
        return OTHER_SIDE[self.side]

    def __len__(self) -> int:
        return self.used.shape[0]


@dataclass(frozen=True, eq=False)
class LoopRun:
    """One closed-loop or replay run, both receivers."""

    mode: str               # "closed-loop" | "replay"
    trace: Trace            # the rows as they happened in this run
    receivers: dict[str, ReceiverRun]
    reference: Trace | None  # closed loop: the loss-free run, same intent and seeds; replay: None
    transport: dict[str, Any] = field(default_factory=dict)  # per direction: scheme, packets sent, …
    boundary: dict[str, Any] | None = None  # replay: own features hidden during a loss run, per side
    config: dict[str, Any] = field(default_factory=dict)  # loss model, rate, burst, seed, methods, …

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ValueError(f"LoopRun.mode must be one of {MODES}; got {self.mode!r}")
        for side, rec in self.receivers.items():
            if not isinstance(rec, ReceiverRun) or rec.side != side:
                raise ValueError(f"LoopRun.receivers[{side!r}] must be the ReceiverRun of side {side!r}")
            if len(rec) != len(self.trace):
                raise ValueError(f"LoopRun.receivers[{side!r}] has {len(rec)} rows; the trace has "
                                 f"{len(self.trace)}")
        if self.mode == "closed-loop" and self.reference is None:
            raise ValueError("a closed-loop LoopRun needs its loss-free reference trace")
        if self.mode == "replay" and self.boundary is None:
            raise ValueError("a replay LoopRun must state its information boundary")
