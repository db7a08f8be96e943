"""Compiled form of the operator-side replica of the remote side (kind ``MIRROR``, human side only).

Model-mediated teleoperation with a replica (Mitra & Niemeyer 2008): the human side knows
what the robot does with the human's stream, so it runs the robot's side itself. Each own row q
(≤ o) passes through the forward sender: its log of what it sent (:func:`mirror_sent`, from the
closed loop's ``k_sent``: deadband updates and the transport's re-sends), or where no sender
keeps one a copy of its deadband rule (:func:`~lefo.network.deadband.weber_should_send` on the
velocity, or the position cap; the first row always), which gives the position the robot
receiver holds after row q; the robot's goal at robot tick t is that held
position lag_f rows earlier. A finger proxy (:func:`lefo.sim.proxy.proxy_step`, Chai3D's
god-object algorithm with friction) follows these goals through the environment as estimated
online: the contact faces seen so far, axis-aligned, their intersection one convex solid (a box
whose unseen faces lie ``FAR`` away; the ground alone is a half-space, a block with a top and a
side wall its corner). Robot row t of the replica: the proxy P[t], its 15 ms backward
difference, F = k (P[t] − G[t]) clamped to f_max.

Faces, in :func:`mirror_observe` at every real robot row j with |F| > f_on: the axis a of the
largest force component, the sign s of that component (the outward normal is s·e_a), accepted
when the normal component exceeds ``normal_ratio`` × the tangential one; the face offset is the
proxy's coordinate p_a (it rests on the face). s > 0: the solid lies below, box hi[a] = p_a.
Free space: a real row with |F| ≤ f_on says the robot was free FREE_LAG ticks earlier (a contact
would have been sent); where the replica's goal then lay deeper than a margin inside the
estimated solid, the solid is cut back there (on an axis with no face seen, on the side with the least
room beyond all contact points seen: the nearest unseen face, put just beyond those points), so a table top learned first does
not swallow the space beside the block it belongs to; a contact point beyond a cut undoes it.
Re-synchronisation: a fresh real row in contact puts the replica proxy where the robot's is (the
friction state is path-dependent: a proxy that first stuck elsewhere would stay there), and its
goal G = P − F / k, when the sender's copy held no such goal lately (the transport re-sent after
a forward loss), re-synchronises the copy to the newest own row at that goal (not with the
sender's log, which cannot diverge).

Forward losses: while the transport's acknowledgements say the robot's receiver is behind on the
operator's stream (:func:`mirror_link`, from the closed loop's ``k_link``), the robot follows its
own concealment, not the replica's goals, until it catches up. With a **shadow** (a copy of the
robot's kernel, :mod:`lefo.conceal.k_shadow`, put in by :func:`lefo.conceal.shadow.with_shadow`)
the replica runs that concealment itself: the robot receiver's operator rows are the sender's held
rows lag_f rows back (kept whole, 9 features, per own row), its own rows the replica's; when an
episode is announced from robot slot s, the replica's ticks from s − :data:`SHADOW_BACK` + 1 on are
run again with the goal p · (the copy's concealment from the robot's last real row s −
:data:`SHADOW_BACK`) + (1 − p) · (the sent row), p = exp(−max(t − s, 0)/m) the chance it is still
behind at tick t (m the mean length of the episodes seen so far, from a prior of 10 slots:
:mod:`lefo.conceal.k_behind`); when its end is announced, from the slot it caught up on, on the sent
rows again, the run between its real rows filled in as its receiver fills it. Without a shadow the
concealed force leans to hold instead, hold + (1 − p)(blend − hold) (the robot's concealment keeps
its force near what it was). Without either, in the closed loop at 10 % loss, burst 20, 86–96 % of
the replica's squared force error on tapping and drag came from the rows where the robot was
behind, where the replica was 1.5–9 × worse than hold.

Suspect rows (:func:`mirror_suspect`, the closed loop's ``k_suspect``): a receiver current on
robot row t shows the held row, yet the robot may have sent an update in slot t − 1 that has not
arrived: late (the link's jitter) or lost, which the receiver learns only at the next tick (the
keep-alive overdue). Those rows, few (7–11 per run at 10 % loss, burst 5), carried 17–30 % of the
operator's squared force error in five of six runs measured (tapping_z, shearing, drag, seeds 0
and 1): a lost update is one whose force moved past the deadband. Where slot t − 1 has not been
heard, no update arrived at t, the replica has a solid and the acknowledgements do not say the
robot is behind (its replica is then a guess of the robot's own concealment), and the replica's
force at robot tick t − 1 is beyond the backward deadband from the held force by ``suspect`` ×
its threshold (1: the deadband's own rule), the receiver shows its concealment of row t instead.

What it does not replicate (approximations): the robot's concealment where no acknowledgement
announced it (a lost keep-alive, or the robot's stream lost too: the episode's start is then
later than the robot's), the robot's backward sender log inside the copy (it copies the deadband),
a re-send by the transport (caught up with at the next fresh contact row), the forward jitter (one
fixed lag_f, the goal mixed with the one a row older by a fitted weight: an expectation, not the
arrival), faces that are not axis-aligned.

Concealment of row r: the replica row at r (computed from own rows ≤ r − lag_f ≤ o) and the
direct predictor's (:mod:`lefo.conceal.k_direct`) are mixed with hold per regime (0: no face
seen yet, 1: the replica proxy is free, 2: in contact), horizon and feature:
out = hold + βm (replica − hold) + βd (direct − hold), β fitted on validation.

``ip`` = [lag_f, H, ip_direct offset, fp_direct offset, velocity window (rows)] + the direct ip;
``fp`` = [envelope (ENVELOPE) | kv, v_floor m/s, cap m, k N/m, f_max N, μs, μd, hysteresis, ε m, f_on N,
normal_ratio, dt s, cut margin m, jitter weight w, goal tolerance m, backward deadband k, its floor N, suspect | βm (3·H·9) | βd (3·H·9) | the direct block's fp];
``st`` = [head (ST_HEAD) | goal sent after own row q (RING·3) | proxy P[t] (RING·3) | goal G[t]
(RING·3) | constraints NC[t] (RING) | row scratch (9) | direct scratch] (+ with a shadow: the copied
kernel's st, then the shadow's region, :data:`SHADOW_REGION`); ``ip`` ends with the shadow's header
(:data:`lefo.conceal.k_shadow.SHADOW_HEAD` entries, kind −1 without one).
"""

