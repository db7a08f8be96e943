"""Compiled robot-side replica of what the operator's device displays, and of the hand's response.

In bilateral teleoperation the force in a human row is the force the human's device displays:
the robot's own force, sent by the backward Weber deadband and delayed by the link. The robot
knows its own force rows, so while the human stream is lost it can rebuild that force
(the *replica*) and the part of the hand's motion the force drives through the arm's impedance
(M ë + B ė + K e = F_displayed; physics notes: M ≈ 0.55 kg, B ≈ 6.5 N·s/m, K ≈ 135 N/m, both
rising with grip).

Concealing human row r from the newest real human row j and own (robot) rows ≤ o:

- **replica** F̂(s) = (1 − mix) · D_lag(s) + mix · D_lag+1(s), the display expected under the
  link's jitter (a packet takes lag or lag + 1 rows; lag and mix are fitted together). D_L(s):
  over own force rows q = j − L + 1 … min(s − L, o), starting from ``last`` = D_L(j), ``last``
  becomes own row q wherever the robot's backward sender sent row q; D_L(s) = ``last`` (hold
  between updates, as the device does). Which rows were sent is read from the **sent log** when the co-located
  sender keeps it (``log``: :func:`sent_mark` after each data packet, a deadband update or a
  re-send, both of which carry the row of their slot); without one (a replay, a receiver with
  no sender, the fit on training rows) the Weber deadband ‖f − last‖ > max(k‖last‖, floor) is
  run over the same rows as a copy of the sender's rule. The copy misses what the transport
  adds: re-sends of the current row while the robot hears no acknowledgement (during a forward
  loss, every ``ack_timeout_ms``), and the sender's own reference where it differs from the
  human row's force. D_L(j) is the newest own row sent by j − L where the log has one, else
  the human row j's force: the display at j as far as the robot has it (a human row the
  robot holds can be an old update, its force older than the robot's newest send);
- **forced response** Δe: the arm's deviation driven by ΔF(s) = F̂(s) − F̂(j) from rest at j,
  semi-implicit Euler as the simulator's arm (a ← (ΔF − B ė − K e) / M; ė += a dt; e += ė dt),
  for each (B, K) of a grip grid (the robot does not know the grip), and the device's velocity
  of it, (Δe(r) − Δe(r − vwin)) / (vwin dt) (0 before j).

Features written (x[k:]): F̂(r) − rem[j, 6:9] (3, the change from hold), then per grip level Δe(r) (3) and its
velocity (3). Reads own rows ≤ o, remote row j and the log's entries of own rows ≤ o only.
Nothing allocates.

The log (:data:`SENT_STATE` floats) is [kept, then a ring of :data:`SENT_RING` slots]: ``kept``
is 1 once a sender marks it; slot ``q % SENT_RING`` holds q + 1 when own row q was sent
(anything else: not sent, or overwritten; all zeros, as a kernel's initial state has it: no log).

``ip`` (at ``ipo``) = [lag, vwin, n_grip]; ``fp`` (at ``fpo``) = [k, floor N, dt s, M kg, mix,
(B N·s/m, K N/m) per grip level].
"""

from __future__ import annotations

import math

import numba as nb

__all__ = ["REPLICA_IP", "REPLICA_FP_HEAD", "SENT_RING", "SENT_STATE", "replica_fp_size", "n_replica_features",
           "replica_features_into", "sent_reset", "sent_mark", "log_kept", "was_sent"]

#: Entries of ``ip`` the replica reads: lag, vwin, n_grip.
REPLICA_IP = 3
#: Entries of ``fp`` before the grip levels: k, floor, dt, M, the jitter mix.
REPLICA_FP_HEAD = 5
#: Slots of the sent log's ring: more than the longest horizon (256) plus the largest lag.
SENT_RING = 512
#: Floats of the sent log: the ``kept`` flag, then the ring.
SENT_STATE = 1 + SENT_RING


def replica_fp_size(n_grip: int) -> int:
    """Entries of ``fp`` the replica reads."""
    return REPLICA_FP_HEAD + 2 * n_grip


def n_replica_features(n_grip: int) -> int:
    """Features the replica writes."""
    return 3 + 6 * n_grip


@nb.njit(cache=True, nogil=True, inline="always")
def _weber(own, q, l0, l1, l2, k, floor):  # pragma: no cover - compiled
    d0, d1, d2 = own[q, 6] - l0, own[q, 7] - l1, own[q, 8] - l2
    thr = k * math.sqrt(l0 * l0 + l1 * l1 + l2 * l2)
    if thr < floor:
        thr = floor
    return math.sqrt(d0 * d0 + d1 * d1 + d2 * d2) > thr


@nb.njit(cache=True, nogil=True)
def sent_reset(log):  # pragma: no cover - compiled
    """A new stream: no sender has marked the log (the replica copies the deadband)."""
    for i in range(SENT_STATE):
        log[i] = 0.0


@nb.njit(cache=True, nogil=True)
def sent_mark(log, t):  # pragma: no cover - compiled
    """The co-located sender sent own row t (a data packet of slot t)."""
    log[0] = 1.0
    log[1 + t % SENT_RING] = t + 1


@nb.njit(cache=True, nogil=True, inline="always")
def log_kept(log):  # pragma: no cover - compiled
    """Has a sender marked the log (else the replicas copy the deadband)?"""
    return log[0] != 0.0


