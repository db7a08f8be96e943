"""A live teleoperation session: operator and remote endpoints as two processes over UDP.

Two modes (each output names its mode, and in replay the boundary):

- ``closed-loop`` (``lefo teleop --closed-loop``, a simulated ``dataset``): the operator process
  runs the simulator's operator and device (the dataset's intent, arm impedance, device
  quantisation and velocity filter), the remote process the environment (finger proxy, contact
  force); each displays or follows what its receiver used, so a concealed packet changes what
  happens next on both ends (:func:`lefo.sim.step.operator_tick` / ``remote_tick``).
- ``replay``: each endpoint replays its side of a recorded trace (every row a packet) and conceals
  behind the information boundary (:class:`lefo.conceal.replay.Boundary`).

Both run the simulator's deadband transport (:mod:`lefo.network.transport`; default the closed
loop's, :data:`lefo.conceal.loop.DEFAULT_TRANSPORT`) on the simulator's link (1 ms delay + 0.5 ms
uniform jitter unless told otherwise) with a seeded impairment stage in each sender, and conceal
with any registered method: its kernel is fitted here (:mod:`lefo.realtime.session_setup`) and
shipped to each endpoint as a kernel file (:mod:`lefo.realtime.kernel_file`). The remote ticks half
a period after the operator; a slot's packet reaches the peer at the tick the channel's schedule
says, so a session whose every packet is on time computes what its in-process twin computes
(reported beside it, with hold's figures: :mod:`lefo.realtime.teleop_report`).

The endpoints are started with ``subprocess`` (``python -m lefo.realtime.endpoint``; no
pickling), talk to the session over their standard streams, write their outputs to a
temporary folder, and the session scores them. Every wait has a timeout; SIGINT / SIGTERM to the
session are passed on to both endpoints, which stop cleanly.

Every session has its own random id and, unless told otherwise, its own random 256-bit key
(written, mode 0600, into the session's temporary folder and handed to both endpoints by
path): every datagram is authenticated with HMAC-SHA-256 (see :mod:`lefo.realtime.packet`).
A key can also be given (``key_file``, or ``$LEFO_SESSION_KEY``) so that endpoints on two
hosts share it. A session without authentication binds only loopback. The report says
whether the session completed (both endpoints exited 0 and committed every row).
"""

from __future__ import annotations

import dataclasses
import io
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

from .. import registry
from .._files import jsonable, write_bytes
from ..conceal.kernel import hold_kernel
from ..conceal.loop import DEFAULT_TRANSPORT, lossy_link
from ..conceal.replay import DEFAULT_BOUNDARY, Boundary
from ..errors import ConfigError, LefoError
from ..features import OTHER_SIDE, SIDES
from ..network import Channel, ChannelConfig
from ..network.transport import TransportConfig
from ..sim import get_scenario
from ..sim.link import LinkParams
from ..sim.runner import loop_inputs
from ..trace import Trace
from . import packet as pk
from ._files import read_npy, write_json
from .endpoint import MODES, EndpointConfig, is_loopback
from .kernel_file import save_kernel
from .session_setup import (closed_inputs, closed_sides, in_process, replay_inputs, replay_sides, session_kernels,
                            slacks)
from .teleop_report import ROLE, format_report, problems, score_endpoints

__all__ = ["TeleopConfig", "TeleopSession", "run_teleop", "problems", "format_report"]

log = logging.getLogger(__name__)

_LINK = LinkParams()  # the simulator's link: its delays are the session's defaults


