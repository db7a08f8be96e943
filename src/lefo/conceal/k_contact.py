"""Compiled form of the operator-side environment model (kind ``CONTACT``, human side only).

Model-mediated teleoperation in miniature (Mitra & Niemeyer 2008; Xu et al. 2014): the human
side estimates, online from the robot rows it receives, one contact surface and its material,
and during a loss renders the robot's response to its own (known) motion.

Estimated in :func:`contact_observe` at every received robot row j, with g = own position at
j − lag (the robot's goal is the hand position one link delay ago):

- the surface, by recursive least squares with forgetting λ on the contact points (the
  proxy positions p while |F| > f_on): p_a = c0 + c1·p_b + c2·p_c, a the axis along which the
  force is largest, s its sign (the outward side); a change of a or s starts a new surface;
- the material, by RLS on the normal force: F·n = k·δ + b·δ̇, δ = n·(p − g) the goal's
  penetration (m), δ̇ = −n·v_g its rate (m/s) (Kelvin–Voigt: stiffness k N/m, damping b N·s/m);
- the friction coefficient μ, tracked from |F_t| / |F_n| while the proxy slides;
- a confidence: the running mean square of the model's a-priori force error over that of the
  force itself (rate ``ema``), and the number of contact samples seen.

Rendering in :func:`contact_predict` (row r, hand goal g = own[min(r − lag, o)]): above the
surface the proxy is at g and the force 0; below it the proxy sits on the surface at the
depth-projection of g plus the tangential offset of the last real proxy, limited to the
friction cone |τ| ≤ μ·depth (stick, else slide on the cone's edge); F = k (p − g) + b δ̇ n,
clamped to f_max. Position and force are blended with the direct predictor's
(:mod:`lefo.conceal.k_direct`) per horizon and feature by weights fitted on validation; when
the model is not confident the direct predictor alone conceals.

``ip`` = [lag, H, ip_direct offset, fp_direct offset, n_min] then the direct block's ip;
``fp`` = [envelope (ENVELOPE) | λ, f_on, ema, conf_max, f_max, μ0, p0_k, p0_plane, v_slip | βc (H·9) |
βd (H·9) | the direct block's fp]; ``st`` = [state (ST_SIZE) | direct scratch].
"""

from __future__ import annotations

import math

import numba as nb

from .k_direct import direct_predict
from .kernel import ENVELOPE

__all__ = ["ST_SIZE", "FP_HEAD", "IP_HEAD", "contact_reset", "contact_observe", "contact_predict",
           "contact_render", "contact_confident"]

IP_HEAD = 5
#: Start of this kind's own parameters in ``fp`` (after the guard).
_E = ENVELOPE
FP_HEAD = ENVELOPE + 9
# state layout
_K, _PK = 0, 2            # θ = (k, b), P (2×2)
_C, _PC = 6, 9            # θ = (c0, c1, c2), P (3×3)
_AX, _SG = 18, 19         # axis a, sign s (−1: none yet)
_MU, _RES, _F2, _NC = 20, 21, 22, 23
ST_SIZE = 24


@nb.njit(cache=True, nogil=True)
def contact_reset(fp, st):  # pragma: no cover - compiled
    for i in range(ST_SIZE):
        st[i] = 0.0
    p0k = fp[_E + 6]
    st[_PK], st[_PK + 3] = p0k, p0k
    st[_AX], st[_SG] = -1.0, 0.0
    st[_MU] = fp[_E + 5]


@nb.njit(cache=True, nogil=True)
def _new_surface(fp, st, a, s, p):  # pragma: no cover - compiled
    st[_AX], st[_SG] = a, s
    st[_C], st[_C + 1], st[_C + 2] = p[a], 0.0, 0.0
    for i in range(9):
        st[_PC + i] = 0.0
    st[_PC] = 1e-6  # the offset is known to about a mm from the first point
    st[_PC + 4], st[_PC + 8] = fp[_E + 7], fp[_E + 7]


@nb.njit(cache=True, nogil=True)
def _normal(st, n):  # pragma: no cover - compiled
    """Unit outward normal n (3,) of the current surface; returns its 1/norm factor."""
    a = int(st[_AX])
    b, c = (a + 1) % 3, (a + 2) % 3
    s = st[_SG]
    inv = 1.0 / math.sqrt(1.0 + st[_C + 1] ** 2 + st[_C + 2] ** 2)
    n[a], n[b], n[c] = s * inv, -s * st[_C + 1] * inv, -s * st[_C + 2] * inv
    return inv


