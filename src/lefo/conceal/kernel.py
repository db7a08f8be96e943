"""The concealer protocol: one compiled form of every concealment method, used by the
closed-loop simulator, the replay with an information boundary, and the streaming receiver.

A receiver keeps two ring buffers of ``RING`` rows × 9 features, indexed by ``row % RING``:

- ``own``: its own side's rows (always local; in replay some features may be hidden during a
  loss run, see :mod:`lefo.conceal.replay`);
- ``rem``: the remote side's rows as the receiver has them: the real sample where it
  arrived, else the value the receiver concealed with.

A method is a :class:`ConcealKernel`: an integer ``kind`` plus six flat arrays —
``ip`` (int64) and ``fp`` (float64) and ``wp`` (float32) parameters, fixed after fitting;
``st`` (float64) state, ``sw`` (float32) and ``si`` (int64) scratch, mutable. Three compiled
calls act on it, dispatched on ``kind`` (one branch per kind, each kind's code in its own
module):

- :func:`k_reset` — back to the initial state (a new stream);
- :func:`k_observe` — a real remote row ``j`` has just been stored in ``rem``; own rows up to
  ``o`` are stored (online models update here; stateless kinds do nothing);
- :func:`k_predict` — write into ``out`` (9,) the concealment of remote row ``r`` (> ``j``),
  given real remote rows up to ``j`` (the newest real one is ``j``) and own rows up to ``o``.
  The horizon is ``r − j``. Nothing here allocates;
- :func:`k_link` — what the transport's acknowledgements say at this tick: ``behind`` = 1 when
  the remote receiver, as of ``heard`` (the newest slot heard from it), did not hold an update of
  this side's stream that it should have had by then (a loss in the other direction: the remote
  side is concealing this side's stream), and ``acked`` the newest update of this side's
  stream it held then (the slot of that update; −1: none yet). Called by the closed loop's receivers before each
  ``k_observe`` / ``k_predict``; a replay has no transport and never calls it (0);
- :func:`k_sent` — this side's co-located sender has just sent own row ``t`` in a data packet
  (a deadband update or a re-send; each carries its slot's row). Called by both sides of the
  closed loop after each data packet, before the next tick's receiver reads row ``t``, and by
  :meth:`lefo.realtime.streaming.StreamingPredictor.mark_sent`. The robot side's replica of the
  operator's displayed force reads it (:mod:`lefo.conceal.k_replica`), and ``mirror``'s replica
  of the robot's goal (:mod:`lefo.conceal.k_mirror`). Where no sender calls it (a replay, a
  streaming receiver never told), they copy the sender's deadband rule instead, which misses
  the transport's re-sends;
- :func:`k_suspect` — the receiver is current on remote row ``t`` (just observed), but the kind
  may judge that the remote side sent an update in a slot not heard yet (late or lost; no packet
  has said so): True, with a concealment of row ``t`` in ``out``, which the receiver shows
  instead of the held row (``rem`` keeps the real row). Called by the closed loop's receivers
  after each ``k_observe``; only ``mirror`` judges (:func:`lefo.conceal.k_mirror.mirror_suspect`),
  from the newest slot heard that ``k_link`` gave it.

Callers guarantee ``r − j < RING − window`` (a longer outage is concealed by holding the
receiver's previous concealment; see :data:`MAX_HORIZON`). Kinds are the integer constants
below; :data:`KIND_NAMES` names them. ``fp`` of every kind starts with the :data:`ENVELOPE`
values of the guard, [lo (9,) ≤ 0 ≤ hi (9,) | vlo (9,) | vhi (9,)]: the concealment's change from
the newest real remote row ``j`` is clipped into [lo, hi], then its value into
[min(vlo, rem[j]), max(vhi, rem[j])] (−inf/inf where unguarded; :mod:`lefo.conceal.guard` sets the
changes from those the receiver met in training and the values of the force features from the
range the remote force took there). Both steps keep ``rem[j]``, so hold is never changed by the
guard; the change bound does not depend on where in the workspace the motion happens.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numba as nb
import numpy as np

from ..errors import ConfigError
from ..features import N_FEATURES

__all__ = ["RING", "MAX_HORIZON", "HOLD", "LINEAR", "LEAN", "DIRECT", "CONTACT", "REACH", "DIRECT_NET", "MIRROR", "KIND_NAMES", "ConcealKernel", "k_reset", "k_observe", "k_predict", "k_link", "k_sent", "k_suspect",
           "hold_kernel", "ENVELOPE", "guard_clip", "fill_run", "predict_direct_or_hold"]

#: Rows each ring buffer keeps (a power of two).
RING = 512
#: The longest horizon a kernel is asked for; beyond it the receiver holds its last concealment.
MAX_HORIZON = 256
#: Length of the guard prefix of every kernel's ``fp``: lo (9,), hi (9,) of the change from rem[j],
#: then vlo (9,), vhi (9,) of the value.
ENVELOPE = 4 * N_FEATURES

# ---- kinds (one per compiled implementation) -----------------------------------------------
HOLD = 0
LINEAR = 1  # k_linear.py: an affine one-step predictor on both windows, rolled forward
LEAN = 2  # k_lean.py: LeFo's network on the lean kernel, rolled forward
# predict's kinds (20 …): each kind's code in lefo/conceal/k_<name>.py
DIRECT = 20  # direct multi-step ridge (lefo.predictors.direct)
CONTACT = 21  # operator-side online contact model (lefo.predictors.contact)
REACH = 22  # robot-side minimum-jerk operator-motion model (lefo.predictors.reach)
DIRECT_NET = 30  # LeFo's networks with direct multi-horizon heads (lefo.predictors.direct_net)
# human side (40 …)
MIRROR = 40  # operator-side replica of the robot side (lefo.predictors.mirror)

KIND_NAMES: dict[int, str] = {HOLD: "hold", LINEAR: "linear", LEAN: "lean", DIRECT: "ridge-direct",
                              CONTACT: "contact", REACH: "reach",
                              DIRECT_NET: "direct-net", MIRROR: "mirror"}


@dataclass(frozen=True, eq=False)
class ConcealKernel:
    """One fitted concealer in its compiled form (see the module docstring)."""

    name: str
    side: str
    kind: int
    window: int                 # remote/own rows of history it reads behind j / o
    ip: np.ndarray = field(repr=False)
    fp: np.ndarray = field(repr=False)
    wp: np.ndarray = field(repr=False)
    st0: np.ndarray = field(repr=False)   # initial state (copied into st by a receiver)
    sw_size: int = 0
    si_size: int = 0

    def buffers(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Fresh (st, sw, si) for one receiver."""
        return (self.st0.copy(), np.zeros(max(self.sw_size, 1), dtype=np.float32),
                np.zeros(max(self.si_size, 1), dtype=np.int64))