@dataclass(frozen=True)
class TeleopConfig:
    """Settings of one session (both directions share the impairment model, seeds differ).

    duration_s: seconds of session (replay: of trace from ``start_row``; closed loop: simulated).
    mode: ``replay`` or ``closed-loop`` (needs ``dataset``).
    dataset / sim_seed: closed loop: the simulated dataset and its seed (intent, tremor, channel seeds).
    loss_rate / burst_mean: 1 → Bernoulli, > 1 → Gilbert–Elliott (mean loss run in packets).
    delay_ms / jitter_ms: one-way delay and mean uniform jitter, ms (None: the simulator's link,
        1 ms and 0.5 ms); the backward delay must be at least 0.5 ms (one tick).
    duplicate: probability a packet is sent twice.
    seed: replay: the channel seeds (forward seed + 1, backward seed).
    method: a registered method (``lefo`` / ``mse`` from a checkpoint's networks).
    transport: the deadband transport, ``TransportConfig.parse`` text (default the closed loop's).
    boundary: replay: the own features a receiver may not see while concealing.
    bind: address both endpoints bind (loopback unless told otherwise).
    period_us: the wall-clock tick (the simulated step stays 1 ms; a longer tick gives a loaded
        machine room to keep the schedule).
    guard: envelope margin every concealment is clipped to; None: unguarded.
    key_file: a file holding the session key as hex (both hosts use the same); None: the key
        in ``$LEFO_SESSION_KEY``, else a fresh random one for this session.
    authenticate: False sends untagged datagrams (loopback only; for measurements).
    """

    duration_s: float = 2.0
    mode: str = "replay"
    dataset: str | None = None
    sim_seed: int = 0
    start_row: int = 0
    loss_rate: float = 0.0
    burst_mean: float = 1.0
    delay_ms: float | None = None
    jitter_ms: float | None = None
    duplicate: float = 0.0
    seed: int = 0
    method: str = "lefo"
    transport: str = DEFAULT_TRANSPORT.spec
    boundary: Boundary = DEFAULT_BOUNDARY
    bind: str = "127.0.0.1"
    period_us: int = 1000
    startup_timeout_s: float = 120.0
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
        if self.mode not in MODES:
            raise ConfigError(f"mode must be one of {MODES}; got {self.mode!r}")
        if self.mode == "closed-loop" and self.dataset is None:
            raise ConfigError("--closed-loop needs a simulated --dataset (a recorded trace can only be replayed)")
        registry.get(self.method)  # lists the registered names
        TransportConfig.parse(self.transport)
        if not isinstance(self.boundary, Boundary):
            raise ConfigError(f"boundary must be a lefo.conceal.replay.Boundary; got {type(self.boundary).__name__}")
        if not self.authenticate and not is_loopback(self.bind):
            raise ConfigError(f"refusing to bind {self.bind!r} without authentication: any host that reaches the ports "
                              f"could inject samples. Bind 127.0.0.1, or keep authentication on (the default)")
        if self.key_file is not None and not self.authenticate:
            raise ConfigError("a key file was given with authentication off: drop one of them")
        self.link()  # the backward delay's check

    @property
    def delay(self) -> tuple[float, float]:
        """(delay ms, jitter ms) in effect."""
        return (_LINK.forward.delay_ms if self.delay_ms is None else float(self.delay_ms),
                _LINK.forward.jitter_ms if self.jitter_ms is None else float(self.jitter_ms))

    def link(self) -> LinkParams:
        """The simulator's link with this session's delay, jitter and loss (replay: seeded here;
        closed loop: the simulator reseeds it from ``sim_seed``)."""
        delay, jitter = self.delay
        loss = "none" if self.loss_rate == 0 else ("bernoulli" if self.burst_mean == 1 else "gilbert_elliott")
        base = LinkParams(forward=ChannelConfig(delay_ms=delay, jitter_ms=jitter, seed=self.seed + 1),
                          backward=ChannelConfig(delay_ms=delay, jitter_ms=jitter, seed=self.seed))
        return lossy_link(loss, self.loss_rate, self.burst_mean, base)

    def to_json(self) -> dict[str, Any]:
        return jsonable(dataclasses.asdict(self))


