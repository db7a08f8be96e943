"""What a receiver learns from: its own rows, the remote rows as it had them, and the truth.

A concealer at a receiver sees the remote stream as it arrived — delayed by the link and held
between deadband updates — while its concealment is scored against the remote side's actual
rows. A :class:`ReceiverPart` holds the three aligned (n, 9) arrays of one side over one
stretch: ``own`` (its own rows), ``view`` (the remote rows as its ring held them) and ``true``
(the remote side's actual rows). From a trace alone the view is the remote side itself
(:meth:`ReceiverPart.from_trace`, the replay's semantics); from a loss-free closed-loop run
it is what the receiver actually used (:meth:`ReceiverPart.from_loop`, the closed loop's).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import DataError
from ..features import N_FEATURES, OTHER_SIDE
from ..trace import SPLIT_FRACTIONS, Trace

__all__ = ["ReceiverPart", "loop_parts", "validation_sweep"]


@dataclass(frozen=True, eq=False)
class ReceiverPart:
    """Aligned (n, 9) arrays of one receiving side: own rows, remote view, remote truth."""

    side: str
    own: np.ndarray
    view: np.ndarray
    true: np.ndarray
    sample_rate_hz: float = 1000.0

    def __post_init__(self) -> None:
        shapes = {a: np.shape(getattr(self, a)) for a in ("own", "view", "true")}
        n = shapes["own"][0] if len(shapes["own"]) == 2 else -1
        if any(s != (n, N_FEATURES) for s in shapes.values()):
            raise DataError(f"ReceiverPart arrays must all have shape (n, {N_FEATURES}); got {shapes}")

    def __len__(self) -> int:
        return self.own.shape[0]

    @classmethod
    def from_trace(cls, trace: Trace, side: str) -> "ReceiverPart":
        """Replay semantics: the receiver's view of the remote side is the remote side's rows."""
        rem = trace.side(OTHER_SIDE[side])
        return cls(side, trace.side(side), rem, rem, float(trace.sample_rate_hz))

    @classmethod
    def from_loop(cls, run, side: str, start: int = 0, stop: int | None = None) -> "ReceiverPart":
        """Closed-loop semantics, from a :class:`~lefo.conceal.run.LoopRun` (loss-free for fitting):
        the view is what the receiver used (delayed, held between deadband updates)."""
        rec = run.receivers[side]
        sl = slice(start, stop)
        return cls(side, run.trace.side(side)[sl], rec.used[sl], rec.true[sl], float(run.trace.sample_rate_hz))


def loop_parts(run, side: str, fractions: tuple[float, float, float] = SPLIT_FRACTIONS) -> tuple[ReceiverPart, ReceiverPart]:
    """The chronological training and validation parts of one side of a loss-free closed-loop run."""
    a, b = run.trace.split_indices(fractions)
    return ReceiverPart.from_loop(run, side, 0, a), ReceiverPart.from_loop(run, side, a, b)


def validation_sweep(name: str, train: ReceiverPart, val: ReceiverPart, horizons: int,
                     window: int) -> tuple[np.ndarray, np.ndarray, np.ndarray, int, int]:
    """The training and validation parts joined, for a receiver run over both that is scored on the
    validation anchors: (own, view, true (n, 9), the first anchor, the number of anchors m) —
    anchors first … first + m − 1, each with ``horizons`` rows after it and ``window`` rows of
    validation history; a validation part too short for them is refused, naming ``name``."""
    own = np.concatenate([train.own, val.own])
    view = np.concatenate([train.view, val.view])
    true = np.concatenate([train.true, val.true])
    first = len(train) + window
    m = len(own) - horizons - first
    if m <= 0:
        raise DataError(f"{name}: the validation part ({len(val)} rows) is too short for "
                        f"{horizons} horizons and a window of {window}")
    return own, view, true, first, m