from __future__ import annotations

import math

import numba as nb

from ..network.deadband import weber_should_send
from ..sim.proxy import proxy_step
from .k_behind import BEHIND_STATE, behind_keep, behind_update
from .k_direct import direct_predict
from .k_replica import SENT_STATE, log_kept, sent_mark, was_sent
from .k_shadow import NO_SHADOW, SHADOW_HEAD, shadow_kind, shadow_predict, shadow_reset
from .kernel import ENVELOPE, MAX_HORIZON, fill_run

__all__ = ["IP_HEAD", "FP_HEAD", "RING_ROWS", "N_REGIMES", "state_size", "mirror_reset", "mirror_advance",
           "mirror_render", "mirror_observe", "mirror_link", "mirror_sent", "mirror_predict", "REPLICA_STATE",
           "SHADOW_REGION", "SHADOW_BACK", "LATE_REACH", "mirror_suspect"]

IP_HEAD = 5
#: Start of this kind's own parameters in ``fp`` (after the guard).
_E = ENVELOPE
FP_HEAD = ENVELOPE + 18
#: Rows of the replica's own rings (the receivers' RING).
RING_ROWS = 512
#: Regimes with their own blend weights: no face seen, free, in contact.
N_REGIMES = 3
#: Where an unseen face of the estimated solid lies (m).
FAR = 10.0
# state layout
_QD, _TD, _SLIP = 0, 1, 2       # last own row sent-replicated, last replica robot tick, slipping
_LV, _LP = 3, 6                 # the sender's last sent velocity and position
_PX = 9                         # the replica proxy (3,)
_BOX = 12                       # the estimated solid: lo (3,), hi (3,)
_NF = 18                        # faces seen
_CMIN, _CMAX = 19, 22           # extent of the contact points seen (3,) each
_AXF = 25                       # per axis (3,): 1 where a face normal to it was seen
_RS = 28                        # the replica tick of the last re-synchronisation
_BEHIND = 29                    # the robot's receiver behind on the operator's stream (k_link):
                                # BEHIND_STATE entries (lefo.conceal.k_behind)
