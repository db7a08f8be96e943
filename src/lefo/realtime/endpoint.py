"""One endpoint of a live session: a process that ticks at 1 kHz and exchanges UDP datagrams.

Run as ``python -m lefo.realtime.endpoint CONFIG.json`` (the session in
:mod:`lefo.realtime.teleop` starts two). Protocol on its standard streams: it binds its
socket (port 0: the system picks), prints ``READY <port>``, waits (at most
``ready_timeout_s``) for ``GO <peer_host> <peer_port> <t0_ns>``, runs, writes its report,
prints ``DONE``.

Per tick k (deadline t0 + offset + k·period on the machine-wide monotonic clock that
``time.perf_counter_ns`` reads, so both processes share the schedule):

1. the impairment stage sends the packets its seeded channel schedule releases at tick k
   (lost ones never; delayed ones later; jitter reorders them; duplicates go twice);
2. every datagram waiting on the socket is decoded (malformed, truncated, unknown-version,
   wrong-side, duplicate, stale packets are counted and dropped) and handed to the
   :class:`~lefo.realtime.streaming.StreamingPredictor`;
3. row k − lag is committed: the remote value used is the real sample if it came in time,
   else the concealment.

Pacing: sleep until ``spin_us`` before the deadline, then busy-wait. While it waits, the
endpoint already pushes its own sample of the row and prepares the row's concealment
(:meth:`StreamingPredictor.prepare`: every input is known before the deadline), so a
missing packet costs no forward pass inside the tick; a late sample arriving in the tick
makes the commit recompute it. The preparation time is reported on its own. A tick whose
work (deadline → commit) ends after the next tick's deadline missed its deadline. The loop allocates no arrays and the
garbage collector is off while it runs. SIGTERM / SIGINT end the loop at the next tick; the
endpoint then says BYE to its peer and writes its report. Every wait has a timeout.
"""

from __future__ import annotations

import gc
import json
import os
import select
import signal
import socket
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..features import N_FEATURES, OTHER_SIDE
from . import packet as pk
from ._files import read_npy, write_json, write_npy
from .streaming import ACCEPTED, DUPLICATE, EARLY, LATE, STALE, TOO_EARLY, StreamingPredictor

__all__ = ["run_endpoint", "main"]

_RECV_SIZE = 2048  # larger than any valid packet, so oversize datagrams are seen (and dropped)


class _Stop:
    """Set by SIGTERM / SIGINT; checked once per tick."""

    def __init__(self) -> None:
        self.signal = 0

    def __call__(self, signum: int, frame: Any) -> None:
        self.signal = signum


def _predictor(cfg: dict[str, Any]) -> StreamingPredictor:
    bounds = cfg.get("bounds")
    kwargs = {"max_lag": int(cfg.get("max_lag", 32)), "max_early": int(cfg.get("max_early", 32)),
              "bounds": None if bounds is None else (np.asarray(bounds[0]), np.asarray(bounds[1]))}
    method = cfg.get("method", "lefo")
    if method == "lefo":
        sp = StreamingPredictor.from_checkpoint(cfg["model"], **kwargs)
    else:
        from .methods import baseline_predictor

        sp = StreamingPredictor.from_predictor(baseline_predictor(method, cfg["side"], None), **kwargs)
    if sp.side != cfg["side"]:
        raise ConfigError(f"the model at {cfg.get('model')} is for the {sp.side} side; this endpoint is the {cfg['side']} side")
    return sp


