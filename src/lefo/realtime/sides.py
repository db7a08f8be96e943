"""What one endpoint computes per tick: the side it plays, in either mode of a live session.

Every mode runs the deadband transport of :mod:`lefo.network.transport` (slots, keep-alives, the
newest-update index, acknowledgements) and one receiver that holds the newest update and conceals
through its kernel (``k_reset`` / ``k_observe`` / ``k_predict``) exactly when the transport says its
value is stale or superseded — the simulator's rule (:func:`lefo.sim.step._receiver_tick`).

- ``closed-loop``: :class:`ClosedSide` runs the simulator's own half of the loop
  (:func:`lefo.sim.step.operator_tick` — intent, arm impedance, device quantisation and velocity
  filter — or :func:`~lefo.sim.step.remote_tick` — finger proxy and contact force); what the
  receiver used (held or concealed) is what the device displays or the proxy follows next.
- ``replay``: :class:`ReplaySide` sends the recorded rows (every row a packet, as the concealment
  sweep's replay) and conceals behind the information boundary of :mod:`lefo.conceal.replay`:
  while its value is not current, a receiver sees of its own recorded rows only the features that
  do not depend on the lost stream (the human side's hidden force is its own concealment of the
  robot force, what its device showed, or held where the trace's mapping says it is a hand-force
  sensor; the robot side sees none of its own rows until the run ends), reads its own rows up to
  t − 1 at tick t, and fills a finished run with :func:`~lefo.conceal.kernel.fill_run`.

Packets come in through :meth:`Side.store` (the slot's header and row into the receiver's
copies) and :meth:`Side.hand_over` (the slot into this tick's arrival list: at the tick the
channel's schedule says, or at once when it came later), and :meth:`Side.tick` computes tick t; the
slot's header and row to send are then in ``kind_tx`` / ``upd_tx`` / ``ack_tx`` / ``rows_tx``.
All arrays are preallocated; nothing allocates per tick.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import Any

import numba as nb
import numpy as np

from ..conceal.kernel import MAX_HORIZON, RING, ConcealKernel, fill_run, k_observe, k_predict, k_reset
from ..network.transport import CURRENT, rx_state, tx_decide
from ..sim.step import _arrivals, _header
from ..sim.step import operator_state, operator_tick, remote_state, remote_tick

__all__ = ["Side", "ClosedSide", "ReplaySide", "replay_tick"]


class Side(ABC):
    """The transport's receiver and sender arrays of one endpoint over ``n`` rows."""

    def __init__(self, side: str, kernel: ConcealKernel, n: int, tp: np.ndarray, slack: int) -> None:
        self.side, self.kernel, self.n, self.tp, self.slack = side, kernel, n, tp, int(slack)
        self.st, self.sw, self.si = kernel.buffers()
        # received copies of the peer's slots (kind, update index, acknowledgement, row)
        self.kind_rx = np.zeros(n, dtype=np.int8)
        self.upd_rx = np.zeros(n, dtype=np.int64)
        self.ack_rx = np.zeros(n, dtype=np.int64)
        self.rows_rx = np.zeros((n, 9))
        self.seen = np.zeros(n, dtype=np.bool_)
        self.handed = np.zeros(n, dtype=np.bool_)
        self.starts = np.zeros(n + 1, dtype=np.int64)
        self.packets = np.zeros(4 * n + 16, dtype=np.int64)
        self.count = 0
        # this side's slots as sent, and what its receiver did
        self.kind_tx = np.zeros(n, dtype=np.int8)
        self.upd_tx = np.zeros(n, dtype=np.int64)
        self.ack_tx = np.zeros(n, dtype=np.int64)
        self.used = np.zeros((n, 9))
        self.state = np.zeros(n, dtype=np.int8)
        self.held = np.zeros(n, dtype=np.int64)
        self.heard = np.zeros(n, dtype=np.bool_)
        k_reset(kernel.kind, kernel.ip, kernel.fp, kernel.wp, self.st, self.sw, self.si)

    @property
    @abstractmethod
    def rows_tx(self) -> np.ndarray:
        """(n, 9) this side's rows (what a data packet of slot t carries)."""

    def store(self, slot: int, kind: int, update: int, ack: int, row: np.ndarray | None) -> bool:
        """A packet of ``slot`` came in: keep its header and row; False (nothing stored) for a second copy."""
        if self.seen[slot]:
            return False
        self.seen[slot] = True
        self.kind_rx[slot], self.upd_rx[slot], self.ack_rx[slot] = kind, update, ack
        if row is not None:
            self.rows_rx[slot] = row
        return True

    def hand_over(self, slot: int) -> None:
        """Stored ``slot`` reaches the receiver at this tick (the next :meth:`tick`)."""
        if not self.handed[slot] and self.count < self.packets.shape[0]:
            self.handed[slot] = True
            self.packets[self.count] = slot
            self.count += 1

    def arrive(self, slot: int, kind: int, update: int, ack: int, row: np.ndarray | None) -> bool:
        """:meth:`store` then :meth:`hand_over` (a packet that arrives at its tick)."""
        if not self.store(slot, kind, update, ack, row):
            return False
        self.hand_over(slot)
        return True

    def tick(self, t: int) -> None:
        """Tick t: this tick's arrivals, the receiver, this side's row and slot t's header."""
        self.starts[t + 1] = self.count
        self._tick(t)

    @abstractmethod
    def _tick(self, t: int) -> None:
        """This side's own work at tick t (its receiver, its row, slot t's header)."""

    def kernel_args(self) -> tuple[Any, ...]:
        k = self.kernel
        return (k.kind, k.ip, k.fp, k.wp, self.st, self.sw, self.si)


