"""One endpoint of a live session: a process that ticks at 1 kHz and exchanges UDP datagrams.

Run as ``python -m lefo.realtime.endpoint CONFIG.json`` (the session in
:mod:`lefo.realtime.teleop` starts two; on two hosts, run one on each with the same
``session_id`` and key). The config is one :class:`EndpointConfig` (unknown fields are
refused). Protocol on its standard streams: it binds its socket (port 0: the system picks),
prints ``READY <port>``, waits (at most ``ready_timeout_s``) for
``GO <peer_host> <peer_port> <t0_ns>``, runs, writes its report, prints ``DONE``.

Authentication: every datagram carries the session id, a datagram counter and an
HMAC-SHA-256 tag under the session key (:mod:`lefo.realtime.packet`). A datagram with a bad
tag, another session's id, a counter already seen (a replay), or — once the first authentic
datagram has pinned the peer's address — another source address is counted under
``rejected`` and never used. Without a key the endpoint binds only a loopback address.

Per tick k (deadline t0 + offset + k·period on the machine-wide monotonic clock that
``time.perf_counter_ns`` reads, so both processes share the schedule):

1. the impairment stage sends the packets its seeded channel schedule releases at tick k
   (lost ones never; delayed ones later; jitter reorders them; duplicates go twice);
2. every datagram waiting on the socket is checked (malformed, unauthenticated, replayed,
   wrong-session, wrong-source, wrong-side, duplicate, stale packets are counted and dropped)
   and handed to the :class:`~lefo.realtime.streaming.StreamingPredictor`;
3. row k − lag is committed: the remote value used is the real sample if it came in time,
   else the concealment.

Pacing: sleep until ``spin_us`` before the deadline, then busy-wait. While it waits, the
endpoint already pushes its own sample of the row and prepares the row's concealment
(:meth:`StreamingPredictor.prepare`), so a missing packet costs no forward pass inside the
tick. A tick whose work (deadline → commit) ends after the next tick's deadline missed its
deadline. The loop allocates no arrays and the garbage collector is off while it runs.
SIGTERM / SIGINT end the loop at the next tick; the endpoint then says BYE to its peer and
writes its report. Every wait has a timeout.
"""

from __future__ import annotations

import dataclasses
import gc
import ipaddress
import json
import os
import select
import signal
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from ..errors import ConfigError, LefoError
from ..features import N_FEATURES, SIDES
from ..network import Channel, ChannelConfig, arrival_table
from . import packet as pk
from .link import Link
from ._files import read_npy, write_json, write_npy
from .methods import baseline_predictor
from .streaming import ACCEPTED, DUPLICATE, EARLY, LATE, STALE, TOO_EARLY, StreamingPredictor

__all__ = ["EndpointConfig", "run_endpoint", "main", "is_loopback"]

def is_loopback(host: str) -> bool:
    """True when ``host`` (an address or a name, resolved once) is a loopback address."""
    try:
        return ipaddress.ip_address(host).is_loopback
    except ValueError:
        pass
    try:
        return ipaddress.ip_address(socket.gethostbyname(host)).is_loopback
    except OSError:
        return False


@dataclass(frozen=True)
class EndpointConfig:
    """Everything one endpoint needs (written as JSON by the session, read back by the process)."""

    role: str                   # "operator" or "remote" (for the report)
    side: str                   # the side this endpoint replays: "human" or "robot"
    own: str                    # .npy of (n, 9) own samples replayed row by row
    out: str                    # folder for <side>_report.json, _used.npy, _arrived.npy, _received.npy
    lag: int                    # rows between receiving row k's deadline and committing it
    method: str = "lefo"        # "lefo" (needs ``model``) or a baseline name
    model: str | None = None    # lean .safetensors of this side (method "lefo")
    channel: ChannelConfig = field(default_factory=ChannelConfig)  # this direction's impairments
    offset_us: int = 0          # this endpoint's tick offset within the period, µs
    period_us: int = 1000       # tick period, µs (1 kHz)
    spin_us: int = 250          # busy-wait before each deadline, µs
    bind: str = "127.0.0.1"     # address to bind (a non-loopback one needs a key)
    port: int = 0               # 0: the system picks
    max_lag: int = 32           # rows a late packet may trail and still resynchronise the window
    max_early: int = 32         # rows a packet may lead
    drain_ticks: int = 0        # extra ticks after the last row for late packets
    ready_timeout_s: float = 60.0
    bounds: tuple[tuple[float, ...], tuple[float, ...]] | None = None  # (lo, hi) clip envelope of the concealment
    session_id: int = 0         # the id both endpoints' datagrams carry
    key_file: str | None = None  # hex session key; None: $LEFO_SESSION_KEY, else unauthenticated (loopback only)
    replay_window: int = 4096   # datagram counters remembered against replays

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ConfigError(f"endpoint side must be one of {SIDES}; got {self.side!r}")
        for name in ("lag", "drain_ticks", "port", "max_lag", "max_early", "spin_us", "offset_us"):
            if int(getattr(self, name)) < 0:
                raise ConfigError(f"endpoint {name} must be >= 0; got {getattr(self, name)!r}")
        if self.period_us < 100:
            raise ConfigError(f"endpoint period_us must be >= 100; got {self.period_us}")
        if not 64 <= self.replay_window <= 1 << 20:
            raise ConfigError(f"endpoint replay_window must be in [64, 2**20]; got {self.replay_window}")
        if not 0 <= self.session_id <= 0xFFFFFFFF:
            raise ConfigError(f"endpoint session_id must be a uint32; got {self.session_id}")

    def to_json(self) -> dict[str, Any]:
        out = dataclasses.asdict(self)
        out["bounds"] = None if self.bounds is None else [list(b) for b in self.bounds]
        return out

    @classmethod
    def from_json(cls, obj: dict[str, Any], where: str = "endpoint config") -> EndpointConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(obj) - known)
        if unknown:
            raise ConfigError(f"{where}: unknown field(s) {unknown}; known: {sorted(known)}")
        obj = dict(obj)
        try:
            obj["channel"] = ChannelConfig(**obj.get("channel", {}))
            if obj.get("bounds") is not None:
                obj["bounds"] = tuple(tuple(float(v) for v in b) for b in obj["bounds"])
            return cls(**obj)
        except TypeError as exc:
            raise ConfigError(f"{where}: {exc}") from None

    def session_key(self) -> bytes | None:
        """The key (from ``key_file`` or the environment); refuses a non-loopback bind without one."""
        key = pk.read_key(self.key_file)
        if key is None and not is_loopback(self.bind):
            raise ConfigError(f"refusing to bind {self.bind!r} without a session key: any host that reaches the port "
                              f"could inject samples. Give a key file (key_file / `lefo teleop --key-file`) or set "
                              f"${pk.KEY_ENV} to 64 hex digits, or bind 127.0.0.1")
        return key


