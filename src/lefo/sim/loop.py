"""The 1 kHz closed teleoperation loop: operator → device → network → proxy → network → device.

One tick t (dt = 1 ms), in this order:

1. **Human side.** Backward packets that arrive at t are applied (:func:`lefo.network.transport.rx_packet`:
   a newer update replaces the held robot row; every header tells the newest update index and
   acknowledges forward updates). The hand is at intent + deviation e, stopped at the workspace
   walls; the device reports the quantised position and its 15 ms backward-difference velocity.
   The human receiver's robot row for t is the held row when it is current, else its concealer's
   (:func:`lefo.conceal.kernel.k_predict`; stale or superseded, :func:`~lefo.network.transport.rx_state`);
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
decision is made inside it, tick by tick. Nothing in the loop allocates.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..conceal.kernel import MAX_HORIZON, RING, k_link, k_observe, k_predict, k_reset
from ..network.deadband import deadband_step, weber_should_send
from ..network.transport import CURRENT, R_HEARD, S_ACKED, rx_packet, rx_state, tx_decide, tx_header
from .device import clamp_norm, quantise
from .proxy import proxy_step

__all__ = ["closed_loop", "N_OUTPUTS"]

#: The loop's output arrays are its last N_OUTPUTS arguments.
N_OUTPUTS = 16


@njit(cache=True, nogil=True)
def _receive_row(t, state, held, kind, ip, fp, wp, st, sw, si, own, rem, real, out):  # pragma: no cover
    """Store the receiver's remote row t (held when current, else concealed); return the newest
    real row."""
    tt = t % RING
    if state == CURRENT:
        for f in range(9):
            rem[tt, f] = held[f]
        k_observe(kind, ip, fp, wp, st, sw, si, own, rem, t, t - 1)
        return t
    if t - real < MAX_HORIZON:
        k_predict(kind, ip, fp, wp, st, sw, si, own, rem, real, t - 1, t, out)
        for f in range(9):
            rem[tt, f] = out[f]
    else:  # beyond the longest horizon: hold the previous concealment
        for f in range(9):
            rem[tt, f] = rem[(t - 1) % RING, f]
    return real


@njit(cache=True, nogil=True)
def _arrivals(t, starts, packets, kinds, upd, ack, rx, tx, rows, hold, heard):  # pragma: no cover
    """Apply the packets of one direction that arrive at t: a newer update's row becomes ``hold``."""
    for m in range(starts[t], starts[t + 1]):
        j = packets[m]
        heard[t] |= kinds[j] != 0
        if rx_packet(t, j, kinds, upd, ack, rx, tx):
            for f in range(9):
                hold[f] = rows[j, f]


@njit(cache=True, nogil=True)
def _remote_behind(rx, tx, upd_tx, lag_tx):  # pragma: no cover - compiled
    """1 when the remote receiver, as of the newest slot ``s`` heard from it, held an older update
    of this side's stream than the newest one sent by slot s − ``lag_tx`` (``lag_tx``: the largest
    delay of this side's direction, ticks), which it should have had by then; else 0."""
    s = rx[R_HEARD]
    q = s - lag_tx
    if s < 0 or q < 0:
        return 0
    return 1 if tx[S_ACKED] < upd_tx[q] else 0


@njit(cache=True, nogil=True)
def _receiver_tick(t, tp, slack, rx, hold, kind, ip, fp, wp, st, sw, si, own, rem, real, out,
                   state_out, held_out, used, tx, upd_tx, lag_tx):  # pragma: no cover - compiled
    """One receiver at t: its state (current, stale, superseded), the update it holds, its remote
    row for t (held or concealed) into ``used``; returns the newest real row. ``tx``/``upd_tx``/
    ``lag_tx``: the co-located sender, its header updates and its direction's largest delay, from
    which the concealer learns whether the remote side is behind on this side's stream (``k_link``)."""
    k_link(kind, ip, fp, wp, st, sw, si, _remote_behind(rx, tx, upd_tx, lag_tx), rx[R_HEARD])
    state_out[t] = rx_state(t, tp, slack, rx)
    held_out[t] = rx[0]
    real = _receive_row(t, state_out[t], hold, kind, ip, fp, wp, st, sw, si, own, rem, real, out)
    for f in range(9):
        used[t, f] = rem[t % RING, f]
    return real


