"""The 1 kHz closed teleoperation loop: operator → device → network → proxy → network → device.

One tick t (dt = 1 ms), in this order:

1. **Human side.** Backward packets that arrive at t are applied (:func:`lefo.network.transport.rx_packet`:
   a newer update replaces the held robot row; every header tells the newest update index and
   acknowledges forward updates). The hand is at intent + deviation e, stopped at the workspace
   walls; the device reports the quantised position and its 15 ms backward-difference velocity.
   The human receiver's robot row for t is the held row when it is current (unless its concealer
   suspects an update that has not arrived yet, :func:`lefo.conceal.kernel.k_suspect`), else its
   concealer's (:func:`lefo.conceal.kernel.k_predict`; stale or superseded,
   :func:`~lefo.network.transport.rx_state`);
   the device displays that row's force (clamped to 8 N), which is the human row t. The arm then
   integrates M ë + B ė + K e = F_displayed over [t, t + 1) (semi-implicit Euler).
2. **Forward sender.** The deadband fires when the velocity leaves its Weber sphere or the position
   moved more than the cap (first tick always); the transport scheme may re-send, or send a
   header-only keep-alive / acknowledgement (:func:`~lefo.network.transport.tx_decide`, ``tx_header``).
3. **Robot side.** Forward packets that arrive at t are applied; the robot receiver's human row for
   t (held or concealed) gives the proxy's goal (its position); one finger-proxy step;
   F = k (proxy − goal) − b v_goal in contact, clamped to 8 N; the robot row t is proxy position,
   its 15 ms velocity and F.
4. **Backward sender.** F by the Weber rule (first tick always), and the transport's re-sends and
   headers.

Packets carry the sender's whole row (9 features); the human device uses the force, the robot the
position. Each receiver keeps rings of its own and the remote rows (:mod:`lefo.conceal.kernel`) and
runs its concealer only through ``k_reset`` / ``k_observe`` / ``k_predict`` (own rows up to t − 1:
row t's own force or position is what is being decided). With the ``plain`` scheme without
keep-alives a receiver never knows it missed an update, so it never conceals: the loop is then
today's deadband-and-hold loop, bit for bit.

Initial state: the robot's goal and proxy start at the device's first position (what
:func:`lefo.network.channel.receive_zoh` assumes before the first arrival), so the first
robot force is exactly 0 and the hand's held force starts at that 0. The channel schedules
do not depend on the signals and are drawn before the loop, one slot per tick; every send
decision is made inside it, tick by tick. Nothing in the loop allocates. Each tick is the two
halves of :mod:`lefo.sim.step` (the operator side, then the remote side), the very functions a
live session's endpoints run.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..conceal.kernel import RING, k_reset
from .step import operator_tick, remote_tick

__all__ = ["closed_loop", "N_OUTPUTS"]

#: The loop's output arrays are its last N_OUTPUTS arguments.
N_OUTPUTS = 16


@njit(cache=True, nogil=True)
def closed_loop(x_int, v_int, grip, operator, device, window, planes, boxes, contact,
                forward, f_starts, f_packets, backward, b_starts, b_packets, dt,
                tp, slack_f, slack_b,
                hk, h_ip, h_fp, h_wp, h_st, h_sw, h_si,
                rk, r_ip, r_fp, r_wp, r_st, r_sw, r_si,
                human, robot, goal_out, hand_out, constraints, slipping_out,
                kind_f, kind_b, held_f, held_b, state_f, state_b, heard_f, heard_b,
                used_h, used_r):  # pragma: no cover - compiled
    """Run the loop over n = len(x_int) ticks, filling the output arrays in place.

    Inputs: intent position/velocity (n, 3) m, m/s; grip (n,); operator = (M kg, B N·s/m,
    K N/m, K grip gain, B grip gain); device = (half width m, resolution m, max force N); window = velocity
    window in ticks; planes (P, 4), boxes (B, 6); contact = (k N/m, μs, μd, hysteresis, ε m,
    b N·s/m); forward = (velocity k, velocity floor m/s, position cap m); backward =
    (force k, force floor N); arrival tables (starts, packets) per direction, one slot per tick;
    dt s; tp the transport's parameters (:meth:`TransportConfig.vector`); slack_f / slack_b ticks
    of delay before silence counts; the human receiver's kernel (kind, ip, fp, wp, st, sw, si),
    then the robot receiver's.
    Outputs (the last N_OUTPUTS): human, robot (n, 9); goal_out, hand_out (n, 3); constraints int8
    (n,); slipping_out bool (n,); per direction (f: human → robot, b: robot → human) the packet
    kind of each slot int8, the update index the receiver holds int64, its state int8, whether a
    packet arrived bool; used_h / used_r (n, 9): the remote row each receiver used at t.
    """
    n = x_int.shape[0]
    # transport: per direction the sender's and the receiver's state, the headers of each slot
    sf = np.array([-1, -1, -1, 0])  # forward sender (human side)
    sb = np.array([-1, -1, -1, 0])  # backward sender (robot side)
    rf = np.array([-1, -1, 0, 0])  # forward receiver (robot side)
    rb = np.array([-1, -1, 0, 0])  # backward receiver (human side)
    upd_f = np.empty(n, dtype=np.int64)
    upd_b = np.empty(n, dtype=np.int64)
    ack_f = np.empty(n, dtype=np.int64)
    ack_b = np.empty(n, dtype=np.int64)
    # each side: its dynamics' state (operator: e, de, vel, last_v, last_p; remote: proxy, force,
    # last_f), the held remote row, its receiver's rings, the concealer's output, [newest real row(, slipping)]
    f_h = np.zeros(15)
    f_r = np.zeros(9)
    hold_h = np.zeros(9)
    hold_r = np.zeros(9)
    own_h = np.zeros((RING, 9))
    rem_h = np.zeros((RING, 9))
    own_r = np.zeros((RING, 9))
    rem_r = np.zeros((RING, 9))
    out_h = np.zeros(9)
    out_r = np.zeros(9)
    ib_h = np.zeros(1, dtype=np.int64)
    ib_r = np.array([0, 1], dtype=np.int64)  # slipping at the start
    k_reset(hk, h_ip, h_fp, h_wp, h_st, h_sw, h_si)
    k_reset(rk, r_ip, r_fp, r_wp, r_st, r_sw, r_si)
    for t in range(n):
        operator_tick(t, x_int, v_int, grip, operator, device, window, forward, dt, tp, slack_b, slack_f + 1,
                      hk, h_ip, h_fp, h_wp, h_st, h_sw, h_si, b_starts, b_packets, kind_b, upd_b, ack_b, robot,
                      f_h, sf, rb, hold_h, own_h, rem_h, out_h, ib_h,
                      human, hand_out, used_h, state_b, held_b, heard_b, kind_f, upd_f, ack_f)
        remote_tick(t, human[0], planes, boxes, contact, device, window, backward, dt, tp, slack_f, slack_b + 1,
                    rk, r_ip, r_fp, r_wp, r_st, r_sw, r_si, f_starts, f_packets, kind_f, upd_f, ack_f, human,
                    f_r, sb, rf, hold_r, own_r, rem_r, out_r, ib_r,
                    robot, goal_out, constraints, slipping_out, used_r, state_f, held_f, heard_f,
                    kind_b, upd_b, ack_b)