class _Stop:
    """Set by SIGTERM / SIGINT; checked once per tick."""

    def __init__(self) -> None:
        self.signal = 0

    def __call__(self, signum: int, frame: Any) -> None:
        self.signal = signum


def _predictor(cfg: EndpointConfig) -> StreamingPredictor:
    bounds = None if cfg.bounds is None else (np.asarray(cfg.bounds[0]), np.asarray(cfg.bounds[1]))
    kwargs = {"max_lag": cfg.max_lag, "max_early": cfg.max_early, "bounds": bounds}
    if cfg.method == "lefo":
        if cfg.model is None:
            raise ConfigError("endpoint method 'lefo' needs model (a lean .safetensors)")
        sp = StreamingPredictor.from_checkpoint(cfg.model, **kwargs)
    else:
        sp = StreamingPredictor.from_predictor(baseline_predictor(cfg.method, cfg.side, None), **kwargs)
    if sp.side != cfg.side:
        raise ConfigError(f"the model at {cfg.model} is for the {sp.side} side; this endpoint is the {cfg.side} side")
    return sp


@dataclass
class _Record:
    """What the loop writes per row and per tick (preallocated)."""

    n: int
    n_ticks: int

    def __post_init__(self) -> None:
        self.used = np.zeros((self.n, N_FEATURES))
        self.arrived = np.zeros(self.n, dtype=bool)
        self.received = np.zeros(self.n, dtype=bool)
        self.compute_ns = np.zeros(self.n_ticks, dtype=np.int64)
        self.prepare_ns = np.zeros(self.n_ticks, dtype=np.int64)
        self.cpu_ns = np.zeros(self.n_ticks, dtype=np.int64)  # CPU time of the tick: wall minus preemption
        self.sent = self.duplicated = self.missed = self.ticks_run = 0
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


def _drain(link: Link, sp: StreamingPredictor, rec: _Record, k: int) -> None:
    """Step 2 of a tick: every authentic datagram waiting into the predictor (or a counter)."""
    stats = link.stats
    while link.receive() == pk.OK:
        seq, flags = link.last
        stats.received += 1
        rec.last_rx_tick = k
        if flags & pk.FLAG_BYE:
            stats.bye += 1
            rec.peer_bye_tick = k
            continue
        if seq < stats.highest_seq:
            stats.reordered += 1
        else:
            stats.highest_seq = seq
        if seq >= rec.n:
            stats.stale += 1
            continue
        result = sp.receive(seq, link.feat)
        if result == DUPLICATE:
            stats.duplicate += 1
        elif result == STALE or result == TOO_EARLY:
            stats.stale += 1
        else:
            stats.used += 1
            rec.received[seq] = True
            if result == LATE:
                stats.late += 1
            elif result == ACCEPTED or result == EARLY:
                stats.on_time += 1


