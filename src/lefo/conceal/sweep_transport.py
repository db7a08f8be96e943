"""The transports of the concealment sweep (issue 15): packet rates, phantoms, the force felt.

Read from the loop rows of a closed-loop :class:`~lefo.conceal.sweep.SweepResult` (columns
``transport.<direction>.<counter>`` from :func:`lefo.network.transport.direction_stats`):

- packets per direction against the plain deadband's in the same cell and against sending
  every sample (one packet per tick, the deadband's reason to exist);
- the longest phantom (a receiver showing a value the sender's deadband would have corrected),
  the largest over runs;
- the force the operator felt against the loss-free run, with hold and with each method.

:func:`transport_goal_lines` prints issue 15's goals for a chosen default scheme at 10 % loss:
phantom ≤ 20 ms, packets ≤ 1.10 × plain, and the felt force with the default + hold below plain
+ hold at the longest burst.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..features import GROUPS, SIDES
from .sweep import BASELINE, SweepResult
from .sweep_tables import Goal, Grid, best_method, mean_over_sources

__all__ = ["transport_table", "tradeoff_table", "KINDS", "transport_goal_lines", "transport_goals", "TRANSPORT_NOTE", "PHANTOM_GOAL_MS", "PACKET_GOAL", "DIRECTIONS"]

DIRECTIONS = ("forward", "backward")
PHANTOM_GOAL_MS = 20.0
PACKET_GOAL = 1.10
_RATE = 0.10


def _has(result: SweepResult) -> bool:
    return any(f"transport.{d}.packets" in r for r in result.loops for d in DIRECTIONS)


def _packets(result: SweepResult, transport: str, rate: float, burst: float, method: str = BASELINE,
             counter: str = "packets") -> float:
    """Packets per tick of one direction (both directions pooled; 1.0 = every sample sent), mean over
    runs (``counter``: ``packets``, every packet; ``data_packets``, those carrying a sample; or one
    kind of :data:`KINDS`)."""
    vals = []
    for r in result.loops:
        if (r["transport"], r["rate"], r["burst"], r["method"]) == (transport, rate, burst, method):
            sent = sum(float(r.get(f"transport.{d}.{counter}", math.nan)) for d in DIRECTIONS)
            ticks = sum(float(r.get(f"transport.{d}.ticks", math.nan)) for d in DIRECTIONS)
            vals.append(sent / ticks if ticks else math.nan)
    return float(np.nanmean(vals)) if vals and not all(math.isnan(v) for v in vals) else math.nan


def _phantom_max(result: SweepResult, transport: str, rate: float, burst: float, method: str | None = None) -> float:
    vals = [float(r.get(f"transport.{d}.phantom_max_ms", math.nan)) for r in result.loops for d in DIRECTIONS
            if (r["transport"], r["rate"], r["burst"]) == (transport, rate, burst)
            and (method is None or r["method"] == method)]
    vals = [v for v in vals if not math.isnan(v)]
    return max(vals) if vals else math.nan


#: Packet kinds of :func:`lefo.network.transport.direction_stats` in the transport table.
KINDS = (("deadband_updates", "updates"), ("resends", "re-sends"), ("keepalives", "keep-alives"), ("acks", "acks"))

#: What :func:`transport_table`'s columns mean.
TRANSPORT_NOTE = ("packets per second of both directions (1 kHz each way: 2000 /s = every sample sent), by kind: "
                  "deadband updates, re-sends (refresh, receiver-model, unacknowledged), header-only keep-alives and "
                  "acknowledgement headers; / plain: all packets over the plain deadband's in the same cells; "
                  "phantom: the longest time a receiver showed a value the sender's deadband would have corrected, "
                  "worst run of any method; felt force: RMSE of the operator's force against the loss-free run of "
                  "the same transport, N, mean over sources")


def transport_table(result: SweepResult, rate: float = _RATE) -> Grid | None:
    """Transport × mean burst at ``rate``; None when the runs carry no transport counters."""
    if not _has(result):
        return None
    cfg = result.config
    plain = "plain" if "plain" in cfg.transports else None
    methods = [m for m in cfg.methods if m != BASELINE]
    header = ["transport", "burst", *(f"{label} /s" for _, label in KINDS), "all /s", "/ plain", "/ every sample",
              "data / plain", "phantom max (ms)", "felt force, hold (N)", *(f"felt force, {m} (N)" for m in methods)]
    body = []
    for tr in cfg.transports:
        for b in cfg.bursts:
            # _packets: per tick of one direction (1.0 = every sample); both directions at 1 kHz
            per_s = [2e3 * _packets(result, tr, rate, b, counter=c) for c, _ in KINDS]
            pk = _packets(result, tr, rate, b)
            base = _packets(result, plain, rate, b) if plain else math.nan
            felt = [mean_over_sources(result.loops, "felt_force_rmse_n", method=m, transport=tr, rate=rate, burst=b)[0]
                    for m in (BASELINE, *methods)]
            data = _packets(result, tr, rate, b, counter="data_packets")
            data_base = _packets(result, plain, rate, b, counter="data_packets") if plain else math.nan
            body.append([tr, f"{b:g}", *(f"{v:.1f}" for v in per_s), f"{2e3 * pk:.1f}",
                         f"{pk / base if base else math.nan:.3f}", f"{pk:.3f}",
                         f"{data / data_base if data_base else math.nan:.3f}",
                         f"{_phantom_max(result, tr, rate, b):.0f}", *(f"{v:.3f}" for v in felt)])
    return header, body


def tradeoff_table(result: SweepResult, rate: float = _RATE) -> Grid | None:
    """Transport × mean burst at ``rate``: what each transport buys and costs — packets over plain's,
    the longest phantom, the force felt with hold over plain + hold's, and per side the best
    concealer's RMSE over hold's in the same transport (p / v / f, mean over sources)."""
    if not _has(result) or "plain" not in result.config.transports:
        return None
    cfg = result.config
    header = ["transport", "burst", "packets / plain", "phantom max (ms)", "felt force, hold / plain + hold",
              *(f"{side} side: best / hold, p / v / f" for side in SIDES)]
    body = []
    for tr in cfg.transports:
        best = {side: best_method(result, side, tr) for side in SIDES}
        for b in cfg.bursts:
            sel = dict(method=BASELINE, rate=rate, burst=b)
            felt = mean_over_sources(result.loops, "felt_force_rmse_n", transport=tr, **sel)[0]
            felt_plain = mean_over_sources(result.loops, "felt_force_rmse_n", transport="plain", **sel)[0]
            cells = []
            for side in SIDES:
                m = best[side]
                vals = [mean_over_sources(result.rows, f"ratio_{g}", method=m, side=side, rate=rate, burst=b,
                                          transport=tr)[0] for g in GROUPS] if m else []
                cells.append(f"{m}: " + " / ".join(f"{v:.2f}" for v in vals) if m else "–")
            body.append([tr, f"{b:g}", f"{_packets(result, tr, rate, b) / _packets(result, 'plain', rate, b):.3f}",
                         f"{_phantom_max(result, tr, rate, b):.0f}", f"{felt / felt_plain if felt_plain else math.nan:.3f}",
                         *cells])
    return header, body


def transport_goals(result: SweepResult, default: str, rate: float = _RATE) -> list[Goal]:
    """Issue 15's goals for the transport ``default`` (none without transport counters)."""
    cfg = result.config
    if not _has(result) or default not in cfg.transports or rate not in cfg.rates:
        return []
    goals: list[Goal] = []
    for b in cfg.bursts:
        ph = _phantom_max(result, default, rate, b)
        goals.append(Goal(f"transport {default}, {rate:.0%} loss, burst {b:g}: longest phantom (ms, worst run, "
                          f"any method) <= {PHANTOM_GOAL_MS:g}", ph, ph <= PHANTOM_GOAL_MS))
    if "plain" in cfg.transports:
        for b in cfg.bursts:
            for counter, what in (("packets", "packets (headers included)"), ("data_packets", "data packets")):
                ratio = (_packets(result, default, rate, b, counter=counter)
                         / _packets(result, "plain", rate, b, counter=counter))
                goals.append(Goal(f"transport {default}, burst {b:g}: {what} / plain deadband's <= {PACKET_GOAL:g}",
                                  ratio, ratio <= PACKET_GOAL))
        b = max(cfg.bursts)
        sel: dict[str, Any] = dict(method=BASELINE, rate=rate, burst=b)
        mine = mean_over_sources(result.loops, "felt_force_rmse_n", transport=default, **sel)[0]
        plain = mean_over_sources(result.loops, "felt_force_rmse_n", transport="plain", **sel)[0]
        goals.append(Goal(f"burst {b:g}, hold: felt force with {default} / with plain ({plain:.3f} N) < 1",
                          mine / plain if plain else math.nan, mine < plain))
    return goals


def transport_goal_lines(result: SweepResult, default: str, rate: float = _RATE) -> list[str]:
    """:func:`transport_goals` as PASS / FAIL lines."""
    return ["  " + g.line() for g in transport_goals(result, default, rate)]