ST_HEAD = _BEHIND + BEHIND_STATE
#: Ticks between a real robot row j that shows no contact and the replica tick it vouches for
#: (the backward link's delay and jitter: a contact at that tick would have been sent by j).
FREE_LAG = 3
_GS = ST_HEAD
_P = _GS + 3 * RING_ROWS
_G = _P + 3 * RING_ROWS
_NC = _G + 3 * RING_ROWS
_SENT = _NC + RING_ROWS         # the forward sender's log (k_sent; lefo.conceal.k_replica's layout)
_ROW = _SENT + SENT_STATE
_DX = _ROW + 9
#: The state a copy of the replica needs: everything before its row scratch (:mod:`lefo.conceal.k_mirror_fit`).
REPLICA_STATE = _ROW
# the shadow's region of st (only with a shadow, :mod:`lefo.conceal.k_shadow`), after the copied
# kernel's own st: the robot's own rows as the replica has them (RING·9), the robot receiver's
# operator rows (RING·9), the sender's held row after each own row q (RING·9), the replica's slip
# state per tick (RING), the sender's last sent row (9), the episode [active, the robot's last real
# row, the tick it caught up, fill pending], a row of scratch (9)
_SO = 0
_SR = _SO + 9 * RING_ROWS
_SG = _SR + 9 * RING_ROWS
_SS = _SG + 9 * RING_ROWS
_SL = _SS + RING_ROWS
_SC = _SL + 9
_SX = _SC + 4
#: Floats of the shadow's region.
SHADOW_REGION = _SX + 9
#: Rows between the robot slot whose acknowledgement first says it is behind and the robot's last
#: real row taken for it: the slot itself lacks the update, and the robot often went stale a tick or
#: more before (a lost keep-alive, which no acknowledgement shows). 2 against 1: the operator's force
#: 0.375 / 0.348 → 0.373 / 0.346 × hold at bursts 5 / 20 (4-seed sweep, 10 % loss, mirror / reach,
#: with lag_f 2). With lag_f 1 (the lag and jitter weight fitted together) 1 and 2 give the same
#: start, bit for bit on the same sweep: both take u, the first update after the acknowledged one
#: (:func:`mirror_link`), which "behind" puts at or before s − 2; 3: force 0.360 / 0.335 → 0.361 /
#: 0.338.
SHADOW_BACK = 2
#: The furthest back (slots before the one heard) a late episode's start is looked for in the
#: sender's log: within the rings the replica can roll back over.
LATE_REACH = 200


def state_size(direct_scratch: int) -> int:
    """Length of ``st`` with ``direct_scratch`` floats for the direct block."""
    return _DX + direct_scratch


@nb.njit(cache=True, nogil=True)
def mirror_reset(ip, fp, st):  # pragma: no cover - compiled
    if shadow_kind(ip) != NO_SHADOW:
        b = _shadow_base(ip)
        for i in range(b, b + SHADOW_REGION):
            st[i] = 0.0
        shadow_reset(ip, st)
    for i in range(_ROW):
        st[i] = 0.0
    st[_QD], st[_TD], st[_SLIP] = -1.0, -1.0, 1.0
    st[_RS] = -1e9
    for i in range(3):
        st[_BOX + i], st[_BOX + 3 + i] = -FAR, FAR
        st[_CMIN + i], st[_CMAX + i] = FAR, -FAR


@nb.njit(cache=True, nogil=True, inline="always")
def _shadow_base(ip):  # pragma: no cover - compiled
    """Where the shadow's region starts in st (after the copied kernel's st)."""
    h = ip.shape[0] - SHADOW_HEAD
    return ip[h + 3] + ip[h + 4]


@nb.njit(cache=True, nogil=True, inline="always")
def _rows(st, a):  # pragma: no cover - compiled
    """The ring of RING_ROWS × 9 at st[a:]."""
    return st[a:a + 9 * RING_ROWS].reshape((RING_ROWS, 9))


