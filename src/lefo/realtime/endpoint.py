"""One endpoint of a live session: a process that ticks at 1 kHz and exchanges UDP datagrams.

Run as ``python -m lefo.realtime.endpoint CONFIG.json`` (the session in
:mod:`lefo.realtime.teleop` starts two; on two hosts, run one on each with the same
``session_id`` and key). The config is one :class:`EndpointConfig` (unknown fields are
refused). Protocol on its standard streams: it binds its socket (port 0: the system picks),
prints ``READY <port>``, waits (at most ``ready_timeout_s``) for
``GO <peer_host> <peer_port> <t0_ns>``, runs, writes its report, prints ``DONE``.

What it computes per tick is its side (:mod:`lefo.realtime.sides`): in ``closed-loop`` mode the
simulator's operator or remote half of the loop, in ``replay`` mode a recorded side behind the
information boundary; both through the deadband transport (:mod:`lefo.network.transport`) and one
concealer kernel, read from the kernel file the session wrote (:mod:`lefo.realtime.kernel_file`).

Authentication: every datagram carries the session id, a datagram counter and an
HMAC-SHA-256 tag under the session key (:mod:`lefo.realtime.packet`). A datagram with a bad
tag, another session's id, a counter already seen (a replay), or — once the first authentic
datagram has pinned the peer's address — another source address is counted under
``rejected`` and never used. Without a key the endpoint binds only a loopback address.

Per tick k (deadline t0 + offset + k·period on the machine-wide monotonic clock that
``time.perf_counter_ns`` reads, so both processes share the schedule; the remote ticks half a
period after the operator):

1. every datagram waiting on the socket is checked (malformed, unauthenticated, replayed,
   wrong-session, wrong-source, wrong-side, duplicate, stale packets are counted and dropped) and
   goes through the ingress impairment stage: the incoming direction's seeded channel schedule,
   the simulator's own (:meth:`lefo.network.Channel.schedule`), drops the slots it loses and holds
   the others until their arrival tick (so the emulated delay includes the real transit); a slot
   that comes in after that tick (a process woken late) is handed on at once and counted ``late``:
   the session then departs from the simulator's schedule;
2. the slots due at tick k reach the side's receiver, and the side's tick k runs
   (:meth:`lefo.realtime.sides.Side.tick`: the transport's receiver, the held or concealed remote
   row, this side's row k, slot k's header) — the receive path, timed;
3. slot k's packet goes out if the transport sends one (data, re-send, keep-alive or
   acknowledgement; a copy too where the outgoing channel's seeded duplicate stream says so).

Pacing: sleep until ``spin_us`` before the deadline, then busy-wait. A tick whose work ends after
the next tick's deadline missed its deadline. The loop allocates no arrays and the garbage
collector is off while it runs. SIGTERM / SIGINT end the loop at the next tick; the endpoint then
says BYE to its peer and writes its report. Every wait has a timeout.
"""

from __future__ import annotations

import gc
import json
import os
import select
import signal
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..errors import ConfigError, LefoError
from ..network import Channel, arrival_table
from ..network.transport import ACK, DATA, KEEPALIVE, NONE, RESEND, TransportConfig
from . import packet as pk
from ._files import write_json, write_npy
from .endpoint_config import MODES, EndpointConfig, is_loopback, read_inputs
from .kernel_file import load_kernel
from .link import Link
from .sides import ClosedSide, ReplaySide, Side

__all__ = ["EndpointConfig", "run_endpoint", "main", "is_loopback", "MODES", "read_inputs"]

class _Stop:
    """Set by SIGTERM / SIGINT; checked once per tick."""

    def __init__(self) -> None:
        self.signal = 0

    def __call__(self, signum: int, frame: Any) -> None:
        self.signal = signum


@dataclass
class _Record:
    """What the loop writes per tick (preallocated)."""

    n_ticks: int

    def __post_init__(self) -> None:
        self.tick_ns = np.zeros(self.n_ticks, dtype=np.int64)     # the side's tick: the receive path
        self.compute_ns = np.zeros(self.n_ticks, dtype=np.int64)  # deadline → end of the tick's work
        self.cpu_ns = np.zeros(self.n_ticks, dtype=np.int64)      # CPU time of that work
        self.sent = np.zeros(5, dtype=np.int64)                   # datagrams by transport kind (index = kind)
        self.duplicated = self.missed = self.ticks_run = self.dropped = 0
        self.first_late_due = -1  # the earliest scheduled tick of a packet handed on after it
        self.peer_bye_tick = self.last_rx_tick = -1
        self.longest_silence = 0


def _handshake(link: Link, cfg: EndpointConfig, ready_out: TextIO, go_in: TextIO) -> int:
    """READY <port> → GO <peer_host> <peer_port> <t0_ns>; returns t0_ns."""
    print(f"READY {link.sock.getsockname()[1]}", file=ready_out, flush=True)
    ready, _, _ = select.select([go_in], [], [], cfg.ready_timeout_s)
    line = go_in.readline().split() if ready else []
    if len(line) != 4 or line[0] != "GO":
        raise ConfigError(f"{cfg.side} endpoint: no GO line within the timeout (got {line!r})")
    link.peer = (line[1], int(line[2]))
    return int(line[3])