@nb.njit(cache=True, nogil=True)
def contact_render(fp, st, p_ref, gx, gy, gz, vx, vy, vz, out):  # pragma: no cover - compiled
    """Proxy position into out[0:3] and force into out[6:9] for hand goal g, velocity v."""
    out[0], out[1], out[2] = gx, gy, gz
    out[6], out[7], out[8] = 0.0, 0.0, 0.0
    if st[_SG] == 0.0:
        return
    a = int(st[_AX])
    inv = 1.0 / math.sqrt(1.0 + st[_C + 1] ** 2 + st[_C + 2] ** 2)
    s = st[_SG]
    na, nb, nc = s * inv, -s * st[_C + 1] * inv, -s * st[_C + 2] * inv
    # (a, b, c) = (a, a + 1, a + 2) mod 3
    if a == 0:
        ga, gb, gc = gx, gy, gz
        n0, n1, n2 = na, nb, nc
    elif a == 1:
        ga, gb, gc = gy, gz, gx
        n0, n1, n2 = nc, na, nb
    else:
        ga, gb, gc = gz, gx, gy
        n0, n1, n2 = nb, nc, na
    # signed distance of g above the surface along n: s (g_a − c1 g_b − c2 g_c − c0) / N
    dist = s * (ga - st[_C + 1] * gb - st[_C + 2] * gc - st[_C]) * inv
    if dist >= 0.0:
        return  # free: the proxy is at the goal
    depth = -dist
    # tangential offset of the last real proxy from g (stick), limited to the friction cone
    t0, t1, t2 = p_ref[0] - gx, p_ref[1] - gy, p_ref[2] - gz
    tn = t0 * n0 + t1 * n1 + t2 * n2
    t0, t1, t2 = t0 - tn * n0, t1 - tn * n1, t2 - tn * n2
    tl = math.sqrt(t0 * t0 + t1 * t1 + t2 * t2)
    lim = st[_MU] * depth
    if tl > lim:
        sc = lim / tl
        t0, t1, t2 = t0 * sc, t1 * sc, t2 * sc
    ox, oy, oz = depth * n0 + t0, depth * n1 + t1, depth * n2 + t2  # proxy − goal (m)
    out[0], out[1], out[2] = gx + ox, gy + oy, gz + oz
    rate = -(n0 * vx + n1 * vy + n2 * vz)
    k, bd = st[_K], st[_K + 1]
    fx, fy, fz = k * ox + bd * rate * n0, k * oy + bd * rate * n1, k * oz + bd * rate * n2
    fn = math.sqrt(fx * fx + fy * fy + fz * fz)
    fmax = fp[_E + 4]
    if fn > fmax:
        fx, fy, fz = fx * fmax / fn, fy * fmax / fn, fz * fmax / fn
    out[6], out[7], out[8] = fx, fy, fz


@nb.njit(cache=True, nogil=True)
def _rls(theta, P, base_t, base_p, m, phi, y, lam):  # pragma: no cover - compiled
    """One RLS step with forgetting on θ (m,) at theta[base_t], P (m×m) at P[base_p]; phi (3,)."""
    # K = P φ / (λ + φᵀ P φ);  θ += K (y − φᵀ θ);  P = (P − K φᵀ P) / λ
    q0 = q1 = q2 = 0.0
    for i in range(m):
        acc = 0.0
        for k in range(m):
            acc += P[base_p + i * m + k] * phi[k]
        if i == 0:
            q0 = acc
        elif i == 1:
            q1 = acc
        else:
            q2 = acc
    den = lam
    err = y
    for i in range(m):
        den += phi[i] * (q0 if i == 0 else (q1 if i == 1 else q2))
        err -= phi[i] * theta[base_t + i]
    for i in range(m):
        qi = q0 if i == 0 else (q1 if i == 1 else q2)
        theta[base_t + i] += qi / den * err
    for i in range(m):
        qi = q0 if i == 0 else (q1 if i == 1 else q2)
        for k in range(m):
            qk = q0 if k == 0 else (q1 if k == 1 else q2)
            P[base_p + i * m + k] = (P[base_p + i * m + k] - qi * qk / den) / lam


