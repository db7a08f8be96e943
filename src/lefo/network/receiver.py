"""The receiving end of a link direction: zero-order hold over a delivery schedule.

At tick t the receiver holds the sample with the largest send index among those sent and
arrived by t; a packet older than one already applied is stale and ignored (this is how
reordering by jitter is handled). :func:`receive_zoh` does it for a whole run at once
(vectorised); :func:`arrival_table` and the jitted :func:`zoh_deliver` do the same tick by
tick, for closed loops where the values are produced as the loop runs.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from lefo.errors import DataError
from lefo.network._checks import check_count

__all__ = ["receive_zoh", "arrival_table", "zoh_deliver"]


def _check_schedule(n: int, sent: np.ndarray | None, arrival: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    arr = np.asarray(arrival)
    if arr.shape != (n,) or not np.issubdtype(arr.dtype, np.integer):
        raise DataError(
            f"arrival must be an integer array of shape ({n},) (one tick per sent sample, −1 = "
            f"lost); got dtype {arr.dtype} and shape {arr.shape}."
        )
    arr = arr.astype(np.int64, copy=False)
    if sent is None:
        mask = np.ones(n, dtype=np.bool_)
    else:
        mask = np.asarray(sent)
        if mask.shape != (n,) or mask.dtype != np.bool_:
            raise DataError(
                f"sent must be a bool array of shape ({n},); got dtype {mask.dtype} and "
                f"shape {mask.shape}."
            )
    index = np.arange(n, dtype=np.int64)
    bad = (arr != -1) & (arr < index)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise DataError(
            f"arrival[{i}] = {int(arr[i])} is before its send tick {i}: arrivals must be −1 "
            "(lost) or ≥ the send index (use Channel.schedule)."
        )
    return mask, arr


def receive_zoh(values: np.ndarray, sent: np.ndarray | None,
                arrival: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """What the receiver holds at each tick, with zero-order hold.

    values: (n, d) (or (n,)) the sender's sample at each tick; sent: bool (n,) whether tick
    i's sample was put on the wire (None = every tick); arrival: int (n,) from
    :meth:`Channel.schedule`.

    At tick t the receiver holds the sample with the largest send index among those sent
    and arrived by t (0 ≤ arrival ≤ t). A packet older than one already applied is stale and
    ignored, which is how reordering by jitter is handled. Before the first arrival the
    receiver holds ``values[0]`` (as if initialised with the sender's first state).

    Returns ``(held, fresh, age)``: held like ``values``; fresh bool (n,) True where a newer
    sample was applied at t; age int64 (n,) = t − send index of the held sample (ticks),
    which is t before the first arrival.
    """
    vals = np.asarray(values)
    if vals.ndim not in (1, 2):
        raise DataError(f"values must have shape (n, d) or (n,); got {vals.shape}.")
    n = vals.shape[0]
    mask, arr = _check_schedule(n, sent, arrival)
    index = np.arange(n, dtype=np.int64)
    ok = mask & (arr >= 0) & (arr < n)
    # newest[t] = largest send index arriving exactly at tick t (−1 if none)
    newest = np.full(n, -1, dtype=np.int64)
    np.maximum.at(newest, arr[ok], index[ok])
    # applied[t] = max over ticks ≤ t: newest sample arrived by t
    applied = np.maximum.accumulate(newest) if n else newest
    fresh = np.empty(n, dtype=np.bool_)
    if n:
        fresh[0] = applied[0] >= 0
        fresh[1:] = applied[1:] > applied[:-1]
    held_index = np.maximum(applied, 0)
    held = vals[held_index]
    age = index - held_index
    return held, fresh, age


def arrival_table(arrival: np.ndarray, n_ticks: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Arrivals grouped by tick, for tick-by-tick receivers (a jitted loop, a UDP runtime).

    Returns ``(starts, packets)``: the send indices arriving at tick t are
    ``packets[starts[t]:starts[t + 1]]`` in increasing order; ``starts`` has n_ticks + 1
    entries (n_ticks defaults to len(arrival)); lost packets and arrivals at or beyond
    n_ticks are left out.
    """
    arr = np.asarray(arrival)
    if arr.ndim != 1 or not np.issubdtype(arr.dtype, np.integer):
        raise DataError(f"arrival must be a 1-D integer array; got dtype {arr.dtype}, shape {arr.shape}.")
    arr = arr.astype(np.int64, copy=False)
    ticks = arr.size if n_ticks is None else check_count(n_ticks, "n_ticks")
    keep = np.flatnonzero((arr >= 0) & (arr < ticks))
    # stable sort by arrival tick keeps send order within a tick
    packets = keep[np.argsort(arr[keep], kind="stable")].astype(np.int64)
    counts = np.bincount(arr[keep], minlength=ticks)
    starts = np.zeros(ticks + 1, dtype=np.int64)
    np.cumsum(counts, out=starts[1:])
    return starts, packets


@njit(cache=True, nogil=True)
def zoh_deliver(t, starts, packets, sent, applied):  # pragma: no cover - compiled
    """Apply the packets arriving at tick t; return the send index now held (−1: none yet).

    ``starts, packets`` come from :func:`arrival_table`; ``sent`` (bool, by send index) says
    which ticks' samples were put on the wire and ``applied`` is the index held before t.
    Since arrival ≥ send index, every packet arriving at t was sent at or before t: decide
    what tick t sends first, then deliver. The receiver then holds ``values[max(applied, 0)]``
    and a new sample arrived iff the result differs from ``applied``. Allocates nothing.
    """
    for j in range(starts[t], starts[t + 1]):
        i = packets[j]
        if sent[i] and i > applied:  # stale or never-sent packets are ignored
            applied = i
    return applied