@nb.njit(cache=True, nogil=True, inline="always")
def was_sent(log, q):  # pragma: no cover - compiled
    """Did the log's sender send own row q (False too once q's slot is overwritten)?"""
    return log[1 + q % SENT_RING] == q + 1


@nb.njit(cache=True, nogil=True, inline="always")
def _fires(log, own, q, qq, l0, l1, l2, k, floor):  # pragma: no cover - compiled
    """Was own row q sent: by the log where one is kept, else by a copy of the deadband."""
    if log_kept(log):
        return was_sent(log, q)
    return _weber(own, qq, l0, l1, l2, k, floor)


@nb.njit(cache=True, nogil=True, inline="always")
def _display_at_j(log, own, rem, jj, j, o, lag):  # pragma: no cover - compiled
    """The display at j lag rows behind: the newest own row sent by j − lag where the log has
    one (remote row j may be an older update), else remote row j's force."""
    ring = rem.shape[0]
    if log_kept(log):
        top = j - lag if j - lag < o else o
        stop = top - SENT_RING if top - SENT_RING > o - ring else o - ring
        for p in range(top, stop if stop > -1 else -1, -1):
            if was_sent(log, p):
                pp = p % ring
                return own[pp, 6], own[pp, 7], own[pp, 8]
    return rem[jj, 6], rem[jj, 7], rem[jj, 8]


@nb.njit(cache=True, nogil=True, inline="always")
def _advance(log, own, q, upto, l0, l1, l2, kw, floor):  # pragma: no cover - compiled
    """Own rows q … upto through the sender (its log, or the deadband's copy): (next q, display)."""
    ring = own.shape[0]
    while q <= upto:
        qq = q % ring
        if _fires(log, own, q, qq, l0, l1, l2, kw, floor):
            l0, l1, l2 = own[qq, 6], own[qq, 7], own[qq, 8]
        q += 1
    return q, l0, l1, l2


@nb.njit(cache=True, nogil=True)
def replica_features_into(ip, ipo, fp, fpo, own, rem, j, o, r, x, k, log):  # pragma: no cover - compiled
    """Write the replica's features of the concealment of row r into x[k:]; return the new k
    (``log``: the sent log, see the module docstring)."""
    ring = rem.shape[0]
    lag, vwin, n_grip = ip[ipo], ip[ipo + 1], ip[ipo + 2]
    kw, floor, dt, mass, mix = fp[fpo], fp[fpo + 1], fp[fpo + 2], fp[fpo + 3], fp[fpo + 4]
    keep = 1.0 - mix
    jj = j % ring
    h0, h1, h2 = rem[jj, 6], rem[jj, 7], rem[jj, 8]  # hold
    # two copies of the display: lag rows behind (l) and lag + 1 rows behind (m), mixed by the
    # link's jitter (the weight fitted with the lag)
    l0, l1, l2 = _display_at_j(log, own, rem, jj, j, o, lag)
    m0, m1, m2 = _display_at_j(log, own, rem, jj, j, o, lag + 1)
    q, qm = j - lag + 1, j - lag  # the next own row each copy reads
    f0, f1, f2 = keep * l0 + mix * m0, keep * l1 + mix * m1, keep * l2 + mix * m2  # F̂(j)
    n_arm = 6 * n_grip
    for i in range(2 * n_arm):  # per grip: e (3), ė (3) | e at r − vwin (3), spare (3)
        x[k + 3 + i] = 0.0
    back = r - vwin
    for s in range(j, r):
        # the displayed force at s: the own rows sent up to s − lag (s − lag − 1)
        if s > j:
            q, l0, l1, l2 = _advance(log, own, q, min(s - lag, o), l0, l1, l2, kw, floor)
            qm, m0, m1, m2 = _advance(log, own, qm, min(s - lag - 1, o), m0, m1, m2, kw, floor)
        if s == back:
            for g in range(n_grip):
                for i in range(3):
                    x[k + 3 + n_arm + 6 * g + i] = x[k + 3 + 6 * g + i]
        if s > j:
            d = (keep * l0 + mix * m0 - f0, keep * l1 + mix * m1 - f1, keep * l2 + mix * m2 - f2)
        else:
            d = (0.0, 0.0, 0.0)
        for g in range(n_grip):
            damp, stiff = fp[fpo + REPLICA_FP_HEAD + 2 * g], fp[fpo + REPLICA_FP_HEAD + 1 + 2 * g]
            base = k + 3 + 6 * g
            for i in range(3):
                # M ë + B ė + K e = ΔF, over [s, s + 1): the deviation at row s + 1
                acc = (d[i] - damp * x[base + 3 + i] - stiff * x[base + i]) / mass
                x[base + 3 + i] += acc * dt
                x[base + i] += x[base + 3 + i] * dt
    # the displayed force at r itself
    q, l0, l1, l2 = _advance(log, own, q, min(r - lag, o), l0, l1, l2, kw, floor)
    qm, m0, m1, m2 = _advance(log, own, qm, min(r - lag - 1, o), m0, m1, m2, kw, floor)
    x[k] = keep * l0 + mix * m0 - h0
    x[k + 1] = keep * l1 + mix * m1 - h1
    x[k + 2] = keep * l2 + mix * m2 - h2
    # per grip: e(r) stays, ė is replaced by the device's velocity of e over vwin rows
    for g in range(n_grip):
        base = k + 3 + 6 * g
        for i in range(3):
            eb = x[k + 3 + n_arm + 6 * g + i] if back > j else 0.0
            x[base + 3 + i] = (x[base + i] - eb) / (vwin * dt)
    return k + 3 + n_arm