@dataclass
class TeleopSession:
    """Two running endpoints. ``start()`` → ``wait()`` → ``report``; ``terminate()`` stops both.

    ``trace``: the recording replayed (replay mode; None in closed loop)."""

    trace: Trace | None
    config: TeleopConfig
    models: dict[str, Any]  # side → LeanModel (methods lefo / mse) or nothing
    workdir: Path
    procs: dict[str, subprocess.Popen] = field(default_factory=dict)
    logs: dict[str, Any] = field(default_factory=dict)
    t0_ns: int = 0
    n_rows: int = 0
    ports: dict[str, int] = field(default_factory=dict)  # side → UDP port its endpoint bound
    session_id: int = 0
    key_path: Path | None = None  # the session key's file (None: unauthenticated)
    twin: dict[str, dict[str, Any]] = field(default_factory=dict)  # "method" / "hold" → side → arrays
    truth: dict[str, np.ndarray] = field(default_factory=dict)  # replay: side → the remote rows it receives
    source: str = ""

    def _key(self) -> Path | None:
        cfg = self.config
        if not cfg.authenticate:
            return None
        if cfg.key_file is not None:
            pk.read_key(cfg.key_file)  # a clear error now rather than in both endpoints
            return Path(cfg.key_file).resolve()
        key = pk.read_key(None) or pk.new_key()
        return pk.write_key(self.workdir / "session.key", key)

    def _prepare(self) -> dict[str, tuple[dict[str, np.ndarray], dict[str, ChannelConfig], Any]]:
        """side → (its inputs, sending side → channel, its kernel); fills the in-process twin."""
        cfg = self.config
        transport = TransportConfig.parse(cfg.transport)
        n = int(round(cfg.duration_s * 1000.0))
        if cfg.mode == "closed-loop":
            self.source = cfg.dataset
            scenario = get_scenario(cfg.dataset)
            inputs = loop_inputs(scenario, cfg.sim_seed, cfg.duration_s, link=cfg.link())
            kernels = session_kernels(cfg.method, cfg.mode, models=self.models, guard=cfg.guard, transport=transport,
                                      link=cfg.link(), dataset=cfg.dataset, seed=cfg.sim_seed, duration_s=cfg.duration_s)
            # the device's first row (no packet can have arrived at tick 0): the remote's goal and proxy start there
            init = closed_sides(inputs, np.zeros(9), {s: hold_kernel(s) for s in SIDES}, transport)["human"]
            init.tick(0)
            channels = {"human": inputs.schedules.forward, "robot": inputs.schedules.backward}
            def make(ks: dict[str, Any]) -> dict[str, Any]:
                return closed_sides(inputs, init.rows_tx[0], ks, transport)
            arrays = closed_inputs(inputs, init.rows_tx[0])
        else:
            trace = self._replayed(n)
            kernels = session_kernels(cfg.method, cfg.mode, models=self.models, guard=cfg.guard, transport=transport,
                                      link=cfg.link(), fit_trace=self.trace.slice(0, self.trace.split_indices()[1]))
            link = cfg.link()
            channels = {"human": link.forward, "robot": link.backward}
            def make(ks: dict[str, Any]) -> dict[str, Any]:
                return replay_sides(trace, ks, transport, link, cfg.boundary)
            arrays = replay_inputs(trace, cfg.boundary)
            self.truth = {s: trace.side(OTHER_SIDE[s]) for s in SIDES}
        arrival = {"forward": Channel(channels["human"]).schedule(n), "backward": Channel(channels["robot"]).schedule(n)}
        for name, ks in (("method", kernels), ("hold", {s: hold_kernel(s, kernels[s].fp[:9], kernels[s].fp[9:18])
                                                          for s in SIDES})):
            sides = in_process(make(ks), arrival)
            self.twin[name] = {s: {"used": sides[s].used, "state": sides[s].state, "rows": sides[s].rows_tx}
                               for s in SIDES}
        dup = {s: dataclasses.replace(c, duplicate=cfg.duplicate) for s, c in channels.items()}
        self.n_rows = n
        return {s: (arrays[s], dup, kernels[s]) for s in SIDES}

    def _replayed(self, n: int) -> Trace:
        cfg = self.config
        if self.trace is None:
            raise ConfigError("a replay session needs a trace (give --dataset or --trace)")
        stop = cfg.start_row + n
        if stop > len(self.trace):
            raise ConfigError(f"trace {self.trace.name!r} has {len(self.trace)} rows; a {cfg.duration_s:g} s session "
                              f"from row {cfg.start_row} needs {stop} (shorten --duration)")
        self.source = self.trace.name
        return self.trace.slice(cfg.start_row, stop)

    def start(self) -> None:
        cfg = self.config
        prepared = self._prepare()
        self.session_id = pk.new_session_id()
        self.key_path = self._key()
        for side in ("human", "robot"):
            path = self.workdir / f"{side}_config.json"
            write_json(path, self._endpoint_config(side, *prepared[side]).to_json())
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
        log.info("session started: %d rows, ports %s", self.n_rows, ports)

    def _endpoint_config(self, side: str, arrays: dict[str, np.ndarray], channels: dict[str, ChannelConfig],
                         kernel: Any) -> EndpointConfig:
        """``channels``: sending side → its direction's channel (the receiver's ingress stage applies it)."""
        cfg = self.config
        inputs = self.workdir / f"{side}_inputs.npz"
        buf = io.BytesIO()
        np.savez(buf, **arrays)
        write_bytes(inputs, buf.getvalue())
        kernel_path = save_kernel(kernel, self.workdir / f"{side}_kernel.safetensors")
        half = cfg.period_us // 2
        return EndpointConfig(
            role=ROLE[side], side=side, mode=cfg.mode, inputs=str(inputs), out=str(self.workdir), method=kernel.name,
            kernel=str(kernel_path), channel=channels[OTHER_SIDE[side]], peer_channel=channels[side],
            transport=cfg.transport, slack=slacks(cfg.link())[side], lag_tx=slacks(cfg.link())[OTHER_SIDE[side]] + 1,
            offset_us=0 if side == "human" else half,
            period_us=cfg.period_us, bind=cfg.bind,
            drain_ticks=int(2 * cfg.delay[1] + cfg.delay[0]) + 3, ready_timeout_s=cfg.startup_timeout_s,
            session_id=self.session_id, key_file=None if self.key_path is None else str(self.key_path))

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
        delay, jitter = cfg.delay
        out: dict[str, Any] = {"mode": cfg.mode, "source": self.source, "rows": self.n_rows, "config": cfg.to_json(),
                               "boundary": cfg.boundary.describe() if cfg.mode == "replay" else None,
                               "link": {"delay_ms": delay, "jitter_ms": jitter}, "endpoints": {}}
        live: dict[str, dict[str, np.ndarray]] = {}
        for side in SIDES:
            path = self.workdir / f"{side}_report.json"
            entry: dict[str, Any] = {"exit_code": status.get(side)}
            if path.is_file():
                entry.update(json.loads(path.read_text()))
                live[side] = {k: read_npy(self.workdir / f"{side}_{k}.npy") for k in ("used", "state", "rows")}
            else:
                entry["error"] = "the endpoint died before writing its report"
            out["endpoints"][ROLE[side]] = entry
        score_endpoints(out["endpoints"], live, self.truth if cfg.mode == "replay" else None, self.twin)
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


