"""The 1 kHz closed teleoperation loop: operator → device → network → proxy → network → device.

One tick t (dt = 1 ms), in this order:

1. **Human side.** Backward packets that arrive at t are applied (newest send index wins);
   the hand is at intent + deviation e, stopped at the workspace walls; the device reports
   the quantised position, its 15 ms backward-difference velocity, and the held force
   (clamped to 8 N), which is the human row t. The arm then integrates
   M ë + B ė + K e = F_displayed over [t, t + 1) (semi-implicit Euler).
2. **Forward deadband.** Position+velocity are sent when the velocity leaves its Weber
   sphere or the position moved more than the cap (first tick always sent).
3. **Robot side.** Forward packets that arrive at t are applied; the received position is the
   proxy's goal; one finger-proxy step; F = k (proxy − goal) − b v_goal in contact, clamped
   to 8 N; the robot row t is proxy position, its 15 ms velocity and F.
4. **Backward deadband.** F is sent by the Weber rule (first tick always sent).

Initial state: the robot's goal and proxy start at the device's first position (what
:func:`lefo.network.channel.receive_zoh` assumes before the first arrival), so the first
robot force is exactly 0 and the hand's held force starts at that 0. The channel schedules
do not depend on the signals and are drawn before the loop; the deadband decisions are made
inside it, tick by tick. Nothing in the loop allocates.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from ..network.deadband import deadband_step, weber_should_send
from .device import clamp_norm, quantise
from .proxy import proxy_step

__all__ = ["closed_loop"]


@njit(cache=True, nogil=True)
def closed_loop(x_int, v_int, grip, operator, device, window, planes, boxes, contact,
                forward, f_starts, f_packets, backward, b_starts, b_packets, dt,
                human, robot, goal_out, hand_out, constraints, slipping_out,
                sent_f, sent_b):  # pragma: no cover - compiled
    """Run the loop over n = len(x_int) ticks, filling the output arrays in place.

    Inputs: intent position/velocity (n, 3) m, m/s; grip (n,); operator = (M kg, B N·s/m,
    K N/m, K grip gain, B grip gain); device = (half width m, resolution m, max force N); window = velocity
    window in ticks; planes (P, 4), boxes (B, 6); contact = (k N/m, μs, μd, hysteresis, ε m,
    b N·s/m); forward = (velocity k, velocity floor m/s, position cap m); backward =
    (force k, force floor N); arrival tables (starts, packets) per direction; dt s.
    Outputs: human, robot (n, 9); goal_out, hand_out (n, 3); constraints int8 (n,);
    slipping_out, sent_f, sent_b bool (n,).
    """
    n = x_int.shape[0]
    mass, b0, k0, k_gain, b_gain = operator[0], operator[1], operator[2], operator[3], operator[4]
    half, res, fmax = device[0], device[1], device[2]
    k, mus, mud, hyst, eps, visc = contact[0], contact[1], contact[2], contact[3], contact[4], contact[5]
    kv, floor_v, cap = forward[0], forward[1], forward[2]
    kf, floor_f = backward[0], backward[1]
    window_s = window * dt
    e = np.zeros(3)  # hand deviation from intent (m)
    de = np.zeros(3)  # its rate (m/s)
    held_f = np.zeros(3)  # force held at the hand (N)
    goal = np.empty(3)
    proxy = np.empty(3)
    vel = np.empty(3)
    last_v = np.empty(3)
    last_p = np.empty(3)
    force = np.empty(3)
    last_f = np.empty(3)
    applied_b = -1
    applied_f = -1
    slipping = True
    for t in range(n):
        # ---- 1. human side: newest force packet arrived by t (zero-order hold)
        for m in range(b_starts[t], b_starts[t + 1]):
            j = b_packets[m]
            if sent_b[j] and j > applied_b:
                applied_b = j
                for i in range(3):
                    held_f[i] = robot[j, 6 + i]
        back = t - window if t >= window else 0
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
        # the driver's clamp; the remote already saturated what it sent, so this only acts
        # beyond round-off (a looser limit keeps the held force bit-identical to the sent one)
        fx, fy, fz = clamp_norm(held_f[0], held_f[1], held_f[2], fmax * (1.0 + 1e-9))
        human[t, 6], human[t, 7], human[t, 8] = fx, fy, fz
        # arm impedance about the intent: M ë + B ė + K e = F_displayed
        stiff = k0 * (1.0 + k_gain * grip[t])
        damp = b0 * (1.0 + b_gain * grip[t])
        for i in range(3):
            acc = (human[t, 6 + i] - damp * de[i] - stiff * e[i]) / mass
            de[i] += acc * dt
            e[i] += de[i] * dt
        # ---- 2. forward deadband: Weber on velocity, or the position cap
        for i in range(3):
            vel[i] = human[t, 3 + i]
        if t == 0:
            send = True
        else:
            dp2 = 0.0
            for i in range(3):
                dp2 += (human[t, i] - last_p[i]) ** 2
            send = weber_should_send(vel, last_v, kv, floor_v) or dp2 > cap * cap
        if send:
            for i in range(3):
                last_v[i] = vel[i]
                last_p[i] = human[t, i]
        sent_f[t] = send
        # ---- 3. robot side: newest position packet arrived by t is the proxy's goal
        if t == 0:
            for i in range(3):
                goal[i] = human[0, i]
                proxy[i] = human[0, i]
        for m in range(f_starts[t], f_starts[t + 1]):
            j = f_packets[m]
            if sent_f[j] and j > applied_f:
                applied_f = j
                for i in range(3):
                    goal[i] = human[j, i]
        nc, slipping = proxy_step(proxy, goal, planes, boxes, mus, mud, hyst, eps, slipping)
        for i in range(3):
            goal_out[t, i] = goal[i]
        fx = k * (proxy[0] - goal[0])
        fy = k * (proxy[1] - goal[1])
        fz = k * (proxy[2] - goal[2])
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
        constraints[t] = nc
        slipping_out[t] = slipping
        # ---- 4. backward deadband on the force
        force[0], force[1], force[2] = fx, fy, fz
        if t == 0:
            for i in range(3):
                last_f[i] = force[i]
            sent_b[t] = True
        else:
            sent_b[t] = deadband_step(force, last_f, kf, floor_f)
