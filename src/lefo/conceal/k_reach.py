"""Compiled form of the robot-side operator-motion predictor (kind ``REACH``).

Human voluntary motion is a chain of minimum-jerk segments (Flash & Hogan 1985):
x(t) = x0 + A · s(τ), s(τ) = 10τ³ − 15τ⁴ + 6τ⁵, τ = (t − t0) / D clipped to [0, 1]. At the
newest real human row j the robot side fits one segment to the last ``L`` received rows
(every ``stride``-th): for each candidate duration D and phase φ = τ(j) on a grid, (x0, A)
per axis is the linear least-squares fit to the positions and, weighted by ``w_vel``, to
the reported velocities (the device's backward difference over ``vwin`` rows, so
v(t) = A (s(τ(t)) − s(τ(t − vwin))) / (vwin · dt)); the candidate with the smallest residual
wins if it beats "no motion". The fit runs once per loss run (cached in ``st`` by j).

The concealment of row r: x̂ = x(j) + m_x(r) − m_x(j) (the model's change since j, anchored
at the last real sample) and the velocity the device would report, (x̂(r) − x(r − vwin)) /
(vwin · dt), with x(r − vwin) as the receiver has it (real, or its concealment), blended per horizon and feature with the
direct ridge predictor (:mod:`lefo.conceal.k_direct`) by weights fitted on validation; the
force is the direct predictor's. Positions are fitted relative to x(j) (no round-off).

``ip`` = [L, stride, vwin, n_D, n_phi, H, ip_direct offset, fp_direct offset] + the direct ip;
``fp`` = [envelope (ENVELOPE) | dt, w_vel | D grid (n_D) s | φ grid (n_phi) | βm (H·9) | βd (H·9) |
the direct fp]; ``st`` = [j_fit, D, φ, A (3), moving, spare | model (6) | direct scratch].
"""

from __future__ import annotations

import numba as nb

from .k_direct import direct_predict, direct_reset, direct_sent
from .kernel import ENVELOPE

__all__ = ["ST_SIZE", "IP_HEAD", "reach_reset", "reach_sent", "reach_fit", "reach_model", "reach_predict"]

IP_HEAD = 8
ST_SIZE = 8
#: The largest segment amplitude per axis a fit may have (m): the Falcon's whole travel; beyond
#: it the fit is extrapolating a curvature it cannot see, and the model says "at rest".
A_MAX = 0.08
#: The share of the "at rest" residual a segment must explain to be believed.
REST_SHARE = 0.5
_JF, _D, _PHI, _A, _MOV = 0, 1, 2, 3, 6


#: Start of this kind's own parameters in ``fp`` (after the guard).
_E = ENVELOPE

@nb.njit(cache=True, nogil=True, inline="always")
def _s(tau):  # pragma: no cover - compiled
    if tau <= 0.0:
        return 0.0
    if tau >= 1.0:
        return 1.0
    t3 = tau * tau * tau
    return t3 * (10.0 + tau * (-15.0 + 6.0 * tau))


@nb.njit(cache=True, nogil=True)
def reach_reset(ip, st):  # pragma: no cover - compiled
    """A new stream: no fit cached; the direct block's state (its sent log) reset."""
    for i in range(ST_SIZE):
        st[i] = 0.0
    st[_JF] = -1.0
    direct_reset(ip[ip[6]:], st[ST_SIZE + 9:])


@nb.njit(cache=True, nogil=True)
def reach_sent(ip, st, t):  # pragma: no cover - compiled
    """The co-located backward sender sent own row t (the direct block's sent log)."""
    direct_sent(ip[ip[6]:], st[ST_SIZE + 9:], t)


