"""The closed loop's two halves, one tick at a time: the operator side and the remote side.

:func:`lefo.sim.loop.closed_loop` runs both halves of each tick in one process. A live session
(:mod:`lefo.realtime.endpoint`, ``lefo teleop --closed-loop``) runs them in two processes that
exchange the packets over UDP: :func:`operator_tick` (the operator's intent, arm impedance,
device quantisation and velocity filter, the human receiver, the forward sender) and
:func:`remote_tick` (the robot receiver, the finger proxy and contact force, the backward sender).
The simulator's loop is these two functions called in turn each tick, so with the same arrivals a
live session computes the simulator's rows bit for bit (a test runs both halves tick by tick
against :func:`~lefo.sim.run` and checks it). The steps of a tick are described in
:mod:`lefo.sim.loop`; their compiled parts (arrivals, the receiver, the device, the arm, the
deadband triggers, the remote row, the headers) are here.

State lives in small arrays the caller owns (:func:`operator_state`, :func:`remote_state`); the
packets arrive through an arrival table (``starts``, ``packets``) and the receiver's copies of
the sender's header arrays and rows, indexed by slot, which the caller fills as datagrams come
in. Nothing here allocates.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..conceal.kernel import MAX_HORIZON, RING, fill_run, k_link, k_observe, k_predict, k_sent, k_suspect
from ..network.deadband import deadband_step, weber_should_send
from ..network.transport import CURRENT, R_HEARD, S_ACKED, rx_packet, rx_state, tx_decide, tx_header
from .device import clamp_norm, quantise
from .proxy import proxy_step

__all__ = ["operator_state", "remote_state", "operator_tick", "remote_tick"]


@njit(cache=True, nogil=True)
def _receive_row(t, state, held, kind, ip, fp, wp, st, sw, si, own, rem, real, out):  # pragma: no cover
    """Store the receiver's remote row t (held when current, else concealed); return the newest
    real row."""
    tt = t % RING
    if state == CURRENT:
        for f in range(9):
            rem[tt, f] = held[f]
        if real < t - 1:  # a run ended: later windows read it filled in
            fill_run(rem, real, t)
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
    k_link(kind, ip, fp, wp, st, sw, si, _remote_behind(rx, tx, upd_tx, lag_tx), rx[R_HEARD], tx[S_ACKED])
    state_out[t] = rx_state(t, tp, slack, rx)
    held_out[t] = rx[0]
    real = _receive_row(t, state_out[t], hold, kind, ip, fp, wp, st, sw, si, own, rem, real, out)
    # a real row, but the concealer suspects an update sent and not arrived yet: shown concealed
    # (the ring keeps the real row)
    if state_out[t] == CURRENT and k_suspect(kind, ip, fp, wp, st, sw, si, own, rem, t, out):
        for f in range(9):
            used[t, f] = out[f]
        return real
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



def operator_state() -> dict[str, np.ndarray]:
    """Fresh state of the operator side, as :func:`lefo.sim.loop.closed_loop` initialises it.

    ``f``: e, de, vel, last_v, last_p (3 each, in this order, (15,)); ``sf``: the forward
    sender; ``rb``: the backward receiver; ``hold``: the robot row held; ``own``/``rem``: the
    receiver's rings; ``out``: its concealment; ``ib``: [newest real row]."""
    return {"f": np.zeros(15), "sf": np.array([-1, -1, -1, 0]), "rb": np.array([-1, -1, 0, 0]),
            "hold": np.zeros(9), "own": np.zeros((RING, 9)), "rem": np.zeros((RING, 9)), "out": np.zeros(9),
            "ib": np.zeros(1, dtype=np.int64)}


def remote_state() -> dict[str, np.ndarray]:
    """Fresh state of the remote side: ``f`` = proxy, force, last_f (3 each, (9,)); ``sb``: the
    backward sender; ``rf``: the forward receiver; ``hold``, rings, ``out``; ``ib``: [newest real
    row, slipping (1/0)]."""
    return {"f": np.zeros(9), "sb": np.array([-1, -1, -1, 0]), "rf": np.array([-1, -1, 0, 0]),
            "hold": np.zeros(9), "own": np.zeros((RING, 9)), "rem": np.zeros((RING, 9)), "out": np.zeros(9),
            "ib": np.array([0, 1], dtype=np.int64)}