def _drain(link: Link, side: Side, rec: _Record, k: int, arrival: np.ndarray) -> None:
    """Step 1 of a tick: every authentic datagram waiting, through the ingress impairment stage
    (lost by the schedule: dropped; early: kept for its tick; late: handed on now) or a counter."""
    stats = link.stats
    while link.receive() == pk.OK:
        seq, flags, kind, update, ack, _ = link.last
        stats.received += 1
        rec.last_rx_tick = k
        if flags & pk.FLAG_BYE:
            stats.bye += 1
            rec.peer_bye_tick = k
            continue
        stats.count_kind(kind)
        if seq < stats.highest_seq:
            stats.reordered += 1
        else:
            stats.highest_seq = seq
        if seq >= side.n:
            stats.stale += 1
            continue
        due = int(arrival[seq])
        if due < 0:
            rec.dropped += 1
            continue
        if k > due and (rec.first_late_due < 0 or due < rec.first_late_due):
            rec.first_late_due = due
        if k >= side.n:  # after the last row: nothing left to hand it to
            stats.stale += 1
            continue
        if not side.store(seq, kind, update, ack, link.feat if kind == DATA or kind == RESEND else None):
            stats.duplicate += 1
            continue
        if k >= due:  # its tick has passed (or is now, before the table's turn): hand it on
            if k > due:
                stats.late += 1
            else:
                stats.on_time += 1
            side.hand_over(seq)


def _due(side: Side, stats: pk.PacketStats, k: int, starts: np.ndarray, packets: np.ndarray,
         arrival: np.ndarray) -> None:
    """The slots the schedule delivers at tick k that came in before it (those that came at k
    were handed on by :func:`_drain`)."""
    for m in range(starts[k], starts[k + 1]):
        s = int(packets[m])
        if side.seen[s] and not side.handed[s]:
            stats.on_time += 1
            side.hand_over(s)


def _send(link: Link, side: Side, rec: _Record, k: int, t0: int, cfg: EndpointConfig, dup: np.ndarray) -> None:
    """Step 3: slot k's packet, if the transport sends one (the peer's ingress stage decides its fate)."""
    kind = int(side.kind_tx[k])
    if kind == NONE:
        return
    sent_us = (t0 + (cfg.offset_us + k * cfg.period_us) * 1000) // 1000
    upd, ack, row = int(side.upd_tx[k]), int(side.ack_tx[k]), side.rows_tx[k]
    link.send(k, sent_us, row, kind=kind, update=upd, ack=ack)
    rec.sent[kind] += 1
    if dup[k]:
        rec.duplicated += 1
        link.send(k, sent_us, row, pk.FLAG_DUPLICATE, kind=kind, update=upd, ack=ack)


def _loop(cfg: EndpointConfig, link: Link, side: Side, rec: _Record,
          schedule: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], t0: int, stop: _Stop) -> None:
    """The 1 kHz loop (see the module docstring); allocates no arrays."""
    arrival, starts, packets, dup = schedule
    n = side.n
    period, offset, spin = cfg.period_us * 1000, cfg.offset_us * 1000, cfg.spin_us * 1000
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for k in range(rec.n_ticks):
        if stop.signal:
            break
        deadline = t0 + offset + k * period
        now = clock()
        if deadline - now > spin:
            time.sleep((deadline - now - spin) * 1e-9)
        while clock() < deadline:
            pass
        begin, cpu_begin = clock(), cpu_clock()
        _drain(link, side, rec, k, arrival)  # 1.
        rec.longest_silence = max(rec.longest_silence, k - rec.last_rx_tick)
        if k < n:  # 2. the side's tick: receiver, own row, slot k's header; 3. slot k out
            _due(side, link.stats, k, starts, packets, arrival)
            a = clock()
            side.tick(k)
            rec.tick_ns[k] = clock() - a
            _send(link, side, rec, k, t0, cfg, dup)
        end = clock()
        rec.cpu_ns[k] = cpu_clock() - cpu_begin
        rec.compute_ns[k] = end - begin
        if end > deadline + period:
            rec.missed += 1
        rec.ticks_run = k + 1


def _percentiles(ns: np.ndarray) -> dict[str, float]:
    us = ns / 1e3
    if not us.size:
        return {"p50": 0.0, "p99": 0.0, "max": 0.0}
    return {"p50": float(np.percentile(us, 50)), "p99": float(np.percentile(us, 99)), "max": float(us.max())}