@nb.njit(cache=True, nogil=True)
def contact_observe(ip, fp, st, own, rem, j, o):  # pragma: no cover - compiled
    """Update the model from real robot row j (own rows ≤ o)."""
    ring = rem.shape[0]
    lag = ip[0]
    if j < lag + 1 or o < j - lag:
        return
    jj, gg = j % ring, (j - lag) % ring
    p = rem[jj, 0:3]
    f0, f1, f2 = rem[jj, 6], rem[jj, 7], rem[jj, 8]
    g0, g1, g2 = own[gg, 0], own[gg, 1], own[gg, 2]
    lam, f_on, ema = fp[_E + 0], fp[_E + 1], fp[_E + 2]
    # a-priori force error of the current model, for the confidence
    out = st[ST_SIZE:ST_SIZE + 9]
    contact_render(fp, st, p, g0, g1, g2, own[gg, 3], own[gg, 4], own[gg, 5], out)
    e2 = (out[6] - f0) ** 2 + (out[7] - f1) ** 2 + (out[8] - f2) ** 2
    st[_RES] += ema * (e2 - st[_RES])
    st[_F2] += ema * (f0 * f0 + f1 * f1 + f2 * f2 - st[_F2])
    fmag = math.sqrt(f0 * f0 + f1 * f1 + f2 * f2)
    if fmag <= f_on:
        return
    a = 0
    if abs(f1) > abs(f0):
        a = 1
    if abs(f2) > max(abs(f0), abs(f1)):
        a = 2
    s = 1.0 if rem[jj, 6 + a] > 0 else -1.0
    if int(st[_AX]) != a or st[_SG] != s:
        _new_surface(fp, st, a, s, p)
    b, c = (a + 1) % 3, (a + 2) % 3
    phi = st[ST_SIZE + 9:ST_SIZE + 12]
    phi[0], phi[1], phi[2] = 1.0, p[b], p[c]
    _rls(st, st, _C, _PC, 3, phi, p[a], lam)
    n = st[ST_SIZE:ST_SIZE + 3]
    _normal(st, n)
    fn = f0 * n[0] + f1 * n[1] + f2 * n[2]
    delta = n[0] * (p[0] - g0) + n[1] * (p[1] - g1) + n[2] * (p[2] - g2)
    rate = -(n[0] * own[gg, 3] + n[1] * own[gg, 4] + n[2] * own[gg, 5])
    phi[0], phi[1], phi[2] = delta, rate, 0.0
    _rls(st, st, _K, _PK, 2, phi, fn, lam)
    # friction: |F_t| / |F_n| while the proxy slides (tangential speed above v_slip)
    vn = rem[jj, 3] * n[0] + rem[jj, 4] * n[1] + rem[jj, 5] * n[2]
    vt = math.sqrt(max(rem[jj, 3] ** 2 + rem[jj, 4] ** 2 + rem[jj, 5] ** 2 - vn * vn, 0.0))
    if vt > fp[_E + 8] and fn > f_on:
        ft = math.sqrt(max(fmag * fmag - fn * fn, 0.0))
        st[_MU] += 0.02 * (ft / fn - st[_MU])
    st[_NC] += 1.0


@nb.njit(cache=True, nogil=True)
def contact_confident(ip, fp, st):  # pragma: no cover - compiled
    return st[_SG] != 0.0 and st[_NC] >= ip[4] and st[_RES] <= fp[_E + 3] * (st[_F2] + fp[_E + 1] * fp[_E + 1])


@nb.njit(cache=True, nogil=True)
def contact_predict(ip, fp, st, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """Concealment of robot row r into out (9,)."""
    ring = rem.shape[0]
    ipd, fpd = ip[2], ip[3]
    direct_predict(ip[ipd:], fp[fpd:], own, rem, j, o, r, st[ST_SIZE + 12:], out)
    if not contact_confident(ip, fp, st):
        return
    H = ip[1]
    q = r - ip[0]
    if q > o:
        q = o
    qq, jj = q % ring, j % ring
    c = st[ST_SIZE:ST_SIZE + 9]
    contact_render(fp, st, rem[jj, 0:3], own[qq, 0], own[qq, 1], own[qq, 2], own[qq, 3], own[qq, 4],
                   own[qq, 5], c)
    h = r - j
    if h > H:
        h = H
    h -= 1
    bc, bd = FP_HEAD + h * 9, FP_HEAD + H * 9 + h * 9
    for f in (0, 1, 2, 6, 7, 8):
        hold = rem[jj, f]
        out[f] = hold + fp[bc + f] * (c[f] - hold) + fp[bd + f] * (out[f] - hold)


@nb.njit(cache=True, nogil=True)
def contact_sweep(ip, fp, st, own, rem, first, H, own_delay, pred, conf):  # pragma: no cover - compiled
    """Fitting helper: observe every row of full arrays own, rem (n, 9); at each anchor
    j = first + m write the rendered rows j + 1 … j + H into pred[m] (H, 9) and the confidence
    into conf[m]. Own rows up to j + h − own_delay are used for the row j + h (the leader's
    advantage)."""
    contact_reset(fp, st)
    n = rem.shape[0]
    c = st[ST_SIZE:ST_SIZE + 9]
    for j in range(n - H):
        contact_observe(ip, fp, st, own, rem, j, j)
        m = j - first
        if m < 0:
            continue
        conf[m] = contact_confident(ip, fp, st)
        for h in range(1, H + 1):
            q = j + h - ip[0]
            if q > j + h - own_delay:
                q = j + h - own_delay
            contact_render(fp, st, rem[j, 0:3], own[q, 0], own[q, 1], own[q, 2], own[q, 3], own[q, 4],
                           own[q, 5], c)
            for f in range(9):
                pred[m, h - 1, f] = c[f]