@njit(cache=True, nogil=True)
def operator_tick(t, x_int, v_int, grip, operator, device, window, forward, dt, tp, slack_b, lag_f,
                  hk, h_ip, h_fp, h_wp, h_st, h_sw, h_si,
                  b_starts, b_packets, kind_b, upd_b, ack_b, robot_rx,
                  f, sf, rb, hold_h, own_h, rem_h, out_h, ib,
                  human, hand_out, used_h, state_b, held_b, heard_b, kind_f, upd_f, ack_f):  # pragma: no cover
    """Tick t of the operator side (steps 1 and 2 of :func:`lefo.sim.loop.closed_loop`).

    ``robot_rx`` / ``kind_b`` / ``upd_b`` / ``ack_b``: the backward slots as received (row, kind,
    update index, acknowledgement); ``b_starts``/``b_packets``: the slots that arrived at each tick.
    ``lag_f``: the forward direction's largest delay (ticks), for the concealer's ``k_link``.
    Writes human row t, the receiver's state and used row at t, and forward slot t's header."""
    half, res, fmax = device[0], device[1], device[2]
    window_s = window * dt
    e, de, vel, last_v, last_p = f[0:3], f[3:6], f[6:9], f[9:12], f[12:15]
    _arrivals(t, b_starts, b_packets, kind_b, upd_b, ack_b, rb, sf, robot_rx, hold_h, heard_b)
    back = t - window if t >= window else 0
    _device_row(t, back, x_int, v_int, e, de, half, res, window_s, human, hand_out)
    if t == 0:
        for i in range(3):
            hold_h[i] = human[0, i]
    ib[0] = _receiver_tick(t, tp, slack_b, rb, hold_h, hk, h_ip, h_fp, h_wp, h_st, h_sw, h_si,
                           own_h, rem_h, ib[0], out_h, state_b, held_b, used_h, sf, upd_f, lag_f)
    fx, fy, fz = clamp_norm(used_h[t, 6], used_h[t, 7], used_h[t, 8], fmax * (1.0 + 1e-9))
    human[t, 6], human[t, 7], human[t, 8] = fx, fy, fz
    for k in range(9):
        own_h[t % RING, k] = human[t, k]
    _arm_step(t, human, grip, operator, e, de, dt)
    trigger = _forward_trigger(t, human, vel, last_v, last_p, forward)
    kind = tx_decide(t, trigger, tp, sf)
    if kind != 0:  # a data packet (an update or a re-send) carries row t
        for i in range(3):
            last_v[i] = vel[i]
            last_p[i] = human[t, i]
        k_sent(hk, h_ip, h_fp, h_wp, h_st, h_sw, h_si, t)  # the operator's concealer knows what it sent
    _header(t, kind, tp, sf, rb, kind_f, upd_f, ack_f)


@njit(cache=True, nogil=True)
def remote_tick(t, init, planes, boxes, contact, device, window, backward, dt, tp, slack_f, lag_b,
                rk, r_ip, r_fp, r_wp, r_st, r_sw, r_si,
                f_starts, f_packets, kind_f, upd_f, ack_f, human_rx,
                f, sb, rf, hold_r, own_r, rem_r, out_r, ib,
                robot, goal_out, constraints, slipping_out, used_r, state_f, held_f, heard_f,
                kind_b, upd_b, ack_b):  # pragma: no cover - compiled
    """Tick t of the remote side (steps 3 and 4 of :func:`lefo.sim.loop.closed_loop`).

    ``init``: the human row 0 the remote starts from (the device's first position; the goal and
    the proxy start there); ``lag_b``: the backward direction's largest delay (ticks). Writes robot row t, the goal, the proxy's constraints and slip state,
    the receiver's state and used row, and backward slot t's header."""
    fmax = device[2]
    mus, mud, hyst, eps = contact[1], contact[2], contact[3], contact[4]
    window_s = window * dt
    proxy, force, last_f = f[0:3], f[3:6], f[6:9]
    if t == 0:
        for k in range(9):
            hold_r[k] = init[k]
        for i in range(3):
            proxy[i] = init[i]
    _arrivals(t, f_starts, f_packets, kind_f, upd_f, ack_f, rf, sb, human_rx, hold_r, heard_f)
    ib[0] = _receiver_tick(t, tp, slack_f, rf, hold_r, rk, r_ip, r_fp, r_wp, r_st, r_sw, r_si,
                           own_r, rem_r, ib[0], out_r, state_f, held_f, used_r, sb, upd_b, lag_b)
    for i in range(3):
        goal_out[t, i] = used_r[t, i]
    back = t - window if t >= window else 0
    nc, slipping = proxy_step(proxy, goal_out[t], planes, boxes, mus, mud, hyst, eps, ib[1] != 0)
    ib[1] = 1 if slipping else 0
    _remote_row(t, back, nc, proxy, goal_out, contact, fmax, window_s, robot)
    for k in range(9):
        own_r[t % RING, k] = robot[t, k]
    constraints[t] = nc
    slipping_out[t] = slipping
    trigger = _backward_trigger(t, robot, force, last_f, backward)
    kind = tx_decide(t, trigger, tp, sb)
    if kind != 0:  # a data packet (an update or a re-send) carries row t
        for i in range(3):
            last_f[i] = force[i]
        k_sent(rk, r_ip, r_fp, r_wp, r_st, r_sw, r_si, t)  # the robot's concealer knows what it sent
    _header(t, kind, tp, sb, rf, kind_b, upd_b, ack_b)