@njit(cache=True, nogil=True)
def _header(t, kind, tp, tx, rx_other, kinds, upd, ack):  # pragma: no cover - compiled
    """The header of slot t: its packet kind, the sender's newest update, the acknowledgement."""
    kinds[t] = tx_header(t, kind, tp, tx, rx_other)
    upd[t] = tx[0]
    ack[t] = rx_other[0]


@njit(cache=True, nogil=True)
def _backward_trigger(t, robot, force, last_f, backward):  # pragma: no cover - compiled
    """The backward deadband: the force by the Weber rule (the first tick always)."""
    force[0], force[1], force[2] = robot[t, 6], robot[t, 7], robot[t, 8]
    if t == 0:
        for i in range(3):
            last_f[i] = force[i]
        return True
    return deadband_step(force, last_f, backward[0], backward[1])


@njit(cache=True, nogil=True)
def _device_row(t, back, x_int, v_int, e, de, half, res, window_s, human, hand_out):  # pragma: no cover
    """The hand at intent + deviation, stopped at the workspace walls; the device's quantised
    position and 15 ms backward-difference velocity (human row t, columns 0–5)."""
    for i in range(3):
        x = x_int[t, i] + e[i]
        if x > half or x < -half:  # the Falcon's mechanical stop
            x = half if x > half else -half
            e[i] = x - x_int[t, i]
            if (v_int[t, i] + de[i]) * x > 0.0:  # moving further out: stopped
                de[i] = -v_int[t, i]
        hand_out[t, i] = x
        human[t, i] = quantise(x, res, half)
    for i in range(3):
        human[t, 3 + i] = (human[t, i] - human[back, i]) / window_s  # Chai3D 15 ms velocity


@njit(cache=True, nogil=True)
def _arm_step(t, human, grip, operator, e, de, dt):  # pragma: no cover - compiled
    """Arm impedance about the intent, M ë + B ė + K e = F_displayed, over [t, t + 1)."""
    mass, b0, k0, k_gain, b_gain = operator[0], operator[1], operator[2], operator[3], operator[4]
    stiff = k0 * (1.0 + k_gain * grip[t])
    damp = b0 * (1.0 + b_gain * grip[t])
    for i in range(3):
        acc = (human[t, 6 + i] - damp * de[i] - stiff * e[i]) / mass
        de[i] += acc * dt
        e[i] += de[i] * dt


@njit(cache=True, nogil=True)
def _forward_trigger(t, human, vel, last_v, last_p, forward):  # pragma: no cover - compiled
    """The forward deadband: Weber on the velocity, or the position cap (the first tick always)."""
    for i in range(3):
        vel[i] = human[t, 3 + i]
    if t == 0:
        return True
    dp2 = 0.0
    for i in range(3):
        dp2 += (human[t, i] - last_p[i]) ** 2
    return weber_should_send(vel, last_v, forward[0], forward[1]) or dp2 > forward[2] * forward[2]