def _schedule(cfg: dict[str, Any], n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Impairment stage: (starts, packets) of sends per tick, and the duplicate mask."""
    from ..network import Channel, ChannelConfig, arrival_table

    channel = Channel(ChannelConfig(**cfg.get("channel", {})))
    arrival = channel.schedule(n)
    starts, packets = arrival_table(arrival, n + int(cfg.get("drain_ticks", 0)))
    return starts, packets, channel.duplicates(n)


def run_endpoint(cfg: dict[str, Any], ready_out=sys.stdout, go_in=sys.stdin) -> dict[str, Any]:
    """Run one endpoint from its config dict; returns (and writes) its report."""
    stop = _Stop()
    signal.signal(signal.SIGTERM, stop)
    signal.signal(signal.SIGINT, stop)
    side = cfg["side"]
    peer_side = OTHER_SIDE[side]
    own = np.ascontiguousarray(read_npy(cfg["own"]), dtype=np.float64)  # (n, 9) replayed samples
    n = own.shape[0]
    lag = int(cfg["lag"])
    drain = lag + int(cfg.get("drain_ticks", 0))
    n_ticks = n + drain
    period = int(cfg.get("period_us", 1000)) * 1000
    offset = int(cfg.get("offset_us", 0)) * 1000
    spin = int(cfg.get("spin_us", 250)) * 1000
    starts, packets, dup = _schedule({**cfg, "drain_ticks": drain}, n)
    sp = _predictor(cfg)
    # warm the kernels (numba cache load, first-call costs) before the clock starts
    for i in range(min(n, sp.spec.window + 3)):
        sp.step(own[i], None)
    sp.reset()

    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 20)  # ride out scheduling stalls
    sock.bind((cfg.get("bind", "127.0.0.1"), int(cfg.get("port", 0))))
    sock.setblocking(False)
    print(f"READY {sock.getsockname()[1]}", file=ready_out, flush=True)
    ready, _, _ = select.select([go_in], [], [], float(cfg.get("ready_timeout_s", 60.0)))
    line = go_in.readline().split() if ready else []
    if len(line) != 4 or line[0] != "GO":
        sock.close()
        raise ConfigError(f"{side} endpoint: no GO line within the timeout (got {line!r})")
    peer = (line[1], int(line[2]))
    t0 = int(line[3])

    used = np.zeros((n, N_FEATURES))
    arrived = np.zeros(n, dtype=bool)
    received_rows = np.zeros(n, dtype=bool)
    compute_ns = np.zeros(n_ticks, dtype=np.int64)
    prepare_ns = np.zeros(n_ticks, dtype=np.int64)
    cpu_ns = np.zeros(n_ticks, dtype=np.int64)  # CPU time of the tick: wall time minus preemption
    cpu_clock = time.thread_time_ns
    sbuf = bytearray(pk.PACKET_SIZE)
    rbuf = bytearray(_RECV_SIZE)
    feat = np.zeros(N_FEATURES)
    stats = pk.PacketStats()
    sent = duplicated = send_errors = recv_errors = missed = 0
    peer_bye_tick = -1
    last_rx_tick = -1
    longest_silence = 0
    ticks_run = 0
    gc.disable()
    try:
        for k in range(n_ticks):
            if stop.signal:
                break
            deadline = t0 + offset + k * period
            now = time.perf_counter_ns()
            if deadline - now > spin:
                time.sleep((deadline - now - spin) * 1e-9)
            row = k - lag
            if 0 <= row < n:  # off the critical path: the row's own sample and its concealment
                p0 = time.perf_counter_ns()
                sp.push_own(own[row])
                sp.prepare()
                prepare_ns[k] = time.perf_counter_ns() - p0
            while time.perf_counter_ns() < deadline:
                pass
            begin = time.perf_counter_ns()
            cpu_begin = cpu_clock()
            # 1. impairment stage → sendto
            for j in range(starts[k], starts[k + 1]):
                seq = int(packets[j])
                pk.encode_into(sbuf, side, seq, (t0 + offset + seq * period) // 1000, own[seq])
                sent += 1  # released by the impairment stage (a failed send is also a send error)
                try:
                    sock.sendto(sbuf, peer)
                except OSError:  # peer gone (ICMP port unreachable) or buffer full: keep ticking
                    send_errors += 1
                if dup[seq]:
                    duplicated += 1
                    pk.encode_into(sbuf, side, seq, (t0 + offset + seq * period) // 1000, own[seq], pk.FLAG_DUPLICATE)
                    try:
                        sock.sendto(sbuf, peer)
                    except OSError:
                        send_errors += 1
            # 2. drain the socket
            while True:
                try:
                    nbytes = sock.recv_into(rbuf)
                except (BlockingIOError, InterruptedError):
                    break
                except OSError:  # e.g. ECONNREFUSED from an earlier send: an error, not a packet
                    recv_errors += 1
                    break
                status, seq, _, flags = pk.decode_into(rbuf, nbytes, peer_side, feat)
                if status != pk.OK:
                    stats.malformed[pk.STATUS_NAMES[status]] += 1
                    continue
                stats.received += 1
                last_rx_tick = k
                if flags & pk.FLAG_BYE:
                    stats.bye += 1
                    peer_bye_tick = k
                    continue
                if seq < stats.highest_seq:
                    stats.reordered += 1
                else:
                    stats.highest_seq = seq
                if seq >= n:
                    stats.stale += 1
                    continue
                result = sp.receive(seq, feat)
                if result == DUPLICATE:
                    stats.duplicate += 1
                elif result == STALE or result == TOO_EARLY:
                    stats.stale += 1
                else:
                    stats.used += 1
                    received_rows[seq] = True
                    if result == LATE:
                        stats.late += 1
                    elif result == ACCEPTED or result == EARLY:
                        stats.on_time += 1
            silence = k - last_rx_tick
            if silence > longest_silence:
                longest_silence = silence
            # 3. commit row k − lag
            if 0 <= row < n:
                arrived[row] = sp.has_real(row)
                used[row] = sp.commit()
            end = time.perf_counter_ns()
            cpu_ns[k] = cpu_clock() - cpu_begin
            compute_ns[k] = end - begin
            if end > deadline + period:
                missed += 1
            ticks_run = k + 1
    finally:
        gc.enable()
        try:
            pk.encode_into(sbuf, side, 0, time.perf_counter_ns() // 1000, feat, pk.FLAG_BYE)
            sock.sendto(sbuf, peer)
        except OSError:
            pass
        sock.close()

    rows = max(0, min(n, ticks_run - lag))
    ct = compute_ns[:ticks_run] / 1e3
    cc = cpu_ns[:ticks_run] / 1e3
    pt = prepare_ns[:ticks_run][prepare_ns[:ticks_run] > 0] / 1e3
    report = {
        "role": cfg.get("role", side), "side": side, "method": sp.name, "ticks": ticks_run, "rows": rows,
        "stopped_by_signal": signal.Signals(stop.signal).name if stop.signal else None,
        "packets": {"scheduled": int(n), "sent": sent, "duplicated": duplicated,
                    "dropped_by_impairment": int(n - (starts[-1] if starts.size else 0)), "send_errors": send_errors, "recv_errors": recv_errors,
                    **stats.to_json()},
        "rows_received": int(received_rows[:rows].sum()), "rows_lost": int(rows - received_rows[:rows].sum()),
        "rows_concealed": int(rows - arrived[:rows].sum()), "longest_silence_ticks": int(longest_silence),
        "peer_bye_tick": peer_bye_tick, "last_rx_tick": last_rx_tick,
        "outage": bool(rows and (ticks_run - 1 - last_rx_tick) > 100),
        "compute_us": {"p50": float(np.percentile(ct, 50)) if ct.size else 0.0,
                       "p99": float(np.percentile(ct, 99)) if ct.size else 0.0,
                       "max": float(ct.max()) if ct.size else 0.0},
        "compute_cpu_us": {"p50": float(np.percentile(cc, 50)) if cc.size else 0.0,
                           "p99": float(np.percentile(cc, 99)) if cc.size else 0.0,
                           "max": float(cc.max()) if cc.size else 0.0},
        "prepare_us": {"p50": float(np.percentile(pt, 50)) if pt.size else 0.0,
                       "p99": float(np.percentile(pt, 99)) if pt.size else 0.0,
                       "max": float(pt.max()) if pt.size else 0.0},
        "missed_deadlines": missed, "lag_rows": lag,
    }
    out = Path(cfg["out"])
    write_npy(out / f"{side}_used.npy", used[:rows])
    write_npy(out / f"{side}_arrived.npy", arrived[:rows])
    write_npy(out / f"{side}_received.npy", received_rows[:rows])
    write_json(out / f"{side}_report.json", report)
    return report


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if len(argv) != 1:
        print("usage: python -m lefo.realtime.endpoint CONFIG.json", file=sys.stderr)
        return 2
    cfg = json.loads(Path(argv[0]).read_text())
    try:
        run_endpoint(cfg)
    except Exception as exc:  # report the reason to the session, then fail
        print(f"ERROR {type(exc).__name__}: {exc}", file=sys.stdout, flush=True)
        raise
    print("DONE", flush=True)
    return 0


if __name__ == "__main__":  # pragma: no cover
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    sys.exit(main())
