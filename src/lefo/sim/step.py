"""The closed loop's two halves, one tick at a time: the operator side and the remote side.

:func:`lefo.sim.loop.closed_loop` runs both sides of a tick in one process. A live session
(:mod:`lefo.realtime.endpoint`, ``lefo teleop --closed-loop``) runs them in two processes that
exchange the packets over UDP: :func:`operator_tick` (the operator's intent, arm impedance,
device quantisation and velocity filter, the human receiver, the forward sender) and
:func:`remote_tick` (the robot receiver, the finger proxy and contact force, the backward sender).
Each is the simulator's own compiled steps (:mod:`lefo.sim.loop`) in the simulator's order, so with
the same arrivals a live session computes the simulator's rows bit for bit (a test runs both
halves tick by tick against :func:`~lefo.sim.run` and checks it).

State lives in small arrays the caller owns (:func:`operator_state`, :func:`remote_state`); the
packets arrive through an arrival table (``starts``, ``packets``) and the receiver's copies of
the sender's header arrays and rows, indexed by slot, which the caller fills as datagrams come
in. Nothing here allocates.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..conceal.kernel import RING
from ..network.transport import tx_decide
from .device import clamp_norm
from .loop import (_arm_step, _arrivals, _backward_trigger, _device_row, _forward_trigger, _header,
                   _receiver_tick, _remote_row)
from .proxy import proxy_step

__all__ = ["operator_state", "remote_state", "operator_tick", "remote_tick"]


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
    if kind != 0:
        for i in range(3):
            last_v[i] = vel[i]
            last_p[i] = human[t, i]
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
    if kind != 0:
        for i in range(3):
            last_f[i] = force[i]
    _header(t, kind, tp, sb, rf, kind_b, upd_b, ack_b)