@njit(cache=True, nogil=True)
def _remote_row(t, back, nc, proxy, goal_out, contact, fmax, window_s, robot):  # pragma: no cover
    """F = k (proxy − goal) − b v_goal in contact, clamped; robot row t = proxy, its velocity, F."""
    k, visc = contact[0], contact[5]
    fx = k * (proxy[0] - goal_out[t, 0])
    fy = k * (proxy[1] - goal_out[t, 1])
    fz = k * (proxy[2] - goal_out[t, 2])
    if nc > 0 and visc > 0.0:  # viscosity inside the object: F = −b v
        fx -= visc * (goal_out[t, 0] - goal_out[back, 0]) / window_s
        fy -= visc * (goal_out[t, 1] - goal_out[back, 1]) / window_s
        fz -= visc * (goal_out[t, 2] - goal_out[back, 2]) / window_s
    fx, fy, fz = clamp_norm(fx, fy, fz, fmax)
    for i in range(3):
        robot[t, i] = proxy[i]
    for i in range(3):
        robot[t, 3 + i] = (robot[t, i] - robot[back, i]) / window_s
    robot[t, 6], robot[t, 7], robot[t, 8] = fx, fy, fz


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
    half, res, fmax = device[0], device[1], device[2]
    mus, mud, hyst, eps = contact[1], contact[2], contact[3], contact[4]
    window_s = window * dt
    e = np.zeros(3)  # hand deviation from intent (m)
    de = np.zeros(3)  # its rate (m/s)
    proxy = np.empty(3)
    vel = np.empty(3)
    last_v = np.empty(3)
    last_p = np.empty(3)
    force = np.empty(3)
    last_f = np.empty(3)
    # transport: per direction the sender's and the receiver's state, the headers of each slot
    sf = np.array([-1, -1, -1, 0])  # forward sender (human side)
    sb = np.array([-1, -1, -1, 0])  # backward sender (robot side)
    rf = np.array([-1, -1, 0, 0])  # forward receiver (robot side)
    rb = np.array([-1, -1, 0, 0])  # backward receiver (human side)
    upd_f = np.empty(n, dtype=np.int64)
    upd_b = np.empty(n, dtype=np.int64)
    ack_f = np.empty(n, dtype=np.int64)
    ack_b = np.empty(n, dtype=np.int64)
    # receivers: the held remote row, rings, the newest real row, the concealer's output
    hold_h = np.zeros(9)  # the robot row held by the human side (proxy starts at the device)
    hold_r = np.zeros(9)
    own_h = np.zeros((RING, 9))
    rem_h = np.zeros((RING, 9))
    own_r = np.zeros((RING, 9))
    rem_r = np.zeros((RING, 9))
    out_h = np.zeros(9)
    out_r = np.zeros(9)
    real_h = 0
    real_r = 0
    k_reset(hk, h_ip, h_fp, h_wp, h_st, h_sw, h_si)
    k_reset(rk, r_ip, r_fp, r_wp, r_st, r_sw, r_si)
    slipping = True
    for t in range(n):
        # ---- 1. human side: backward packets arrived by t
        _arrivals(t, b_starts, b_packets, kind_b, upd_b, ack_b, rb, sf, robot, hold_h, heard_b)
        back = t - window if t >= window else 0
        _device_row(t, back, x_int, v_int, e, de, half, res, window_s, human, hand_out)
        if t == 0:
            for i in range(3):
                hold_h[i] = human[0, i]
        real_h = _receiver_tick(t, tp, slack_b, rb, hold_h, hk, h_ip, h_fp, h_wp, h_st, h_sw, h_si,
                                own_h, rem_h, real_h, out_h, state_b, held_b, used_h, sf, upd_f, slack_f + 1)
        # the driver's clamp; the remote already saturated what it sent, so this only acts
        # beyond round-off (a looser limit keeps the held force bit-identical to the sent one)
        fx, fy, fz = clamp_norm(used_h[t, 6], used_h[t, 7], used_h[t, 8], fmax * (1.0 + 1e-9))
        human[t, 6], human[t, 7], human[t, 8] = fx, fy, fz
        for f in range(9):
            own_h[t % RING, f] = human[t, f]
        _arm_step(t, human, grip, operator, e, de, dt)
        # ---- 2. forward sender: Weber on velocity, or the position cap; the transport's extras
        trigger = _forward_trigger(t, human, vel, last_v, last_p, forward)
        kind = tx_decide(t, trigger, tp, sf)
        if kind != 0:
            for i in range(3):
                last_v[i] = vel[i]
                last_p[i] = human[t, i]
        _header(t, kind, tp, sf, rb, kind_f, upd_f, ack_f)
        # ---- 3. robot side: forward packets arrived by t; the goal is the received position
        if t == 0:
            for f in range(9):
                hold_r[f] = human[0, f]
            for i in range(3):
                proxy[i] = human[0, i]
        _arrivals(t, f_starts, f_packets, kind_f, upd_f, ack_f, rf, sb, human, hold_r, heard_f)
        real_r = _receiver_tick(t, tp, slack_f, rf, hold_r, rk, r_ip, r_fp, r_wp, r_st, r_sw, r_si,
                                own_r, rem_r, real_r, out_r, state_f, held_f, used_r, sb, upd_b, slack_b + 1)
        for i in range(3):
            goal_out[t, i] = used_r[t, i]
        nc, slipping = proxy_step(proxy, goal_out[t], planes, boxes, mus, mud, hyst, eps, slipping)
        _remote_row(t, back, nc, proxy, goal_out, contact, fmax, window_s, robot)
        for f in range(9):
            own_r[t % RING, f] = robot[t, f]
        constraints[t] = nc
        slipping_out[t] = slipping
        # ---- 4. backward sender: the force by the Weber rule; the transport's extras
        trigger = _backward_trigger(t, robot, force, last_f, backward)
        kind = tx_decide(t, trigger, tp, sb)
        if kind != 0:
            for i in range(3):
                last_f[i] = force[i]
        _header(t, kind, tp, sb, rf, kind_b, upd_b, ack_b)