class ClosedSide(Side):
    """One half of the simulator's closed loop (``inputs``: :class:`lefo.sim.runner.LoopInputs`
    arrays, as the session ships them: see :meth:`lefo.realtime.teleop.TeleopSession`)."""

    def __init__(self, side: str, kernel: ConcealKernel, inputs: dict[str, np.ndarray], tp: np.ndarray,
                 slack: int, lag_tx: int) -> None:
        n = int(inputs["rows"][0])
        super().__init__(side, kernel, n, tp, slack)
        self.lag_tx = int(lag_tx)  # the outgoing direction's largest delay (ticks)
        self.inputs = inputs
        self.own_rows = np.zeros((n, 9))
        self.hand_or_goal = np.zeros((n, 3))
        self.constraints = np.zeros(n, dtype=np.int8)
        self.slipping = np.zeros(n, dtype=np.bool_)
        self.s = operator_state() if side == "human" else remote_state()

    @property
    def rows_tx(self) -> np.ndarray:
        return self.own_rows

    def _tick(self, t: int) -> None:
        i, s = self.inputs, self.s
        if self.side == "human":
            operator_tick(t, i["intent"], i["intent_v"], i["grip"], i["operator"], i["device"], int(i["window"][0]),
                          i["forward"], float(i["dt"][0]), self.tp, self.slack, self.lag_tx, *self.kernel_args(),
                          self.starts, self.packets, self.kind_rx, self.upd_rx, self.ack_rx, self.rows_rx,
                          s["f"], s["sf"], s["rb"], s["hold"], s["own"], s["rem"], s["out"], s["ib"],
                          self.own_rows, self.hand_or_goal, self.used, self.state, self.held, self.heard,
                          self.kind_tx, self.upd_tx, self.ack_tx)
        else:
            remote_tick(t, i["init"], i["planes"], i["boxes"], i["contact"], i["device"], int(i["window"][0]),
                        i["backward"], float(i["dt"][0]), self.tp, self.slack, self.lag_tx, *self.kernel_args(),
                        self.starts, self.packets, self.kind_rx, self.upd_rx, self.ack_rx, self.rows_rx,
                        s["f"], s["sb"], s["rf"], s["hold"], s["own"], s["rem"], s["out"], s["ib"],
                        self.own_rows, self.hand_or_goal, self.constraints, self.slipping, self.used,
                        self.state, self.held, self.heard, self.kind_tx, self.upd_tx, self.ack_tx)


