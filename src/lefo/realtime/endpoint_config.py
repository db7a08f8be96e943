"""The configuration of one endpoint process (:mod:`lefo.realtime.endpoint`): one frozen, typed
dataclass, written as JSON by the session and read back (unknown fields refused), and the
endpoint's inputs file."""

from __future__ import annotations

import dataclasses
import ipaddress
import os
import socket
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..features import SIDES
from ..network import ChannelConfig
from ..network.transport import TransportConfig
from . import packet as pk

__all__ = ["EndpointConfig", "MODES", "read_inputs", "is_loopback"]

#: What an endpoint computes: the simulator's half of the loop, or a recorded side.
MODES = ("closed-loop", "replay")
#: Arrays of an endpoint's inputs file, per mode (see :func:`read_inputs`).
_INPUTS = {"closed-loop": {"human": ("rows", "intent", "intent_v", "grip", "operator", "device", "window", "forward",
                                     "dt"),
                           "robot": ("rows", "init", "planes", "boxes", "contact", "device", "window", "backward", "dt")},
           "replay": {"human": ("own", "init", "hidden", "displayed"), "robot": ("own", "init", "hidden", "displayed")}}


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
    side: str                   # the side this endpoint plays: "human" or "robot"
    mode: str                   # "closed-loop" (the simulator's half of the loop) or "replay" (recorded rows)
    inputs: str                 # .npz of the side's inputs (see read_inputs)
    out: str                    # folder for <side>_report.json and the <side>_*.npy arrays
    method: str                 # the concealer's registered name (checked against the kernel file)
    kernel: str                 # the concealer's kernel file (lefo.realtime.kernel_file)
    channel: ChannelConfig = field(default_factory=ChannelConfig)  # the incoming direction's impairments (seeded)
    peer_channel: ChannelConfig = field(default_factory=ChannelConfig)  # the outgoing one's (its duplicates)
    transport: str = "ack:keepalive_ms=1"  # TransportConfig.spec of both directions
    slack: int = 1              # ticks of silence beyond the keep-alive interval before the value is stale
                                # (lefo.sim.runner.receiver_slacks of the link; 1 for the simulator's)
    lag_tx: int = 2             # the outgoing direction's largest delay (ticks): the peer should hold an
                                # update this long after it was sent (the concealer's k_link)
    offset_us: int = 0          # this endpoint's tick offset within the period, µs
    period_us: int = 1000       # tick period, µs (1 kHz; the simulated step stays 1 ms)
    spin_us: int = 250          # busy-wait before each deadline, µs
    bind: str = "127.0.0.1"     # address to bind (a non-loopback one needs a key)
    port: int = 0               # 0: the system picks
    drain_ticks: int = 0        # extra ticks after the last row for late packets
    ready_timeout_s: float = 60.0
    session_id: int = 0         # the id both endpoints' datagrams carry
    key_file: str | None = None  # hex session key; None: $LEFO_SESSION_KEY, else unauthenticated (loopback only)
    replay_window: int = 4096   # datagram counters remembered against replays

    def __post_init__(self) -> None:
        if self.side not in SIDES:
            raise ConfigError(f"endpoint side must be one of {SIDES}; got {self.side!r}")
        if self.mode not in MODES:
            raise ConfigError(f"endpoint mode must be one of {MODES}; got {self.mode!r}")
        for name in ("drain_ticks", "port", "spin_us", "offset_us", "slack", "lag_tx"):
            if int(getattr(self, name)) < 0:
                raise ConfigError(f"endpoint {name} must be >= 0; got {getattr(self, name)!r}")
        if self.period_us < 100:
            raise ConfigError(f"endpoint period_us must be >= 100; got {self.period_us}")
        if not 64 <= self.replay_window <= 1 << 20:
            raise ConfigError(f"endpoint replay_window must be in [64, 2**20]; got {self.replay_window}")
        if not 0 <= self.session_id <= 0xFFFFFFFF:
            raise ConfigError(f"endpoint session_id must be a uint32; got {self.session_id}")
        TransportConfig.parse(self.transport)  # a clear error now

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, obj: dict[str, Any], where: str = "endpoint config") -> EndpointConfig:
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(obj) - known)
        if unknown:
            raise ConfigError(f"{where}: unknown field(s) {unknown}; known: {sorted(known)}")
        obj = dict(obj)
        try:
            obj["channel"] = ChannelConfig(**obj.get("channel", {}))
            obj["peer_channel"] = ChannelConfig(**obj.get("peer_channel", {}))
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


def read_inputs(path: str | os.PathLike, mode: str, side: str) -> dict[str, np.ndarray]:
    """The arrays of an endpoint's inputs file (an .npz without pickles): closed loop, operator:
    rows (1,) = n, intent, intent_v (n, 3), grip (n,), operator (5,), device (3,), window (1,), forward (3,), dt (1,);
    remote: init (9,), planes, boxes, contact (6,), device, window, backward (2,), dt; replay: own
    (n, 9), init (9,) (the remote row held before the first arrival), hidden bool (9,), displayed bool
    (1,) (the hidden force is its own concealment, :meth:`lefo.conceal.replay.Boundary.displayed`)."""
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: np.ascontiguousarray(z[k]) for k in z.files}
    except (OSError, ValueError) as exc:
        raise ConfigError(f"endpoint inputs {path}: not a readable .npz ({exc}); the session writes it") from None
    missing = [k for k in _INPUTS[mode][side] if k not in arrays]
    if missing:
        raise ConfigError(f"endpoint inputs {path}: the {mode} {side} side needs {', '.join(missing)}; it holds "
                          f"{', '.join(sorted(arrays))}")
    return arrays
