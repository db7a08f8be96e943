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

import hashlib
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, DataError
from ..features import N_FEATURES, OTHER_SIDE
from ..trace import Trace

__all__ = ["ReceiverPart", "joined", "loop_parts", "validation_sweep", "LOOP_TRAIN_FRACTION"]

#: The share of a loss-free fitting run's rows that train (:func:`loop_parts`); the rest validate.
LOOP_TRAIN_FRACTION = 0.7


@dataclass(frozen=True, eq=False)
class ReceiverPart:
    """Aligned (n, 9) arrays of one receiving side: own rows, remote view, remote truth."""

    side: str
    own: np.ndarray
    view: np.ndarray
    true: np.ndarray
    sample_rate_hz: float = 1000.0
    #: rows where a new segment (a trial of a dataset joined from several) begins, ascending, in
    #: 0 … n − 1: no window and no horizon may reach across one. 0 among them: the part is a
    #: recording of its own, not the continuation of the part before it (see :func:`joined`).
    starts: tuple[int, ...] = ()
    #: every ``anchor_stride``-th row anchors the fits that take this part's rows as samples
    #: (ridge-direct's): a simulated fitting run made k times longer than needed sets k, which spreads
    #: as many anchors over k times as many movements (rows 1 ms apart are nearly the same sample).
    anchor_stride: int = 1

    def __post_init__(self) -> None:
        if not isinstance(self.anchor_stride, (int, np.integer)) or self.anchor_stride < 1:
            raise ConfigError(f"ReceiverPart anchor_stride must be an integer >= 1; got {self.anchor_stride!r}")
        shapes = {a: np.shape(getattr(self, a)) for a in ("own", "view", "true")}
        n = shapes["own"][0] if len(shapes["own"]) == 2 else -1
        if any(s != (n, N_FEATURES) for s in shapes.values()):
            raise DataError(f"ReceiverPart arrays must all have shape (n, {N_FEATURES}); got {shapes}")
        starts = tuple(int(s) for s in self.starts)
        if any(not 0 <= a < n for a in starts) or list(starts) != sorted(set(starts)):
            raise DataError(f"ReceiverPart segment starts must be distinct rows in 0 … {n - 1}, ascending; "
                            f"got {starts}")
        object.__setattr__(self, "starts", starts)

    def digest(self) -> str:
        """A digest of everything in the part (its arrays, rate, segments and anchor stride)."""
        h = hashlib.sha256(f"{self.side}|{self.sample_rate_hz!r}|{self.starts}|{self.anchor_stride}".encode())
        for a in (self.own, self.view, self.true):
            h.update(str(a.shape).encode())
            h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        return h.hexdigest()

    def within(self, rows: np.ndarray, back: int, ahead: int) -> np.ndarray:
        """(m,) bool: rows j whose rows j − back … j + ahead all lie in one segment."""
        rows = np.asarray(rows, dtype=np.int64)
        s = np.asarray(self.starts, dtype=np.int64)
        return np.searchsorted(s, rows - back, side="right") == np.searchsorted(s, rows + ahead, side="right")

    def continuous_rows(self, lookback: int) -> np.ndarray:
        """(n,) bool: rows with ``lookback`` rows of their own segment before them (as
        :meth:`lefo.trace.Trace.continuous_rows`, and false for the first ``lookback`` rows)."""
        rows = np.arange(len(self))
        return self.within(rows, lookback, 0) & (rows >= lookback)

    def anchors(self, back: int, ahead: int) -> np.ndarray:
        """Rows j = back … n − ahead − 1 with rows j − back … j + ahead in one segment: the anchors
        a fit may learn from (history and targets from one trial)."""
        j = np.arange(back, len(self) - ahead)
        return j[self.within(j, back, ahead)]

    def __len__(self) -> int:
        return self.own.shape[0]

    @classmethod
    def from_trace(cls, trace: Trace, side: str) -> "ReceiverPart":
        """Replay semantics: the receiver's view of the remote side is the remote side's rows."""
        rem = trace.side(OTHER_SIDE[side])
        return cls(side, trace.side(side), rem, rem, float(trace.sample_rate_hz), trace.segment_starts())

    @classmethod
    def from_loop(cls, run, side: str, start: int = 0, stop: int | None = None,
                  anchor_stride: int = 1) -> "ReceiverPart":
        """Closed-loop semantics, from a :class:`~lefo.conceal.run.LoopRun` (loss-free for fitting):
        the view is what the receiver used (delayed, held between deadband updates)."""
        rec = run.receivers[side]
        sl = slice(start, stop)
        return cls(side, run.trace.side(side)[sl], rec.used[sl], rec.true[sl], float(run.trace.sample_rate_hz),
                   anchor_stride=anchor_stride)


def loop_parts(run, side: str, train_fraction: float = LOOP_TRAIN_FRACTION,
               anchor_stride: int = 1) -> tuple[ReceiverPart, ReceiverPart]:
    """The chronological training and validation parts of one side of a loss-free closed-loop run,
    all of it: such a run is only fitted on (every score is on runs of other seeds), so no test part
    is held back. The first ``train_fraction`` of the rows train, the rest validate; both parts
    carry ``anchor_stride`` (:class:`ReceiverPart`)."""
    if not 0.0 < train_fraction < 1.0:
        raise ConfigError(f"loop_parts: train_fraction must lie in (0, 1); got {train_fraction!r}")
    a = int(round(len(run.trace) * train_fraction))
    return (ReceiverPart.from_loop(run, side, 0, a, anchor_stride),
            ReceiverPart.from_loop(run, side, a, len(run.trace), anchor_stride))


def joined(train: ReceiverPart, val: ReceiverPart) -> ReceiverPart:
    """The training and validation parts one after the other, the validation part's segment starts
    shifted (its row 0 among them where it is a recording of its own, e.g. a split by trial; not
    where the two are one run cut in two, as a closed-loop run's parts)."""
    return ReceiverPart(train.side, np.concatenate([train.own, val.own]), np.concatenate([train.view, val.view]),
                        np.concatenate([train.true, val.true]), train.sample_rate_hz,
                        (*train.starts, *(len(train) + s for s in val.starts)), train.anchor_stride)


def validation_sweep(name: str, train: ReceiverPart, val: ReceiverPart, horizons: int,
                     window: int) -> tuple[ReceiverPart, int, int, np.ndarray]:
    """The training and validation parts joined, for a receiver run over both that is scored on the
    validation anchors: (the joined part, the first anchor, the number of anchors m, keep (m,)
    bool) — anchors first … first + m − 1, each with ``horizons`` rows after it and ``window``
    rows of validation history; ``keep`` the anchors whose window and horizons lie in one segment
    (the receiver runs through every row; only those are scored). A validation part too short for
    them is refused, naming ``name``."""
    both = joined(train, val)
    first = len(train) + window
    m = len(both) - horizons - first
    keep = both.within(first + np.arange(max(m, 0)), window, horizons)
    if m <= 0 or not keep.any():
        raise DataError(f"{name}: the validation part ({len(val)} rows) is too short for "
                        f"{horizons} horizons and a window of {window} within one trial")
    return both, first, m, keep