class ReplaySide(Side):
    """Replays recorded ``own`` rows (n, 9); conceals behind ``hidden`` (bool (9,), the own
    features it may not see while its value is not current); ``init``: the remote row it holds
    before the first arrival (the recording's first); ``displayed``: the human side's hidden force
    is its own concealment (else its value before the run)."""

    def __init__(self, side: str, kernel: ConcealKernel, own: np.ndarray, init: np.ndarray, hidden: np.ndarray,
                 tp: np.ndarray, slack: int, displayed: bool = True) -> None:
        n = int(own.shape[0])
        super().__init__(side, kernel, n, tp, slack)
        self.own_rows = np.ascontiguousarray(own, dtype=np.float64)
        self.hidden = np.ascontiguousarray(hidden, dtype=np.bool_)
        self.force_conc = side == "human" and bool(displayed)
        self.hold = np.ascontiguousarray(init, dtype=np.float64).copy()
        self.ss = np.array([-1, -1, -1, 0])
        self.rs = np.array([-1, -1, 0, 0])
        self.own = np.zeros((RING, 9))
        self.rem = np.zeros((RING, 9))
        self.out = np.zeros(9)
        self.ib = np.zeros(3, dtype=np.int64)  # newest real row j, own rows seen up to o, in a run

    @property
    def rows_tx(self) -> np.ndarray:
        return self.own_rows

    def _tick(self, t: int) -> None:
        replay_tick(t, self.own_rows, self.hidden, bool(self.hidden.all()), self.force_conc, self.tp,
                    self.slack, *self.kernel_args(), self.starts, self.packets, self.kind_rx, self.upd_rx,
                    self.ack_rx, self.rows_rx, self.ss, self.rs, self.hold, self.own, self.rem, self.out,
                    self.ib, self.used, self.state, self.held, self.heard, self.kind_tx, self.upd_tx, self.ack_tx)


@nb.njit(cache=True, nogil=True)
def _reveal(own, own_rows, hidden, hide_all, force_conc, first, last):  # pragma: no cover - compiled
    """The run is over: own rows first … last become visible (the human's displayed force stays
    what its device showed), as :func:`lefo.conceal.replay._replay`."""
    for q in range(first, last + 1):
        for f in range(9):
            if hide_all or not (force_conc and f >= 6 and hidden[f]):
                own[q % RING, f] = own_rows[q, f]


@nb.njit(cache=True, nogil=True)
def replay_tick(t, own_rows, hidden, hide_all, force_conc, tp, slack, kind, ip, fp, wp, st, sw, si,
                starts, packets, kind_rx, upd_rx, ack_rx, rows_rx, ss, rs, hold, own, rem, out, ib,
                used, state_out, held_out, heard, kind_tx, upd_tx, ack_tx):  # pragma: no cover - compiled
    """Tick t of a replaying endpoint: arrivals, the receiver behind the boundary, slot t's header
    (every row is an update)."""
    _arrivals(t, starts, packets, kind_rx, upd_rx, ack_rx, rs, ss, rows_rx, hold, heard)
    state = rx_state(t, tp, slack, rs)
    state_out[t] = state
    held_out[t] = rs[0]
    tt = t % RING
    if state == CURRENT:
        for f in range(9):
            own[tt, f] = own_rows[t, f]
            rem[tt, f] = hold[f]
            used[t, f] = hold[f]
        if ib[2] != 0:  # the run ended: its rows filled in, its own rows visible
            fill_run(rem, ib[0], t)
            _reveal(own, own_rows, hidden, hide_all, force_conc, ib[0] + 1, t - 1)
            ib[2] = 0
        ib[0], ib[1] = t, t
        k_observe(kind, ip, fp, wp, st, sw, si, own, rem, t, t)
    else:
        ib[2] = 1
        j = ib[0]
        if not hide_all:  # own row t with its hidden features replaced
            for f in range(9):
                if not hidden[f]:
                    own[tt, f] = own_rows[t, f]
                elif force_conc and f >= 6:
                    own[tt, f] = used[t - 1, f] if t > 0 else own_rows[0, f]  # the force its device showed
                else:
                    own[tt, f] = own_rows[j, f]
            ib[1] = t - 1  # a concealment at tick t reads own rows up to t − 1, as in the loop
        if t - j < MAX_HORIZON:
            k_predict(kind, ip, fp, wp, st, sw, si, own, rem, j, ib[1], t, out)
        for f in range(9):
            rem[tt, f] = out[f]
            used[t, f] = out[f]
    kind_t = tx_decide(t, True, tp, ss)
    _header(t, kind_t, tp, ss, rs, kind_tx, upd_tx, ack_tx)
