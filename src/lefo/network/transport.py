"""A deadband transport that knows what it missed: sequence numbers, keep-alives, update indices,
and loss-resilient senders.

Every tick is a packet slot: the packet a sender puts on the wire at tick t has sequence number t
(the slot), so the channel's schedule (:mod:`lefo.network.channel`, drawn per slot) decides its
fate whatever it carries. A packet is one of

- ``DATA`` — a new update: the sender's row t (its deadband fired);
- ``RESEND`` — also a new update with the sender's row t, sent because the scheme re-sends (the
  deadband alone would have stayed silent);
- ``KEEPALIVE`` / ``ACK`` — header only: sequence number, the sender's newest update index and
  the newest update it holds from the other direction (the acknowledgement).

Every packet's header carries the sender's newest update index ``u`` (the slot of its newest
``DATA``/``RESEND``) and the newest update index the sending side holds of the *other*
direction. A receiver holding update ``h`` therefore knows its value is

- **current** — nothing says otherwise;
- **stale** (maybe still valid) — no packet heard for longer than the keep-alive interval plus
  the channel's slack (only with keep-alives: without them silence is the deadband's normal state);
- **superseded** — a header announced ``u > h``: an update was lost;

and conceals in the last two cases (:mod:`lefo.sim.loop`).

Senders (``TransportConfig.scheme``):

- ``plain`` — the Weber deadband (today's; a lost update is never re-sent);
- ``refresh`` — also re-send the current row when ``refresh_ms`` passed without an update;
- ``model`` — a model of the receiver on the sender side, without acknowledgements: an update
  that is followed by deadband silence is what the receiver keeps showing if it was lost, so the
  sender re-sends the current row ``copies`` times after ``gap_ms``, 2·``gap_ms``, 4·``gap_ms`` …
  of silence (spread out so that one loss burst does not take them all); a deadband update starts
  the count again;
- ``ack`` — re-send the current row every ``ack_timeout_ms`` until the receiver acknowledges the
  newest update (acknowledgements ride in every reverse packet; a receiver that got an update and
  has nothing to send sends an ``ACK`` header), at the cost of a round trip.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from numba import njit
from scipy import stats

from lefo.errors import ConfigError

__all__ = ["SCHEMES", "NONE", "DATA", "RESEND", "KEEPALIVE", "ACK", "CURRENT", "STALE", "SUPERSEDED",
           "TransportConfig", "tx_decide", "tx_header", "rx_packet", "rx_state", "TP_SIZE", "S_ACKED", "R_HEARD",
           "slack_ticks", "SLACK_TAIL", "direction_stats", "phantom_ticks"]

SCHEMES: tuple[str, ...] = ("plain", "refresh", "model", "ack")
# packet kinds of a slot
NONE, DATA, RESEND, KEEPALIVE, ACK = 0, 1, 2, 3, 4
# receiver states of a tick
CURRENT, STALE, SUPERSEDED = 0, 1, 2
# layout of the int64 parameter vector the loop reads (all in ticks)
_SCHEME, _KEEPALIVE, _REFRESH, _GAP, _COPIES, _TIMEOUT, _ACKDELAY = 0, 1, 2, 3, 4, 5, 6
TP_SIZE = 7
# sender state (int64): newest update u, last packet slot, newest ack received, re-sends in a row
S_U, S_LAST, S_ACKED, S_RUN = 0, 1, 2, 3
# receiver state (int64): held update h, newest update announced, newest slot heard, the tick
# + 1 since which an acknowledgement is due (0: none)
R_HELD, R_NEWEST, R_HEARD, R_ACKDUE = 0, 1, 2, 3


@dataclass(frozen=True)
class TransportConfig:
    """The transport of both directions (times in ms at the 1 ms tick).

    scheme: one of ``SCHEMES``.
    keepalive_ms: send a header-only keep-alive when nothing was sent for this long; 0 = never
        (then a receiver cannot tell a lost packet from deadband silence).
    refresh_ms: ``refresh``: re-send the current row after this long without an update.
    gap_ms, copies: ``model``: the first re-send after ``gap_ms`` of silence, each next one after
        twice the previous gap, ``copies`` of them.
    ack_timeout_ms: ``ack``: re-send when the newest update is unacknowledged this long.
    ack_delay_ms: ``ack``: a receiver with an acknowledgement due sends it in its side's next
        packet, or in an ``ACK`` header once this long passed without one (0: at once).
    """

    scheme: str = "plain"
    keepalive_ms: int = 0
    refresh_ms: int = 20
    gap_ms: int = 4
    copies: int = 3
    ack_timeout_ms: int = 5
    ack_delay_ms: int = 2

    def __post_init__(self) -> None:
        if self.scheme not in SCHEMES:
            raise ConfigError(f"TransportConfig.scheme must be one of {', '.join(SCHEMES)}; got {self.scheme!r}")
        for name in ("keepalive_ms", "refresh_ms", "gap_ms", "copies", "ack_timeout_ms", "ack_delay_ms"):
            v = getattr(self, name)
            low = 0 if name in ("keepalive_ms", "ack_delay_ms") else 1
            if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < low:
                raise ConfigError(f"TransportConfig.{name} must be an integer >= {low} (ms); got {v!r}")
            object.__setattr__(self, name, int(v))

    @classmethod
    def parse(cls, text: str) -> "TransportConfig":
        """``"ack"``, ``"refresh:refresh_ms=10,keepalive_ms=5"`` … (the CLI's ``--transport``)."""
        scheme, _, rest = str(text).partition(":")
        fields = {f.name for f in dataclasses.fields(cls)} - {"scheme"}
        kw: dict[str, Any] = {}
        for item in filter(None, rest.split(",")):
            key, eq, value = item.partition("=")
            if key.strip() not in fields or not eq:
                raise ConfigError(f"--transport {text!r}: expected scheme[:key=ms,...] with keys "
                                  f"{', '.join(sorted(fields))}; got {item!r}")
            try:
                kw[key.strip()] = int(value)
            except ValueError:
                raise ConfigError(f"--transport {text!r}: {key} must be an integer; got {value!r}") from None
        return cls(scheme=scheme.strip(), **kw)

    def vector(self) -> np.ndarray:
        """The int64 parameters the jitted loop reads (ticks of 1 ms)."""
        tp = np.zeros(TP_SIZE, dtype=np.int64)
        tp[_SCHEME] = SCHEMES.index(self.scheme)
        tp[_KEEPALIVE], tp[_REFRESH], tp[_GAP] = self.keepalive_ms, self.refresh_ms, self.gap_ms
        tp[_COPIES], tp[_TIMEOUT], tp[_ACKDELAY] = self.copies, self.ack_timeout_ms, self.ack_delay_ms
        return tp

    @property
    def spec(self) -> str:
        """The text :meth:`parse` reads back into this config: the scheme and every non-default field."""
        base = TransportConfig()
        extra = [f"{f.name}={getattr(self, f.name)}" for f in dataclasses.fields(self)
                 if f.name != "scheme" and getattr(self, f.name) != getattr(base, f.name)]
        return self.scheme + (":" + ",".join(extra) if extra else "")

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


#: Tail probability at which an unbounded jitter (normal, pareto) is cut for :func:`slack_ticks`.
SLACK_TAIL = 1e-4


def slack_ticks(delay_ms: float, jitter_ms: float, jitter: str, pareto_shape: float = 3.0,
                dt_ms: float = 1.0) -> int:
    """Ticks of silence beyond the keep-alive interval after which the next packet is late.

    A packet of slot s arrives at ``s + round_half_up((delay + jitter) / dt)`` (:mod:`lefo.network.channel`),
    so at most L ticks after its slot, L the largest such offset. A receiver whose newest heard slot
    is s expects slot s + K (K the keep-alive interval) by tick s + K + L: silence at that tick is a
    loss, so the receiver turns stale once ``t − s > K + slack`` with slack = L − 1. For uniform
    jitter (support [0, 2·mean)) the bound is exact: no current value is ever called stale. The
    normal and pareto jitters are unbounded; they are cut at the 1 − ``SLACK_TAIL`` quantile, so a
    packet later than that (one in 10 000) is concealed for the ticks it is late.
    """
    if jitter_ms <= 0.0:
        extra = 0.0
    elif jitter == "uniform":
        extra = 2.0 * jitter_ms
    elif jitter == "normal":  # half-normal with mean jitter_ms: σ = mean·√(π/2)
        extra = float(stats.halfnorm.ppf(1.0 - SLACK_TAIL, scale=jitter_ms * math.sqrt(math.pi / 2.0)))
    else:  # Lomax(α, scale λ = mean·(α − 1))
        extra = float(stats.lomax.ppf(1.0 - SLACK_TAIL, pareto_shape, scale=jitter_ms * (pareto_shape - 1.0)))
    largest = int(math.floor((delay_ms + extra) / dt_ms + 0.5))
    return max(largest - 1, 0)


# ---- the jitted state machines -----------------------------------------------------------------
@njit(cache=True, nogil=True)
def tx_decide(t, trigger, tp, ss):  # pragma: no cover - compiled
    """The sender's data decision at slot t (NONE, DATA or RESEND); updates ``ss``."""
    scheme = tp[_SCHEME]
    since = t - ss[S_U]
    kind = NONE
    if trigger:
        kind = DATA
        ss[S_RUN] = 0
    elif scheme == 1:
        if since >= tp[_REFRESH]:
            kind = RESEND
    elif scheme == 2:
        if ss[S_RUN] < tp[_COPIES] and since >= (tp[_GAP] << ss[S_RUN]):
            kind = RESEND
            ss[S_RUN] += 1
    elif scheme == 3:
        if ss[S_ACKED] < ss[S_U] and since >= tp[_TIMEOUT]:
            kind = RESEND
    if kind != NONE:
        ss[S_U] = t
    return kind


@njit(cache=True, nogil=True)
def tx_header(t, kind, tp, ss, rs):  # pragma: no cover - compiled
    """With no data at slot t: a header-only packet (ACK, KEEPALIVE) or NONE; records the slot."""
    if kind == NONE:
        if tp[_SCHEME] == 3 and rs[R_ACKDUE] != 0 and t + 1 - rs[R_ACKDUE] >= tp[_ACKDELAY]:
            kind = ACK
        elif tp[_KEEPALIVE] > 0 and t - ss[S_LAST] >= tp[_KEEPALIVE]:
            kind = KEEPALIVE
    if kind != NONE:
        ss[S_LAST] = t
        rs[R_ACKDUE] = 0  # every packet carries the acknowledgement
    return kind


@njit(cache=True, nogil=True)
def rx_packet(t, j, kinds, upd, acks, rs, ss_back):  # pragma: no cover - compiled
    """Slot j arrived at tick t; return True when it is a newer update to hold (the caller copies row j).

    ``rs`` is this direction's receiver, ``ss_back`` the co-located sender of the other direction
    (it learns the acknowledgement ``acks[j]``)."""
    kind = kinds[j]
    if kind == NONE:
        return False
    if j > rs[R_HEARD]:
        rs[R_HEARD] = j
    if upd[j] > rs[R_NEWEST]:
        rs[R_NEWEST] = upd[j]
    if acks[j] > ss_back[S_ACKED]:
        ss_back[S_ACKED] = acks[j]
    if (kind == DATA or kind == RESEND) and j > rs[R_HELD]:
        rs[R_HELD] = j
        if rs[R_ACKDUE] == 0:
            rs[R_ACKDUE] = t + 1
        return True
    return False


@njit(cache=True, nogil=True)
def rx_state(t, tp, slack, rs):  # pragma: no cover - compiled
    """CURRENT, STALE or SUPERSEDED: what the receiver knows about its held value at tick t."""
    if rs[R_NEWEST] > rs[R_HELD]:
        return SUPERSEDED
    if tp[_KEEPALIVE] > 0 and t - rs[R_HEARD] > tp[_KEEPALIVE] + slack:
        return STALE
    return CURRENT


# ---- after the run ------------------------------------------------------------------------------
def phantom_ticks(wrong: np.ndarray, up: np.ndarray) -> np.ndarray:
    """Lengths (ticks) of the phantoms: in each run of ``wrong`` ticks (the receiver shows a value
    the sender's deadband would correct), the ticks at which the channel was up (a packet sent in
    that slot would have arrived). While the channel is down no sender can correct anything, so a
    loss burst itself does not count; a sender that never re-sends lets the phantom run on."""
    w = np.asarray(wrong, dtype=np.bool_)
    if not w.any():
        return np.zeros(0, dtype=np.int64)
    idx = np.arange(w.size)
    starts = np.flatnonzero(w & ~np.r_[False, w[:-1]])
    run_id = np.searchsorted(starts, idx, side="right") - 1
    counts = np.bincount(run_id[w & np.asarray(up, dtype=np.bool_)], minlength=starts.size)
    return counts.astype(np.int64)


def direction_stats(kinds: np.ndarray, arrival: np.ndarray, wrong: np.ndarray,
                    config: TransportConfig) -> dict[str, Any]:
    """Packet counts and phantom lengths (ms at the 1 ms tick) of one direction (JSON-able)."""
    sent = kinds != NONE
    lost = sent & (arrival < 0)
    phantoms = phantom_ticks(wrong, arrival >= 0)
    n = kinds.size
    data = int(np.count_nonzero((kinds == DATA) | (kinds == RESEND)))
    return {
        "scheme": config.scheme,
        "ticks": int(n),
        "data_packets": data,
        "deadband_updates": int(np.count_nonzero(kinds == DATA)),
        "resends": int(np.count_nonzero(kinds == RESEND)),
        "keepalives": int(np.count_nonzero(kinds == KEEPALIVE)),
        "acks": int(np.count_nonzero(kinds == ACK)),
        "packets": int(np.count_nonzero(sent)),
        "lost": int(np.count_nonzero(lost)),
        "data_rate_per_s": 1000.0 * data / max(n, 1),
        "phantom_max_ms": float(phantoms.max()) if phantoms.size else 0.0,
        "phantom_count": int(phantoms.size),
        "phantom_total_ms": float(phantoms.sum()),
    }