def envelope_prefix(lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> np.ndarray:
    """(:data:`ENVELOPE`,) float64: the guard (unguarded where None). ``lo`` and ``hi`` are (9,),
    the lowest and highest change from the newest real remote row a concealment may make
    (lo ≤ 0 ≤ hi, so hold is always inside), or (18,): those, then the lowest and highest value
    (:func:`lefo.conceal.guard.guard_bounds`; a (9,) pair leaves the values unbounded)."""
    n = N_FEATURES
    out = np.empty(ENVELOPE)
    out[:n], out[n:2 * n], out[2 * n:3 * n], out[3 * n:] = -np.inf, np.inf, -np.inf, np.inf
    for name, given, change, value in (("lo", lo, slice(0, n), slice(2 * n, 3 * n)),
                                       ("hi", hi, slice(n, 2 * n), slice(3 * n, 4 * n))):
        if given is None:
            continue
        a = np.asarray(given, dtype=np.float64)
        if a.shape not in ((n,), (2 * n,)):
            raise ConfigError(f"a kernel's guard {name} must have shape ({n},) (changes) or ({2 * n},) "
                              f"(changes, then values); got {a.shape} (lefo.conceal.guard.guard_bounds gives them)")
        out[change] = a[:n]
        if a.shape == (2 * n,):
            out[value] = a[n:]
    if not (out[:n] <= 0.0).all() or not (out[n:2 * n] >= 0.0).all():
        raise ConfigError(f"a kernel's guard bounds the change from the newest real row: lo must be <= 0 <= hi "
                          f"for every feature; got lo {out[:n]!r}, hi {out[n:2 * n]!r} "
                          "(lefo.conceal.guard.guard_bounds gives them)")
    if np.isnan(out).any() or not (out[2 * n:3 * n] <= out[3 * n:]).all():
        raise ConfigError(f"a kernel's guard values must be numbers with vlo <= vhi; got vlo {out[2 * n:3 * n]!r}, "
                          f"vhi {out[3 * n:]!r} (lefo.conceal.guard.guard_bounds gives them)")
    return out


def hold_kernel(side: str, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
    """Zero-order hold: the newest real remote row."""
    return ConcealKernel(name="hold", side=side, kind=HOLD, window=1, ip=np.zeros(1, dtype=np.int64),
                         fp=envelope_prefix(lo, hi), wp=np.zeros(1, dtype=np.float32), st0=np.zeros(1))


# ---- the dispatch ----------------------------------------------------------------------------
# each kind's compiled code: the kind modules import the definitions above, so they are imported
# as modules at the end of this file (numba resolves ``module.function`` when it compiles the
# dispatch, at first call; a kind module that imports the simulator, which imports this dispatch,
# then finds it defined)


@nb.njit(cache=True, nogil=True)
def fill_run(rem, a, t):  # pragma: no cover - compiled
    """A loss run ended: real row ``t`` is in the ring after real row ``a``. The rows a+1 … t−1,
    its concealment, become the straight line from row a to row t in ``rem`` — what the windows of
    later concealments read of the run, as a receiver that knows both ends would fill it (the
    concealment shown at the time is not changed: it was used). Nothing when the run outlasted the
    ring (row a is gone). Every receiver calls it when a run ends (the simulator's loop, the replay,
    the reference driver, the streaming receiver)."""
    ring = rem.shape[0]
    n = t - a
    if n < 2 or n >= ring:
        return
    ia, it = a % ring, t % ring
    for q in range(a + 1, t):
        w = (q - a) / n
        iq = q % ring
        for f in range(rem.shape[1]):
            rem[iq, f] = (1.0 - w) * rem[ia, f] + w * rem[it, f]


@nb.njit(cache=True, nogil=True)
def guard_clip(fp, rem, j, out):  # pragma: no cover - compiled
    """Clip the change of ``out`` from the newest real remote row ``j`` into the guard's
    [lo, hi], then its value into [min(vlo, rem[j]), max(vhi, rem[j])] (fp[0:ENVELOPE])."""
    jj = j % rem.shape[0]
    for f in range(out.shape[0]):
        base = rem[jj, f]
        v = base + min(max(out[f] - base, fp[f]), fp[N_FEATURES + f])
        vlo = min(fp[2 * N_FEATURES + f], base)
        vhi = max(fp[3 * N_FEATURES + f], base)
        out[f] = min(max(v, vlo), vhi)


@nb.njit(cache=True, nogil=True)
def k_reset(kind, ip, fp, wp, st, sw, si):  # pragma: no cover - compiled
    """Initial state of ``kind`` (stateless kinds: nothing)."""
    if kind == LINEAR:
        k_linear.lin_reset(ip, fp, st)
    elif kind == LEAN:
        k_lean.lean_reset(ip, fp, wp, st)
    elif kind == CONTACT:
        k_contact.contact_reset(fp, st)
    elif kind == REACH:
        k_reach.reach_reset(ip, st)
    elif kind == DIRECT:
        k_direct.direct_reset(ip, st)
    elif kind == DIRECT_NET:
        k_dnet.dnet_reset(ip, st)
    elif kind == MIRROR:
        k_mirror.mirror_reset(ip, fp, st)


@nb.njit(cache=True, nogil=True)
def k_observe(kind, ip, fp, wp, st, sw, si, own, rem, j, o):  # pragma: no cover - compiled
    """A real remote row ``j`` arrived (own rows ≤ ``o`` stored)."""
    if kind == DIRECT:
        k_direct.direct_observe(ip, fp, st, own, rem, j, o)
    elif kind == CONTACT:
        k_contact.contact_observe(ip, fp, st, own, rem, j, o)
    elif kind == DIRECT_NET:
        k_dnet.dnet_observe(st)
    elif kind == MIRROR:
        k_mirror.mirror_observe(ip, fp, st, own, rem, j, o)


@nb.njit(cache=True, nogil=True)
def k_link(kind, ip, fp, wp, st, sw, si, behind, heard, acked):  # pragma: no cover - compiled
    """The transport's word on the other direction (see the module docstring); kinds that do not
    use it do nothing."""
    if kind == MIRROR:
        k_mirror.mirror_link(ip, st, behind, heard, acked)


@nb.njit(cache=True, nogil=True)
def k_sent(kind, ip, fp, wp, st, sw, si, t):  # pragma: no cover - compiled
    """This side's co-located sender sent own row ``t`` in a data packet (see the module
    docstring); kinds that do not use it do nothing."""
    if kind == DIRECT:
        k_direct.direct_sent(ip, st, t)
    elif kind == REACH:
        k_reach.reach_sent(ip, st, t)
    elif kind == DIRECT_NET:
        k_dnet.dnet_sent(ip, st, t)
    elif kind == MIRROR:
        k_mirror.mirror_sent(st, t)


@nb.njit(cache=True, nogil=True)
def k_suspect(kind, ip, fp, wp, st, sw, si, own, rem, t, out):  # pragma: no cover - compiled
    """The receiver is current on remote row ``t`` (just observed): True, with a concealment of
    row ``t`` in ``out``, where the kind judges that an update the remote side sent has not arrived
    yet (late or lost; no packet has said so); kinds that cannot judge it return False."""
    if kind == MIRROR:
        if k_mirror.mirror_suspect(ip, fp, st, own, rem, t, out):
            guard_clip(fp, rem, t - 1, out)
            return True
    return False


@nb.njit(cache=True, nogil=True)
def k_predict(kind, ip, fp, wp, st, sw, si, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """The concealment of remote row ``r`` from real remote rows ≤ ``j`` and own rows ≤ ``o``."""
    if kind == LINEAR:
        k_linear.lin_predict(ip, fp, st, own, rem, j, o, r, out)
        return
    if kind == LEAN:
        k_lean.lean_predict(ip, fp, wp, st, sw, si, own, rem, j, o, r, out)
        return
    if kind == CONTACT:
        k_contact.contact_predict(ip, fp, st, own, rem, j, o, r, out)
        guard_clip(fp, rem, j, out)
        return
    if kind == DIRECT_NET:
        k_dnet.dnet_predict(ip, fp, wp, st, sw, own, rem, j, o, r, out)
        guard_clip(fp, rem, j, out)
        return
    if kind == MIRROR:
        k_mirror.mirror_predict(ip, fp, st, own, rem, j, o, r, out)
        guard_clip(fp, rem, j, out)
        return
    predict_direct_or_hold(kind, ip, fp, st, own, rem, j, o, r, out)


@nb.njit(cache=True, nogil=True)
def predict_direct_or_hold(kind, ip, fp, st, own, rem, j, o, r, out):  # pragma: no cover - compiled
    """:func:`k_predict` for DIRECT and REACH, and HOLD for every other kind (the fallback: no
    change, inside any guard); ``mirror``'s copy of the robot's kernel runs it too
    (:mod:`lefo.conceal.k_shadow`), which cannot call k_predict (it is called from it)."""
    if kind == DIRECT:
        if k_direct.direct_predict(ip, fp, own, rem, j, o, r, st, out) == 0:
            k_direct.direct_gate(st, rem, j, out)
        guard_clip(fp, rem, j, out)
        return
    if kind == REACH:
        k_reach.reach_predict(ip, fp, st, own, rem, j, o, r, out)
        guard_clip(fp, rem, j, out)
        return
    jj = j % RING
    for f in range(out.shape[0]):
        out[f] = rem[jj, f]


from . import k_contact, k_direct, k_dnet, k_lean, k_linear, k_mirror, k_reach  # noqa: E402