@nb.njit(cache=True, nogil=True)
def _sender_row(ip, fp, st, own, q):  # pragma: no cover - compiled
    """The forward sender at own row q: its log where the loop keeps one (:func:`mirror_sent`),
    else a copy of its deadband (loop.py's _forward_trigger); the held goal after it."""
    qq = q % own.shape[0]
    send = q == 0
    log = st[_SENT:_SENT + SENT_STATE]
    if log_kept(log):  # the sender's own log: what it sent, re-sends included
        send = was_sent(log, q)
    elif not send:
        dp2 = 0.0
        for i in range(3):
            dp2 += (own[qq, i] - st[_LP + i]) ** 2
        send = weber_should_send(own[qq, 3:6], st[_LV:_LV + 3], fp[_E + 0], fp[_E + 1]) or dp2 > fp[_E + 2] * fp[_E + 2]
    if send:
        for i in range(3):
            st[_LV + i] = own[qq, 3 + i]
            st[_LP + i] = own[qq, i]
    g = _GS + 3 * (q % RING_ROWS)
    for i in range(3):
        st[g + i] = st[_LP + i]
    if shadow_kind(ip) != NO_SHADOW:  # the whole row the robot receiver holds after own row q
        b = _shadow_base(ip)
        if send:
            for f in range(9):
                st[b + _SL + f] = own[qq, f]
        gq = b + _SG + 9 * (q % RING_ROWS)
        for f in range(9):
            st[gq + f] = st[b + _SL + f]


@nb.njit(cache=True, nogil=True)
def _proxy_tick(ip, fp, st, t):  # pragma: no cover - compiled
    """Replica robot tick t: its goal (the held own position lag_f rows earlier, mixed with the
    one a row before that: the expected goal under the link's jitter), one proxy step."""
    q = t - ip[0]
    if q < 0:
        q = 0
    q2 = q - 1 if q > 0 else 0
    gs, gs2 = _GS + 3 * (q % RING_ROWS), _GS + 3 * (q2 % RING_ROWS)
    g = _G + 3 * (t % RING_ROWS)
    w = fp[_E + 13]  # the forward jitter: the row sent one tick earlier is the one held with weight w
    for i in range(3):
        st[g + i] = (1.0 - w) * st[gs + i] + w * st[gs2 + i]
    if shadow_kind(ip) != NO_SHADOW:
        _shadow_goal(ip, fp, st, t, q, q2, w, g)
    if t == 0:  # the robot's proxy starts at the device's first position
        for i in range(3):
            st[_PX + i] = st[g + i]
    planes = st[0:0].reshape((0, 4))
    box = st[_BOX:_BOX + 6].reshape((1, 6)) if st[_NF] > 0.0 else st[0:0].reshape((0, 6))  # no face: no solid
    nc, slip = proxy_step(st[_PX:_PX + 3], st[g:g + 3], planes, box, fp[_E + 5], fp[_E + 6], fp[_E + 7], fp[_E + 8],
                          st[_SLIP] != 0.0)
    st[_SLIP] = 1.0 if slip else 0.0
    if shadow_kind(ip) != NO_SHADOW:
        st[_shadow_base(ip) + _SS + t % RING_ROWS] = st[_SLIP]
    p = _P + 3 * (t % RING_ROWS)
    for i in range(3):
        st[p + i] = st[_PX + i]
    st[_NC + t % RING_ROWS] = nc


@nb.njit(cache=True, nogil=True)
def _shadow_goal(ip, fp, st, t, q, q2, w, g):  # pragma: no cover - compiled
    """Replica tick t with a shadow: the robot receiver's operator row t is the sender's held row
    lag_f rows earlier (mixed as the goal is); while the robot is behind (after its last real row),
    its concealment of that row by the copied kernel, and the goal moves to it by the chance p
    that the robot is still behind (its proxy follows its concealment); at the tick it caught up,
    the run between its real rows is filled in, as its receiver fills it
    (:func:`lefo.conceal.kernel.fill_run`)."""
    b = _shadow_base(ip)
    rem = _rows(st, b + _SR)
    tt = t % RING_ROWS
    ga, gb = b + _SG + 9 * (q % RING_ROWS), b + _SG + 9 * (q2 % RING_ROWS)
    for f in range(9):
        rem[tt, f] = (1.0 - w) * st[ga + f] + w * st[gb + f]
    c = b + _SC
    sj = int(st[c + 1])
    if st[c] != 0.0 and t > sj:
        out = st[b + _SX:b + _SX + 9]
        if t - sj < MAX_HORIZON and sj >= 0:
            shadow_predict(ip, fp, st, _rows(st, b + _SO), rem, sj, t - 1, t, out)
        else:  # beyond the longest horizon the robot's receiver holds its previous concealment
            for f in range(9):
                out[f] = rem[(t - 1) % RING_ROWS, f]
        for f in range(9):
            rem[tt, f] = out[f]
        # the goal expected at t: the robot's concealment with the chance p that it is still
        # behind (from the slot last heard; k_behind's memoryless episodes), else the sent row
        p = 1.0 - behind_keep(st[_BEHIND:_BEHIND + BEHIND_STATE], t)
        for i in range(3):
            st[g + i] += p * (out[i] - st[g + i])
    elif st[c + 3] != 0.0 and t >= st[c + 2]:
        if sj >= 0:
            fill_run(rem, sj, t)
        st[c + 3] = 0.0


