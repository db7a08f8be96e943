"""A live teleoperation session: operator and remote endpoints as two processes over UDP.

The operator endpoint replays the human side of a trace, the remote endpoint the robot side
in lockstep (row k at tick k of a shared 1 kHz schedule; the remote ticks half a period
after the operator, so an operator packet sent at tick k is due at the remote's tick k and
the remote's answer at the operator's tick k + 1). Each endpoint's impairment stage drops
(Bernoulli / Gilbert–Elliott), delays, reorders (by jitter) and duplicates its outgoing
packets by a seeded :class:`lefo.network.ChannelConfig`; both conceal with the
:class:`~lefo.realtime.streaming.StreamingPredictor`.

The endpoints are started with ``subprocess`` (``python -m lefo.realtime.endpoint``; no
pickling), talk to the session over their standard streams, write their outputs to a
temporary folder, and the session scores them against the trace. Every wait has a timeout;
SIGINT / SIGTERM to the session are passed on to both endpoints, which stop cleanly.

Every session has its own random id and, unless told otherwise, its own random 256-bit key
(written, mode 0600, into the session's temporary folder and handed to both endpoints by
path): every datagram is authenticated with HMAC-SHA-256 (see :mod:`lefo.realtime.packet`).
A key can also be given (``key_file``, or ``$LEFO_SESSION_KEY``) so that endpoints on two
hosts share it. A session without authentication binds only loopback. The report says
whether the session completed (both endpoints exited 0 and committed every row).
"""

from __future__ import annotations

import json
import logging
import os
import select
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import ConfigError, LefoError
from ..features import OTHER_SIDE, SIDES
from ..metrics import evaluate_all
from ..network import ChannelConfig
from ..trace import Trace
from . import packet as pk
from ._files import read_npy, write_json, write_npy
from .conceal import run_lengths
from .endpoint import EndpointConfig, is_loopback
from .methods import envelope

__all__ = ["TeleopConfig", "TeleopSession", "run_teleop", "problems", "format_report"]

log = logging.getLogger(__name__)

