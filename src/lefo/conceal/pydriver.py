"""A plain-Python receiver over the concealer protocol: the reference driver of the kernels' tests
and of the per-call benchmark (``benchmarks/bench_conceal_kernels.py``).

Independent of the compiled drivers (:mod:`lefo.conceal.replay`, the simulator's loop): it stores
rows in the two rings and calls ``k_reset`` / ``k_observe`` / ``k_predict`` one at a time, as a
receiver does, with the replay's information boundary: the robot side sees none of its own rows
during a loss run (``o = j``); the human side sees its own rows up to the one before the concealed
one (``o = t − 1``, as in the closed loop), and as its own force what its device displays (the
concealment). Beyond :data:`~lefo.conceal.kernel.MAX_HORIZON`
rows of a run the last concealment is held, as every receiver does. The first row is received.
Given the co-located sender's log (``sent``), it tells the kernel after each row it sent
(``k_sent``, after that tick's observe or predict, as the loop does).
"""

from __future__ import annotations

from typing import Callable

import numpy as np

from ..errors import ConfigError
from .kernel import MAX_HORIZON, RING, ConcealKernel, fill_run, k_observe, k_predict, k_reset, k_sent

__all__ = ["receive", "Timings", "windows_one_step"]


class Timings:
    """Nanoseconds of every ``k_observe`` and ``k_predict`` call of :func:`receive` (``clock``:
    e.g. :func:`time.perf_counter_ns`; the Python → compiled dispatch is included), and each
    predict call's horizon (rows since the last real one: 1 is a run's first row)."""

    def __init__(self, clock: Callable[[], int]) -> None:
        self.clock = clock
        self.observe_ns: list[int] = []
        self.predict_ns: list[int] = []
        self.predict_h: list[int] = []


def receive(kern: ConcealKernel, own_true: np.ndarray, rem_true: np.ndarray, lost: np.ndarray,
            timings: Timings | None = None, robot_sees_own: bool = False,
            sent: np.ndarray | None = None) -> np.ndarray:
    """(n, 9) the remote values the receiver used at each row (real where received).

    ``robot_sees_own``: the robot side reads its own rows up to t − 1 during a loss run, as in
    the closed loop (its own rows are real there), instead of the replay boundary's o = j.
    ``sent``: bool (n,), which own rows this side's sender sent (None: no log is kept)."""
    if sent is not None and np.shape(sent) != (len(rem_true),):
        raise ConfigError(f"sent must be a bool array of one flag per row, shape ({len(rem_true)},); got {np.shape(sent)}")
    human = kern.side == "human"
    st, sw, si = kern.buffers()
    args = (kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
    own, rem = np.zeros((RING, 9)), np.zeros((RING, 9))
    out, used = np.zeros(9), np.zeros_like(rem_true)
    clock = timings.clock if timings is not None else None
    k_reset(*args)
    j = -1
    for t in range(len(rem_true)):
        own[t % RING] = own_true[t]
        if not lost[t] or j < 0:
            rem[t % RING] = rem_true[t]
            if 0 <= j < t - 1:  # a run ended: later windows read it filled in
                fill_run(rem, j, t)
            j = t
            t0 = clock() if clock else 0
            k_observe(*args, own, rem, j, t)
            if clock:
                timings.observe_ns.append(clock() - t0)
        else:
            if t - j < MAX_HORIZON:  # beyond it: the last concealment is held
                t0 = clock() if clock else 0
                k_predict(*args, own, rem, j, t - 1 if human or robot_sees_own else j, t, out)
                if clock:
                    timings.predict_ns.append(clock() - t0)
                    timings.predict_h.append(t - j)
            rem[t % RING] = out
            if human:
                own[t % RING, 6:9] = out[6:9]
        if sent is not None and sent[t]:
            k_sent(*args, t)
        used[t] = rem[t % RING]
    return used


def windows_one_step(kern: ConcealKernel, own_win: np.ndarray, rem_win: np.ndarray) -> np.ndarray:
    """(m, 9) one step ahead from each window alone: a fresh receiver observes the window's w
    remote rows (own rows up to each), then conceals row w with own rows up to w (the batch form
    of a stateful kernel; in a stream it sees the whole history)."""
    m, w = rem_win.shape[0], rem_win.shape[1]
    out = np.empty((m, rem_win.shape[2]))
    own = np.zeros((RING, own_win.shape[2]))
    rem = np.zeros((RING, rem_win.shape[2]))
    row = np.empty(rem_win.shape[2])
    for i in range(m):
        own[1:w + 1] = own_win[i]
        own[0] = own_win[i, 0]
        rem[:w] = rem_win[i]
        st, sw, si = kern.buffers()
        args = (kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
        k_reset(*args)
        for t in range(w):
            k_observe(*args, own, rem, t, t)
        k_predict(*args, own, rem, w - 1, w, w, row)
        out[i] = row
    return out