@nb.njit(cache=True, nogil=True)
def _shadow_own(ip, fp, st, t):  # pragma: no cover - compiled
    """The robot's own row t as the replica has it, for the copied kernel's window."""
    mirror_render(ip, fp, st, t, _rows(st, _shadow_base(ip) + _SO)[t % RING_ROWS])


@nb.njit(cache=True, nogil=True)
def _rollback(ip, st, t0):  # pragma: no cover - compiled
    """Undo the replica's ticks after t0 (they are run again with the goals now known): the proxy
    and its slip state back to tick t0's. Nothing when t0 is not behind the newest tick or is gone."""
    td = int(st[_TD])
    if t0 < 0 or td <= t0 or td - t0 >= RING_ROWS - ip[4] - 2:
        return
    b = _shadow_base(ip)
    p = _P + 3 * (t0 % RING_ROWS)
    for i in range(3):
        st[_PX + i] = st[p + i]
    st[_SLIP] = st[b + _SS + t0 % RING_ROWS]
    st[_TD] = t0


@nb.njit(cache=True, nogil=True)
def mirror_sent(st, t):  # pragma: no cover - compiled
    """The co-located forward sender sent own row t (a deadband update or a re-send)."""
    sent_mark(st[_SENT:_SENT + SENT_STATE], t)


@nb.njit(cache=True, nogil=True)
def mirror_advance(ip, fp, st, own, o):  # pragma: no cover - compiled
    """Run the replica over own rows up to o: the sender to row o, the proxy to tick o + lag_f."""
    for q in range(int(st[_QD]) + 1, o + 1):
        _sender_row(ip, fp, st, own, q)
        st[_QD] = q
    shadow = shadow_kind(ip) != NO_SHADOW
    for t in range(int(st[_TD]) + 1, int(st[_QD]) + ip[0] + 1):
        _proxy_tick(ip, fp, st, t)
        st[_TD] = t
        if shadow:
            _shadow_own(ip, fp, st, t)


@nb.njit(cache=True, nogil=True)
def mirror_render(ip, fp, st, r, out):  # pragma: no cover - compiled
    """The replica's robot row r (the newest replica tick if r is beyond it) into out (9,);
    returns its regime (0 no face seen, 1 free, 2 contact), −1 if the replica has not started."""
    t = int(st[_TD])
    if r < t:
        t = r
    if t < 0 or int(st[_TD]) - t >= RING_ROWS - ip[4]:
        return -1
    w = ip[4]
    back = t - w if t >= w else 0
    p, pb, g = _P + 3 * (t % RING_ROWS), _P + 3 * (back % RING_ROWS), _G + 3 * (t % RING_ROWS)
    k, fmax, win_s = fp[_E + 3], fp[_E + 4], w * fp[_E + 11]
    f2 = 0.0
    for i in range(3):
        out[i] = st[p + i]
        out[3 + i] = (st[p + i] - st[pb + i]) / win_s
        out[6 + i] = k * (st[p + i] - st[g + i])
        f2 += out[6 + i] ** 2
    if f2 > fmax * fmax:
        sc = fmax / math.sqrt(f2)
        for i in range(3):
            out[6 + i] *= sc
    if st[_NF] == 0.0:
        return 0
    return 2 if st[_NC + t % RING_ROWS] > 0 else 1