def _loop(cfg: EndpointConfig, link: Link, sp: StreamingPredictor, own: np.ndarray, rec: _Record,
          schedule: tuple[np.ndarray, np.ndarray, np.ndarray], t0: int, stop: _Stop) -> None:
    """The 1 kHz loop (see the module docstring); allocates no arrays."""
    starts, packets, dup = schedule
    n, lag = rec.n, cfg.lag
    period, offset, spin = cfg.period_us * 1000, cfg.offset_us * 1000, cfg.spin_us * 1000
    clock, cpu_clock = time.perf_counter_ns, time.thread_time_ns
    for k in range(rec.n_ticks):
        if stop.signal:
            break
        deadline = t0 + offset + k * period
        now = clock()
        if deadline - now > spin:
            time.sleep((deadline - now - spin) * 1e-9)
        row = k - lag
        if 0 <= row < n:  # off the critical path: the row's own sample and its concealment
            p0 = clock()
            sp.push_own(own[row])
            sp.prepare()
            rec.prepare_ns[k] = clock() - p0
        while clock() < deadline:
            pass
        begin, cpu_begin = clock(), cpu_clock()
        for j in range(starts[k], starts[k + 1]):  # 1. impairment stage → sendto
            seq = int(packets[j])
            sent_us = (t0 + offset + seq * period) // 1000
            link.send(seq, sent_us, own[seq])
            rec.sent += 1  # released by the impairment stage (a failed send is also a send error)
            if dup[seq]:
                rec.duplicated += 1
                link.send(seq, sent_us, own[seq], pk.FLAG_DUPLICATE)
        _drain(link, sp, rec, k)  # 2.
        rec.longest_silence = max(rec.longest_silence, k - rec.last_rx_tick)
        if 0 <= row < n:  # 3. commit row k − lag
            rec.arrived[row] = sp.has_real(row)
            rec.used[row] = sp.commit()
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


def _report(cfg: EndpointConfig, sp: StreamingPredictor, link: Link, rec: _Record, stop: _Stop,
            scheduled_sends: int) -> dict[str, Any]:
    t = rec.ticks_run
    rows = max(0, min(rec.n, t - cfg.lag))
    received = int(rec.received[:rows].sum())
    return {
        "role": cfg.role, "side": cfg.side, "method": sp.name, "ticks": t, "rows": rows,
        "rows_expected": rec.n,
        "stopped_by_signal": signal.Signals(stop.signal).name if stop.signal else None,
        "authenticated": link.key is not None, "session_id": cfg.session_id,
        "packets": {"scheduled": rec.n, "sent": rec.sent, "duplicated": rec.duplicated,
                    "dropped_by_impairment": rec.n - scheduled_sends, "send_errors": link.send_errors,
                    "recv_errors": link.recv_errors, **link.stats.to_json()},
        "rows_received": received, "rows_lost": rows - received,
        "rows_concealed": int(rows - rec.arrived[:rows].sum()), "longest_silence_ticks": int(rec.longest_silence),
        "peer_bye_tick": rec.peer_bye_tick, "last_rx_tick": rec.last_rx_tick,
        "outage": bool(rows and (t - 1 - rec.last_rx_tick) > 100),
        "compute_us": _percentiles(rec.compute_ns[:t]),
        "compute_cpu_us": _percentiles(rec.cpu_ns[:t]),
        "prepare_us": _percentiles(rec.prepare_ns[:t][rec.prepare_ns[:t] > 0]),
        "missed_deadlines": rec.missed, "lag_rows": cfg.lag,
    }


def run_endpoint(cfg: EndpointConfig, ready_out: TextIO = sys.stdout, go_in: TextIO = sys.stdin) -> dict[str, Any]:
    """Run one endpoint; returns (and writes) its report."""
    stop = _Stop()
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    key = cfg.session_key()
    own = np.ascontiguousarray(read_npy(cfg.own), dtype=np.float64)  # (n, 9) replayed samples
    if own.ndim != 2 or own.shape[1] != N_FEATURES:
        raise ConfigError(f"{cfg.own}: own samples must have shape (n, {N_FEATURES}); got {own.shape}")
    n = own.shape[0]
    drain = cfg.lag + cfg.drain_ticks
    channel = Channel(cfg.channel)  # the impairment stage's seeded schedule
    starts, packets = arrival_table(channel.schedule(n), n + drain)
    schedule = (starts, packets, channel.duplicates(n))
    sp = _predictor(cfg)
    for i in range(min(n, sp.spec.window + 3)):  # warm the kernels before the clock starts
        sp.step(own[i], None)
    sp.reset()
    link = Link(cfg, key)
    rec = _Record(n, n + drain)
    try:
        t0 = _handshake(link, cfg, ready_out, go_in)
        gc.disable()
        try:
            _loop(cfg, link, sp, own, rec, schedule, t0, stop)
        finally:
            gc.enable()
    finally:
        link.close(link.feat)
    report = _report(cfg, sp, link, rec, stop, int(starts[-1]) if starts.size else 0)
    out = Path(cfg.out)
    rows = report["rows"]
    write_npy(out / f"{cfg.side}_used.npy", rec.used[:rows])
    write_npy(out / f"{cfg.side}_arrived.npy", rec.arrived[:rows])
    write_npy(out / f"{cfg.side}_received.npy", rec.received[:rows])
    write_json(out / f"{cfg.side}_report.json", report)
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