@nb.njit(cache=True, nogil=True)
def _try(ip, fp, st, rem, j, dur, phi, yy, best):  # pragma: no cover - compiled
    """Residual of the segment (dur s, phase phi) fitted at j; stored in st when below best."""
    ring = rem.shape[0]
    L, stride, vwin = ip[0], ip[1], ip[2]
    dt, wv2 = fp[_E + 0], fp[_E + 1] * fp[_E + 1]
    jj = j % ring
    s11 = s12 = s22 = 0.0
    p1_0 = p1_1 = p1_2 = 0.0
    p2_0 = p2_1 = p2_2 = 0.0
    for u in range(0, L, stride):
        t = (j - u) % ring
        sv = _s(phi - u * dt / dur)
        g = (sv - _s(phi - (u + vwin) * dt / dur)) / (vwin * dt)
        x0, x1, x2 = rem[t, 0] - rem[jj, 0], rem[t, 1] - rem[jj, 1], rem[t, 2] - rem[jj, 2]
        s11 += 1.0
        s12 += sv
        s22 += sv * sv + wv2 * g * g
        p1_0 += x0
        p1_1 += x1
        p1_2 += x2
        p2_0 += sv * x0 + wv2 * g * rem[t, 3]
        p2_1 += sv * x1 + wv2 * g * rem[t, 4]
        p2_2 += sv * x2 + wv2 * g * rem[t, 5]
    det = s11 * s22 - s12 * s12
    if det <= 1e-9 * s11 * s22:
        return best
    # per axis θ = (x0, A) = S⁻¹ b with S = [[s11, s12], [s12, s22]]; RSS = yᵀy − θᵀb
    a0 = (s11 * p2_0 - s12 * p1_0) / det
    a1 = (s11 * p2_1 - s12 * p1_1) / det
    a2 = (s11 * p2_2 - s12 * p1_2) / det
    gain = ((s22 * p1_0 - s12 * p2_0) * p1_0 + (s22 * p1_1 - s12 * p2_1) * p1_1
            + (s22 * p1_2 - s12 * p2_2) * p1_2) / det + a0 * p2_0 + a1 * p2_1 + a2 * p2_2
    rss = yy - gain
    if rss < best and abs(a0) <= A_MAX and abs(a1) <= A_MAX and abs(a2) <= A_MAX:
        st[_D], st[_PHI] = dur, phi
        st[_A], st[_A + 1], st[_A + 2] = a0, a1, a2
        st[_MOV] = 1.0
        return rss
    return best


@nb.njit(cache=True, nogil=True)
def reach_fit(ip, fp, st, rem, j):  # pragma: no cover - compiled
    """Fit the segment at real row j (rem rows ≤ j) into st: the grid, then a finer grid
    (a quarter of the spacing, ±2 steps) around its best point."""
    ring = rem.shape[0]
    L, stride, vwin, n_d, n_phi = ip[0], ip[1], ip[2], ip[3], ip[4]
    wv2 = fp[_E + 1] * fp[_E + 1]
    jj = j % ring
    st[_JF] = j
    st[_MOV] = 0.0
    if j < L + vwin:
        return
    # "no motion": residual of the mean position and zero velocity
    m0 = m1 = m2 = 0.0
    cnt = 0.0
    yy = 0.0
    for u in range(0, L, stride):
        t = (j - u) % ring
        m0 += rem[t, 0] - rem[jj, 0]
        m1 += rem[t, 1] - rem[jj, 1]
        m2 += rem[t, 2] - rem[jj, 2]
        cnt += 1.0
        for i in range(3):
            yy += (rem[t, i] - rem[jj, i]) ** 2 + wv2 * rem[t, 3 + i] ** 2
    # a segment must explain at least REST_SHARE of what "at rest" leaves (else it fits noise)
    best = (1.0 - REST_SHARE) * (yy - (m0 * m0 + m1 * m1 + m2 * m2) / cnt)
    base_d = _E + 2
    base_p = base_d + n_d
    for a in range(n_d):
        for b in range(n_phi):
            best = _try(ip, fp, st, rem, j, fp[base_d + a], fp[base_p + b], yy, best)
    if st[_MOV] == 0.0:
        return
    # refine: durations on a log grid (ratio of neighbours), phases linear
    ratio = (fp[base_d + n_d - 1] / fp[base_d]) ** (1.0 / max(n_d - 1, 1) / 4.0)
    step = (fp[base_p + n_phi - 1] - fp[base_p]) / max(n_phi - 1, 1) / 4.0
    d0, p0 = st[_D], st[_PHI]
    for a in range(-2, 3):
        for b in range(-2, 3):
            phi = p0 + b * step
            if (a != 0 or b != 0) and 0.0 < phi <= 1.0:
                best = _try(ip, fp, st, rem, j, d0 * ratio ** a, phi, yy, best)