@nb.njit(cache=True, nogil=True)
def _face(fp, st, rem, j):  # pragma: no cover - compiled
    """Learn a face of the solid from real robot row j (see the module docstring)."""
    jj = j % rem.shape[0]
    f0, f1, f2 = rem[jj, 6], rem[jj, 7], rem[jj, 8]
    f2sum = f0 * f0 + f1 * f1 + f2 * f2
    if f2sum <= fp[_E + 9] * fp[_E + 9]:
        return
    a = 0
    if abs(f1) > abs(f0):
        a = 1
    if abs(f2) > max(abs(f0), abs(f1)):
        a = 2
    fa = rem[jj, 6 + a]
    tang = math.sqrt(max(f2sum - fa * fa, 0.0))
    if abs(fa) <= fp[_E + 10] * tang:
        return
    if fa > 0:  # outward normal +e_a: the solid lies below the face
        st[_BOX + 3 + a] = rem[jj, a] - fp[_E + 8]
    else:
        st[_BOX + a] = rem[jj, a] + fp[_E + 8]
    for i in range(3):  # a face seen beyond a cut: the cut was too deep
        if i != a:
            st[_BOX + i] = min(st[_BOX + i], rem[jj, i] - fp[_E + 12])
            st[_BOX + 3 + i] = max(st[_BOX + 3 + i], rem[jj, i] + fp[_E + 12])
    st[_NF] += 1.0
    st[_AXF + a] = 1.0
    for i in range(3):
        st[_CMIN + i] = min(st[_CMIN + i], rem[jj, i])
        st[_CMAX + i] = max(st[_CMAX + i], rem[jj, i])


@nb.njit(cache=True, nogil=True)
def _free(fp, st, rem, j):  # pragma: no cover - compiled
    """Real robot row j shows no contact, so the robot was free FREE_LAG ticks before: if the
    replica's goal then lies deeper than the margin inside the estimated solid, that solid is too
    big there; cut it on the unseen face nearest beyond the contact points, just past them."""
    jj = j % rem.shape[0]
    if st[_NF] == 0.0 or rem[jj, 6] ** 2 + rem[jj, 7] ** 2 + rem[jj, 8] ** 2 > fp[_E + 9] * fp[_E + 9]:
        return
    t = j - FREE_LAG
    if t < 0 or t > st[_TD] or st[_TD] - t >= RING_ROWS:
        return
    g = _G + 3 * (t % RING_ROWS)
    for i in range(3):
        if not (st[_BOX + i] + fp[_E + 12] < st[g + i] < st[_BOX + 3 + i] - fp[_E + 12]):
            return  # outside, or within the margin of a face
    best, axis, upper = math.inf, -1, True  # the least room beyond the contact points: the nearest face
    for i in range(3):
        if st[_AXF + i] != 0.0:
            continue  # a seen face's solid goes on behind it: never cut into a slab
        room_hi = st[g + i] - st[_CMAX + i]  # cut hi[i] at g_i: keeps every contact point
        room_lo = st[_CMIN + i] - st[g + i]
        if fp[_E + 12] < room_hi < best:
            best, axis, upper = room_hi, i, True
        if fp[_E + 12] < room_lo < best:
            best, axis, upper = room_lo, i, False
    if axis >= 0:  # just beyond the contact points: a cut at the goal would leave a phantom wall there
        if upper:
            st[_BOX + 3 + axis] = st[_CMAX + axis] + fp[_E + 12]
        else:
            st[_BOX + axis] = st[_CMIN + axis] - fp[_E + 12]


@nb.njit(cache=True, nogil=True)
def _resync(ip, fp, st, rem, j):  # pragma: no cover - compiled
    """A fresh real robot row j in contact (it differs from row j − 1, so it has just arrived)
    whose proxy the replica had at none of the ticks the row may describe (within the goal
    tolerance): the replica proxy moves to it (a sticking proxy stays where the robot's is; a
    sliding one is pulled back onto the friction cone of the next goal at the next step), and with
    it the replica's last velocity window of proxy rows (a jump there would read as a velocity)."""
    if j == 0 or st[_NF] == 0.0:
        return
    jj, jp = j % rem.shape[0], (j - 1) % rem.shape[0]
    if rem[jj, 6] ** 2 + rem[jj, 7] ** 2 + rem[jj, 8] ** 2 <= fp[_E + 9] * fp[_E + 9]:
        return
    fresh = False
    for f in range(9):
        fresh |= rem[jj, f] != rem[jp, f]
    if not fresh or st[_TD] < 0:
        return
    td, tol = int(st[_TD]), fp[_E + 14]
    for t in range(max(j - FREE_LAG, 0), min(j, td) + 1):  # the ticks the row may describe: in step?
        b = _P + 3 * (t % RING_ROWS)
        if abs(st[b] - rem[jj, 0]) < tol and abs(st[b + 1] - rem[jj, 1]) < tol and abs(st[b + 2] - rem[jj, 2]) < tol:
            return
    st[_RS] = td
    for i in range(3):
        d = rem[jj, i] - st[_PX + i]
        st[_PX + i] = rem[jj, i]
        for t in range(max(td - ip[4], 0), td + 1):
            st[_P + 3 * (t % RING_ROWS) + i] += d