def _report(cfg: EndpointConfig, side: Side, link: Link, rec: _Record, stop: _Stop) -> dict[str, Any]:
    t = rec.ticks_run
    rows = max(0, min(side.n, t))
    kinds = side.kind_tx[:rows]
    sent = {name: int(rec.sent[k]) for name, k in (("data", DATA), ("resends", RESEND), ("keepalives", KEEPALIVE),
                                                   ("acks", ACK))}
    return {
        "role": cfg.role, "side": cfg.side, "mode": cfg.mode, "method": cfg.method, "kernel": side.kernel.name,
        "transport": cfg.transport, "ticks": t, "rows": rows, "rows_expected": side.n,
        "stopped_by_signal": signal.Signals(stop.signal).name if stop.signal else None,
        "authenticated": link.key is not None, "session_id": cfg.session_id,
        "sent": {"slots_with_a_packet": int(np.count_nonzero(kinds)), **sent, "total": int(rec.sent.sum()),
                 "duplicated": rec.duplicated, "send_errors": link.send_errors},
        "packets": {"recv_errors": link.recv_errors, "dropped_by_impairment": rec.dropped, **link.stats.to_json()},
        "rows_concealed": int(np.count_nonzero(side.state[:rows])),
        "in_flight_at_end": int(np.count_nonzero(side.seen & ~side.handed)),  # came early, due after the last row
        "longest_silence_ticks": int(rec.longest_silence),
        "peer_bye_tick": rec.peer_bye_tick, "last_rx_tick": rec.last_rx_tick,
        "outage": bool(rows and (t - 1 - rec.last_rx_tick) > 100),
        "receive_path_us": _percentiles(rec.tick_ns[:rows]),
        "compute_us": _percentiles(rec.compute_ns[:t]),
        "compute_cpu_us": _percentiles(rec.cpu_ns[:t]),
        "missed_deadlines": rec.missed, "first_late_due": rec.first_late_due,
    }


def _side(cfg: EndpointConfig, tp_spec: TransportConfig) -> Side:
    """The side this endpoint plays, with its kernel (checked against the config)."""
    kernel = load_kernel(cfg.kernel, side=cfg.side, name=cfg.method)
    arrays = read_inputs(cfg.inputs, cfg.mode, cfg.side)
    tp = tp_spec.vector()
    if cfg.mode == "closed-loop":
        return ClosedSide(cfg.side, kernel, arrays, tp, cfg.slack, cfg.lag_tx)
    own = arrays["own"]
    if own.ndim != 2 or own.shape[1] != 9:
        raise ConfigError(f"{cfg.inputs}: own samples must have shape (n, 9); got {own.shape}")
    shown = np.asarray(arrays["displayed"]).ravel()
    if shown.size != 1 or shown.dtype != np.bool_:
        raise ConfigError(f"{cfg.inputs}: displayed must be one bool; got {shown.dtype} of shape {shown.shape}")
    return ReplaySide(cfg.side, kernel, own, arrays["init"], arrays["hidden"], tp, cfg.slack, bool(shown[0]))


def _write_outputs(cfg: EndpointConfig, side: Side, rows: int, report: dict[str, Any]) -> None:
    out = Path(cfg.out)
    arrays = {"used": side.used, "state": side.state, "held": side.held, "rows": side.rows_tx, "kind": side.kind_tx}
    if isinstance(side, ClosedSide):
        arrays |= {"hand" if cfg.side == "human" else "goal": side.hand_or_goal}
    for name, a in arrays.items():
        write_npy(out / f"{cfg.side}_{name}.npy", a[:rows])
    write_json(out / f"{cfg.side}_report.json", report)


def run_endpoint(cfg: EndpointConfig, ready_out: TextIO = sys.stdout, go_in: TextIO = sys.stdin) -> dict[str, Any]:
    """Run one endpoint; returns (and writes) its report."""
    stop = _Stop()
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    key = cfg.session_key()
    transport = TransportConfig.parse(cfg.transport)
    _side(cfg, transport).tick(0)  # compile / load the kernels before the clock starts
    side = _side(cfg, transport)
    n = side.n
    ticks = n + cfg.drain_ticks
    arrival = Channel(cfg.channel).schedule(n)  # the ingress impairment stage: the simulator's schedule
    starts, packets = arrival_table(arrival, n)
    schedule = (arrival, starts, packets, Channel(cfg.peer_channel).duplicates(n))
    link = Link(cfg, key)
    rec = _Record(ticks)
    try:
        t0 = _handshake(link, cfg, ready_out, go_in)
        gc.disable()
        try:
            _loop(cfg, link, side, rec, schedule, t0, stop)
        finally:
            gc.enable()
    finally:
        link.close()
    report = _report(cfg, side, link, rec, stop)
    _write_outputs(cfg, side, report["rows"], report)
    return report


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m lefo.realtime.endpoint CONFIG.json", file=sys.stderr)
        return 2
    try:
        cfg = EndpointConfig.from_json(json.loads(Path(argv[0]).read_text()), where=argv[0])
        run_endpoint(cfg)
    except LefoError as exc:  # a clear reason to the session (and a human), no traceback
        print(f"ERROR {type(exc).__name__}: {exc}", file=sys.stdout, flush=True)
        print(f"lefo endpoint: {exc}", file=sys.stderr)
        return 2
    except Exception as exc:  # report the reason to the session, then fail
        print(f"ERROR {type(exc).__name__}: {exc}", file=sys.stdout, flush=True)
        raise
    print("DONE", flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