@nb.njit(cache=True, nogil=True)
def reach_model(ip, fp, st, h, out):  # pragma: no cover - compiled
    """The fitted model's change of position h rows after j into out[0:3] (0 when at rest)."""
    for f in range(3):
        out[f] = 0.0
    if st[_MOV] == 0.0:
        return
    dur, phi = st[_D], st[_PHI]
    if h > ip[5]:
        h = ip[5]  # beyond H: the H-th row's prediction (as the direct predictor does)
    ds = _s(phi + h * fp[_E + 0] / dur) - _s(phi)
    for i in range(3):
        out[i] = st[_A + i] * ds


@nb.njit(cache=True, nogil=True)
def reach_velocity(ip, fp, rem, j, r, pos_r, pos_back, out):  # pragma: no cover - compiled
    """The device's reported velocity at row r, (x(r) − x(r − vwin)) / (vwin dt), minus v(j),
    into out[3:6]; pos_r is the predicted position at r, pos_back the one at r − vwin
    (used when r − vwin > j; else the real row)."""
    vwin, dt = ip[2], fp[_E + 0]
    jj = j % rem.shape[0]
    back = r - vwin
    bb = back % rem.shape[0]
    for i in range(3):
        xb = rem[bb, i] if back <= j else pos_back[i]
        out[3 + i] = (pos_r[i] - xb) / (vwin * dt) - rem[jj, 3 + i]


@nb.njit(cache=True, nogil=True)
def reach_predict(ip, fp, st, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """Concealment of human row r into out (9,)."""
    ipd, fpd = ip[6], ip[7]
    H = ip[5]
    direct_predict(ip[ipd:], fp[fpd:], own, rem, j, o, r, st[ST_SIZE + 9:], out)
    if st[_JF] != j:
        reach_fit(ip, fp, st, rem, j)
    if st[_MOV] == 0.0:
        return
    m = st[ST_SIZE:ST_SIZE + 6]
    reach_model(ip, fp, st, r - j, m)
    jj, ring = j % rem.shape[0], rem.shape[0]
    for i in range(3):
        m[i] += rem[jj, i]  # the predicted position at r
    reach_velocity(ip, fp, rem, j, r, m, rem[(r - ip[2]) % ring, 0:3], m)  # back rows: as the receiver has them
    for i in range(3):
        m[i] -= rem[jj, i]
    h = r - j
    if h > H:
        h = H
    h -= 1
    base_m = _E + 2 + ip[3] + ip[4]
    bm, bd = base_m + h * 9, base_m + H * 9 + h * 9
    for f in range(6):
        hold = rem[jj, f]
        out[f] = hold + fp[bm + f] * m[f] + fp[bd + f] * (out[f] - hold)


@nb.njit(cache=True, nogil=True)
def reach_sweep(ip, fp, st, rem, first, H, pred):  # pragma: no cover - compiled
    """Fitting helper: at each anchor j = first + m of full arrays rem (n, 9), the model's
    changes of position and reported velocity for h = 1 … H into pred[m] (H, 6) (positions
    in rows after j are the model's own, as a receiver's ring would hold them)."""
    m6 = st[ST_SIZE:ST_SIZE + 6]
    back = st[ST_SIZE + 6:ST_SIZE + 9]
    vwin = ip[2]
    for m in range(pred.shape[0]):
        j = first + m
        reach_fit(ip, fp, st, rem, j)
        for h in range(1, H + 1):
            reach_model(ip, fp, st, h, m6)
            for i in range(3):
                m6[i] += rem[j, i]
                back[i] = rem[j, i] + (pred[m, h - 1 - vwin, i] if h > vwin else 0.0)
            reach_velocity(ip, fp, rem, j, j + h, m6, back, m6)
            for i in range(3):
                m6[i] -= rem[j, i]
            for f in range(6):
                pred[m, h - 1, f] = m6[f]