@nb.njit(cache=True, nogil=True)
def _regoal(ip, fp, st, own, rem, j):  # pragma: no cover - compiled
    """A fresh real robot row j in contact tells the robot's goal, G = P − F / k (unclamped). If no
    goal the sender's copy held lately is within ``tol`` of it, the real sender re-sent (after a
    forward loss: the transport's RESEND, which the copy cannot see) and its copy has diverged;
    the newest own row at that goal becomes the copy's last sent row from there on."""
    if log_kept(st[_SENT:_SENT + SENT_STATE]):
        return  # the sender's log: the copy cannot diverge
    jj, jp = j % rem.shape[0], (j - 1) % rem.shape[0]
    k, tol = fp[_E + 3], fp[_E + 14]
    f2 = rem[jj, 6] ** 2 + rem[jj, 7] ** 2 + rem[jj, 8] ** 2
    if j == 0 or k <= 0.0 or f2 <= fp[_E + 9] * fp[_E + 9] or f2 >= (0.95 * fp[_E + 4]) ** 2:
        return
    fresh = False
    for f in range(9):
        fresh |= rem[jj, f] != rem[jp, f]
    if not fresh:
        return
    g0, g1, g2 = rem[jj, 0] - rem[jj, 6] / k, rem[jj, 1] - rem[jj, 7] / k, rem[jj, 2] - rem[jj, 8] / k
    qd = int(st[_QD])
    lo = j - ip[0] - 8
    if lo < 0:
        lo = 0
    for q in range(lo, qd + 1):  # the goals the copy held lately
        b = _GS + 3 * (q % RING_ROWS)
        if abs(st[b] - g0) < tol and abs(st[b + 1] - g1) < tol and abs(st[b + 2] - g2) < tol:
            return
    n = own.shape[0]
    for q in range(qd, max(qd - 64, -1), -1):  # the newest own row at that goal
        qq = q % n
        if abs(own[qq, 0] - g0) < tol and abs(own[qq, 1] - g1) < tol and abs(own[qq, 2] - g2) < tol:
            for i in range(3):
                st[_LP + i] = own[qq, i]
                st[_LV + i] = own[qq, 3 + i]
            for r in range(q, qd + 1):
                b = _GS + 3 * (r % RING_ROWS)
                for i in range(3):
                    st[b + i] = own[qq, i]
            if shadow_kind(ip) != NO_SHADOW:  # the whole held row too
                sb = _shadow_base(ip)
                for f in range(9):
                    st[sb + _SL + f] = own[qq, f]
                for r in range(q, qd + 1):
                    for f in range(9):
                        st[sb + _SG + 9 * (r % RING_ROWS) + f] = own[qq, f]
            return


@nb.njit(cache=True, nogil=True)
def mirror_observe(ip, fp, st, own, rem, j, o):  # pragma: no cover - compiled
    """Real robot row j arrived (own rows ≤ o): the replica runs on, a face may be learned, the
    replica proxy re-synchronised."""
    mirror_advance(ip, fp, st, own, o)
    _face(fp, st, rem, j)
    _free(fp, st, rem, j)
    _resync(ip, fp, st, rem, j)
    _regoal(ip, fp, st, own, rem, j)