_ROLE = {"human": "operator", "robot": "remote"}


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of one session (both directions share the impairment model, seeds differ).

    duration_s: seconds of trace replayed (from ``start_row``).
    loss_rate / burst_mean: 1 → Bernoulli, > 1 → Gilbert–Elliott (mean loss run in packets).
    delay_ms / jitter_ms: impairment delay and mean uniform jitter, ms; the receivers' playout
        deadline absorbs the constant delay (extra lag rows), jitter beyond it is late.
    duplicate: probability a packet is sent twice.
    method: ``lefo`` (the checkpoint's lean networks) or a baseline name.
    bind: address both endpoints bind (loopback unless told otherwise).
    guard: envelope margin (see :func:`lefo.realtime.methods.envelope`, from the trace's
        training part) both receivers clip their concealment to; None: unguarded.
    key_file: a file holding the session key as hex (both hosts use the same); None: the key
        in ``$LEFO_SESSION_KEY``, else a fresh random one for this session.
    authenticate: False sends untagged datagrams (loopback only; for measurements).
    """

    duration_s: float = 2.0
    start_row: int = 0
    loss_rate: float = 0.0
    burst_mean: float = 1.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    duplicate: float = 0.0
    seed: int = 0
    method: str = "lefo"
    bind: str = "127.0.0.1"
    period_us: int = 1000
    startup_timeout_s: float = 120.0
    max_lag: int = 32
    guard: float | None = 0.5
    key_file: str | None = None
    authenticate: bool = True

    def __post_init__(self) -> None:
        if not (0 < self.duration_s <= 3600):
            raise ConfigError(f"--duration must be in (0, 3600] s; got {self.duration_s!r}")
        if not (0.0 <= self.loss_rate < 1.0) or self.burst_mean < 1.0:
            raise ConfigError(f"loss rate must be in [0, 1) and burst >= 1; got {self.loss_rate!r}, {self.burst_mean!r}")
        if self.period_us < 100:
            raise ConfigError(f"period must be >= 100 µs; got {self.period_us}")
        if self.method not in ("lefo", "hold", "extrapolation"):
            raise ConfigError(f"--method must be lefo, hold or extrapolation (the ones an endpoint can run "
                              f"without fitting); got {self.method!r}")
        if not self.authenticate and not is_loopback(self.bind):
            raise ConfigError(f"refusing to bind {self.bind!r} without authentication: any host that reaches the ports "
                              f"could inject samples. Bind 127.0.0.1, or keep authentication on (the default)")
        if self.key_file is not None and not self.authenticate:
            raise ConfigError("a key file was given with authentication off: drop one of them")

    def channel(self, direction: int) -> ChannelConfig:
        loss = "none" if self.loss_rate == 0 else ("bernoulli" if self.burst_mean == 1 else "gilbert_elliott")
        return ChannelConfig(delay_ms=self.delay_ms, jitter_ms=self.jitter_ms, loss=loss, loss_rate=self.loss_rate,
                             burst_mean=self.burst_mean, duplicate=self.duplicate, seed=self.seed + direction)


@dataclass
class TeleopSession:
    """Two running endpoints. ``start()`` → ``wait()`` → ``report``; ``terminate()`` stops both."""

    trace: Trace
    config: TeleopConfig
    models: dict[str, Any]  # side → LeanModel (method "lefo") or None
    workdir: Path
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    logs: dict[str, Any] = field(default_factory=dict)
    t0_ns: int = 0
    n_rows: int = 0
    ports: dict[str, int] = field(default_factory=dict)  # side → UDP port its endpoint bound
    session_id: int = 0
    key_path: Path | None = None  # the session key's file (None: unauthenticated)

    def _key(self) -> Path | None:
        cfg = self.config
        if not cfg.authenticate:
            return None
        if cfg.key_file is not None:
            pk.read_key(cfg.key_file)  # a clear error now rather than in both endpoints
            return Path(cfg.key_file).resolve()
        key = pk.read_key(None) or pk.new_key()
        return pk.write_key(self.workdir / "session.key", key)

    def start(self) -> None:
        cfg = self.config
        n = int(round(cfg.duration_s * 1000.0 * 1000 / cfg.period_us))
        stop = cfg.start_row + n
        if stop > len(self.trace):
            raise ConfigError(f"trace {self.trace.name!r} has {len(self.trace)} rows; a {cfg.duration_s:g} s session "
                              f"from row {cfg.start_row} needs {stop} (shorten --duration)")
        self.n_rows = n
        self.session_id = pk.new_session_id()
        self.key_path = self._key()
        for direction, side in ((1, "human"), (0, "robot")):
            path = self.workdir / f"{side}_config.json"
            write_json(path, self._endpoint_config(side, direction, stop).to_json())
            env = {**os.environ, "OMP_NUM_THREADS": "1", "NUMBA_NUM_THREADS": "1"}
            self.logs[side] = open(self.workdir / f"{side}_stderr.txt", "wb")
            self.procs[side] = subprocess.Popen(
                [sys.executable, "-m", "lefo.realtime.endpoint", str(path)], stdin=subprocess.PIPE,
                stdout=subprocess.PIPE, stderr=self.logs[side], text=True, env=env)
        deadline = time.monotonic() + cfg.startup_timeout_s
        ports: dict[str, int] = {}
        for side, proc in self.procs.items():
            ports[side] = self._await_ready(side, proc, deadline)
        self.ports = dict(ports)
        self.t0_ns = time.perf_counter_ns() + 200_000_000  # both start 0.2 s from now
        for side, proc in self.procs.items():
            assert proc.stdin is not None
            proc.stdin.write(f"GO {cfg.bind} {ports[OTHER_SIDE[side]]} {self.t0_ns}\n")
            proc.stdin.flush()
        log.info("session started: %d rows, ports %s", n, ports)

    def _endpoint_config(self, side: str, direction: int, stop: int) -> EndpointConfig:
        cfg = self.config
        own = self.trace.side(side)[cfg.start_row:stop]
        write_npy(self.workdir / f"{side}_own.npy", own)
        model_path = None
        if cfg.method == "lefo":
            model = self.models.get(side)
            if model is None:
                raise ConfigError(f"method 'lefo' needs the {side}-side network (give --checkpoint)")
            model_path = str(model.save(self.workdir / f"{side}_lean.safetensors"))
        extra = int(round(cfg.delay_ms * 1000 / cfg.period_us))
        return EndpointConfig(
            role=_ROLE[side], side=side, own=str(self.workdir / f"{side}_own.npy"), out=str(self.workdir),
            lag=(1 if side == "human" else 0) + extra, method=cfg.method, model=model_path,
            channel=cfg.channel(direction), offset_us=0 if side == "human" else cfg.period_us // 2,
            period_us=cfg.period_us, bind=cfg.bind, max_lag=cfg.max_lag, max_early=cfg.max_lag,
            drain_ticks=int(2 * cfg.jitter_ms * 1000 / cfg.period_us) + 2, ready_timeout_s=cfg.startup_timeout_s,
            bounds=self._bounds(side), session_id=self.session_id,
            key_file=None if self.key_path is None else str(self.key_path))

    def _bounds(self, side: str) -> tuple[tuple[float, ...], tuple[float, ...]] | None:
        if self.config.guard is None:
            return None
        lo, hi = envelope(self.trace.split()[0], side, self.config.guard)
        return tuple(lo.tolist()), tuple(hi.tolist())

    def _await_ready(self, side: str, proc: subprocess.Popen, deadline: float) -> int:
        assert proc.stdout is not None
        while time.monotonic() < deadline:
            ready, _, _ = select.select([proc.stdout], [], [], max(0.0, deadline - time.monotonic()))
            if not ready:
                break
            line = proc.stdout.readline()
            if not line:
                break
            parts = line.split()
            if parts and parts[0] == "READY":
                return int(parts[1])
            if parts and parts[0] == "ERROR":
                self.terminate()
                raise LefoError(f"the {_ROLE[side]} endpoint failed to start: {line.strip()}")
        self.terminate()
        err = (self.workdir / f"{side}_stderr.txt").read_text(errors="replace")[-2000:]
        raise LefoError(f"the {_ROLE[side]} endpoint did not become ready within the timeout; its log ends:\n{err}")

    def terminate(self, sig: int = signal.SIGTERM) -> None:
        """Ask both endpoints to stop (they finish the tick, say BYE and write their reports)."""
        for proc in self.procs.values():
            if proc.poll() is None:
                proc.send_signal(sig)

    def wait(self, timeout_s: float | None = None) -> dict[str, Any]:
        """Wait for both endpoints (killing any past the timeout) and build the report."""
        limit = timeout_s if timeout_s is not None else self.config.duration_s + 30.0
        end = time.monotonic() + limit
        status: dict[str, Any] = {}
        for side, proc in self.procs.items():
            try:
                proc.wait(timeout=max(0.1, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.wait(timeout=10)
            status[side] = proc.returncode
        self.close()
        return self._report(status)

    def close(self) -> None:
        """Close the pipes and log files (after the endpoints have ended)."""
        for proc in self.procs.values():
            for stream in (proc.stdin, proc.stdout):
                if stream is not None and not stream.closed:
                    try:
                        stream.close()
                    except BrokenPipeError:
                        pass
        for fh in self.logs.values():
            fh.close()

    def _report(self, status: dict[str, Any]) -> dict[str, Any]:
        cfg = self.config
        out: dict[str, Any] = {"trace": self.trace.name, "rows": self.n_rows, "config": cfg.__dict__.copy(), "endpoints": {}}
        for side in SIDES:
            path = self.workdir / f"{side}_report.json"
            entry: dict[str, Any] = {"exit_code": status.get(side)}
            if not path.is_file():
                entry["error"] = "the endpoint died before writing its report"
                out["endpoints"][_ROLE[side]] = entry
                continue
            rep = json.loads(path.read_text())
            used = read_npy(self.workdir / f"{side}_used.npy")
            arrived = read_npy(self.workdir / f"{side}_arrived.npy")
            # the truth as it goes on the wire (float32 features): arrived rows then score exactly
            true = self.trace.side(OTHER_SIDE[side])[cfg.start_row:cfg.start_row + used.shape[0]]
            true = true.astype(np.float32).astype(np.float64)
            acc: dict[str, Any] = {}
            for name, mask in (("all", np.ones(arrived.shape, bool)), ("arrived", arrived), ("concealed", ~arrived)):
                if mask.sum() >= 2:
                    m = evaluate_all(used[mask], true[mask])
                    acc[name] = {"rows": int(mask.sum()),
                                 **{k: float(np.nanmean(v)) for k, v in m.items() if k in ("accuracy", "range_accuracy",
                                                                                          "nrmse_accuracy")}}
            runs = run_lengths(~arrived)
            entry.update(rep)
            entry["concealment"] = acc
            entry["longest_concealed_run"] = int(runs.max()) if runs.size else 0
            out["endpoints"][_ROLE[side]] = entry
        return out


def run_teleop(trace: Trace, models: dict[str, Any], config: TeleopConfig) -> dict[str, Any]:
    """Run a whole session and return its report (SIGINT/SIGTERM stop it cleanly).

    ``models``: side → :class:`~lefo.realtime.lean.LeanModel` (needed for method ``lefo``).
    """
    with tempfile.TemporaryDirectory(prefix="lefo-teleop-") as tmp:
        session = TeleopSession(trace, config, models, Path(tmp))
        previous = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
        stopped: list[int] = []

        def forward(signum: int, frame: Any) -> None:
            stopped.append(signum)
            session.terminate()

        for s in previous:
            signal.signal(s, forward)
        try:
            session.start()
            report = session.wait()
        finally:
            session.terminate()
            for proc in session.procs.values():
                if proc.poll() is None:
                    try:
                        proc.wait(timeout=10)
                    except subprocess.TimeoutExpired:
                        proc.kill()
                        proc.wait(timeout=10)
            session.close()
            for s, handler in previous.items():
                signal.signal(s, handler)
        report["interrupted"] = signal.Signals(stopped[0]).name if stopped else None
        report["problems"] = problems(report)
        report["complete"] = not report["problems"]
        return report


def problems(report: dict[str, Any]) -> list[str]:
    """Why a session did not complete (empty when both endpoints ran every row and exited 0)."""
    out = [f"interrupted by {report['interrupted']}"] if report.get("interrupted") else []
    for role, e in report["endpoints"].items():
        if "error" in e:
            out.append(f"the {role} endpoint {e['error'][len('the endpoint '):]} (exit code {e['exit_code']})")
            continue
        if e["exit_code"] != 0:
            out.append(f"the {role} endpoint exited with code {e['exit_code']}")
        if e["rows"] < report["rows"]:
            out.append(f"the {role} endpoint committed {e['rows']} of {report['rows']} rows"
                       + (f" (stopped by {e['stopped_by_signal']})" if e.get("stopped_by_signal") else ""))
    return out


def format_report(report: dict[str, Any]) -> str:
    """A short human-readable report of :func:`run_teleop`."""
    c = report["config"]
    lines = [f"lefo teleop: {report['trace']}, {report['rows']} rows ({c['duration_s']:g} s), method {c['method']}, "
             f"loss {c['loss_rate']:.0%} (mean burst {c['burst_mean']:g}), delay {c['delay_ms']:g} ms, "
             f"jitter {c['jitter_ms']:g} ms, duplicate {c['duplicate']:.0%}"]
    if report.get("problems"):
        lines.append("INCOMPLETE SESSION: " + "; ".join(report["problems"]))
    for role, e in report["endpoints"].items():
        if "error" in e:
            lines.append(f"[{role}] {e['error']} (exit code {e['exit_code']})")
            continue
        p = e["packets"]
        lines.append(f"[{role}] ({e['side']} side) ticks {e['ticks']}, rows {e['rows']}, exit {e['exit_code']}"
                     + (f", stopped by {e['stopped_by_signal']}" if e.get("stopped_by_signal") else ""))
        lines.append(f"  sent {p['sent']} (+{p['duplicated']} duplicates, {p['dropped_by_impairment']} dropped by the "
                     f"impairment stage); received {p['received']}: used {p['used']} (on time {p['on_time']}, late "
                     f"{p['late']}), duplicate {p['duplicate']}, stale {p['stale']}, reordered {p['reordered']}, "
                     f"malformed {p['malformed_total']}")
        lines.append(f"  rows lost {e['rows_lost']}, concealed {e['rows_concealed']} (longest run "
                     f"{e['longest_concealed_run']}){', OUTAGE: peer silent' if e['outage'] else ''}")
        for name, a in e["concealment"].items():
            lines.append(f"  accuracy [{name}, {a['rows']} rows]: LeFo {a.get('accuracy', float('nan')):.4f}, range "
                         f"{a.get('range_accuracy', float('nan')):.4f}, NRMSE {a.get('nrmse_accuracy', float('nan')):.4f}")
        cu = e["compute_us"]
        pu = e.get("prepare_us", {"p50": 0.0, "p99": 0.0})
        cc = e.get("compute_cpu_us", {"p50": 0.0, "p99": 0.0})
        lines.append(f"  compute per tick (wall) p50 {cu['p50']:.1f} µs, p99 {cu['p99']:.1f} µs, max {cu['max']:.1f} µs; "
                     f"CPU time p50 {cc['p50']:.1f} µs, p99 {cc['p99']:.1f} µs; concealment prepared before the "
                     f"deadline p50 {pu['p50']:.1f} µs, p99 {pu['p99']:.1f} µs")
        lines.append(f"  ticks that missed their {c['period_us'] / 1000:g} ms deadline: {e['missed_deadlines']} of {e['ticks']}")
    return "\n".join(lines)