@nb.njit(cache=True, nogil=True)
def mirror_link(ip, st, behind, heard, acked):  # pragma: no cover - compiled
    """The transport's acknowledgements: ``behind`` = 1 while the robot's receiver is behind on the
    operator's stream, as of robot slot ``heard``, when it held update ``acked`` (the slot of the
    operator's newest update it had; :mod:`lefo.conceal.k_behind`). With a shadow, an episode's
    start makes the replica run again from the robot's last real row with the robot's concealment
    as its goal, its end from the tick the robot caught up with the sent rows.

    The robot's last real row: :data:`SHADOW_BACK` slots before the first slot saying "behind",
    or, where that word came late (the backward stream was lost too), the tick before the first
    update after ``acked`` would have reached it, u + lag_f − 1 (the sender's log says which own
    row u that was), when that is earlier: the update was lost, and the robot could not have been
    current on it after."""
    was = st[_BEHIND] != 0.0
    behind_update(st[_BEHIND:_BEHIND + BEHIND_STATE], behind, heard)
    if shadow_kind(ip) == NO_SHADOW or (behind != 0) == was:
        return
    c = _shadow_base(ip) + _SC
    if behind != 0:
        sj = heard - SHADOW_BACK
        log = st[_SENT:_SENT + SENT_STATE]
        if acked >= 0 and log_kept(log):
            lo = max(acked + 1, heard - LATE_REACH)
            for q in range(lo, sj - ip[0] + 1):  # u + lag_f − 1 < sj
                if was_sent(log, q):
                    sj = q + ip[0] - 1
                    break
        st[c], st[c + 1], st[c + 3] = 1.0, sj, 0.0
        _rollback(ip, st, sj)
    else:
        st[c], st[c + 2], st[c + 3] = 0.0, heard, 1.0
        _rollback(ip, st, heard - 1)


@nb.njit(cache=True, nogil=True)
def mirror_predict(ip, fp, st, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """Concealment of robot row r into out (9,)."""
    mirror_advance(ip, fp, st, own, o)
    direct_predict(ip[ip[2]:], fp[ip[3]:], own, rem, j, o, r, st[_DX:], out)
    c = st[_ROW:_ROW + 9]
    reg = mirror_render(ip, fp, st, r, c)
    if reg < 0:
        return
    H = ip[1]
    h = r - j
    if h > H:
        h = H
    bm = FP_HEAD + (reg * H + h - 1) * 9
    bd = bm + N_REGIMES * H * 9
    jj = j % rem.shape[0]
    if r - st[_RS] <= ip[4] + ip[0]:
        # a re-synchronisation within the velocity window: the robot was not where the replica
        # had it (a forward loss it cannot see), so its goal is unknown and the replica's
        # catching up would read as a velocity; the velocity comes from the direct block and hold
        for f in range(3, 6):
            c[f] = rem[jj, f]
    # the robot's receiver behind on this stream: the robot follows its own concealment of the
    # operator, not the replica's goals, until its stream catches up; its force then stays what it
    # was (the goal stays where the robot's concealment keeps it), so the expected force is hold
    # with the chance p that it is still behind at r (episodes memoryless, of the mean length seen).
    # Its position and velocity keep the replica's: the robot's concealment still follows the
    # operator's motion, and the newest real robot row may be an old one (the backward deadband
    # sends nothing in free air)
    keep = behind_keep(st[_BEHIND:_BEHIND + BEHIND_STATE], r)
    if shadow_kind(ip) != NO_SHADOW:
        keep = 1.0  # the replica follows the robot's own concealment: the lean stood in for it
    for f in range(9):
        hold = rem[jj, f]
        d = fp[bm + f] * (c[f] - hold) + fp[bd + f] * (out[f] - hold)
        out[f] = hold + (keep * d if f >= 6 else d)


@nb.njit(cache=True, nogil=True)
def mirror_suspect(ip, fp, st, own, rem, t, out):  # pragma: no cover - compiled
    """Tick t, the receiver current on robot row t (observed): True, with the concealment of row t
    in out, when the robot's slot t − 1 has not been heard yet (its packet late or lost), no update
    arrived at t, and the replica's force at robot tick t − 1 is more than ``suspect`` × the backward
    deadband's threshold from the held force (the robot would have sent an update at t − 1)."""
    c = fp[_E + 17]
    if c <= 0.0 or t < 2 or int(st[_BEHIND + 1]) != t - 2 or st[_BEHIND] != 0.0:
        return False
    n = rem.shape[0]
    tt, tp = t % n, (t - 1) % n
    for f in range(9):
        if rem[tt, f] != rem[tp, f]:
            return False
    row = st[_ROW:_ROW + 9]
    if mirror_render(ip, fp, st, t - 1, row) < 1:
        return False
    if not weber_should_send(row[6:9], rem[tt, 6:9], c * fp[_E + 15], c * fp[_E + 16]):
        return False  # the replica's force within c × the backward deadband of the held force
    mirror_predict(ip, fp, st, own, rem, t - 1, t - 1, t, out)
    return True
