"""The teleoperation link as the simulator uses it: what each direction sends, and its channel.

* **Forward** (human → robot) packets carry the device position (m) and velocity (m/s). A
  packet is sent when the velocity leaves its Weber deadband (10 % with an absolute floor,
  :mod:`lefo.network.deadband`) *or* the position has moved more than ``position_cap_m``
  from the last sent position. The cap bounds how far the robot's goal can drift from the
  device during slow, steady motion, which the velocity rule alone would not send.
* **Backward** (robot → human) packets carry the contact force (N), Weber 10 % with a floor.
* Each direction has a :class:`lefo.network.channel.ChannelConfig` (default: 1 ms constant
  delay plus uniform jitter of mean 0.5 ms, so 1 or 2 ticks at 1 kHz, no loss). The channel
  seeds are drawn from the trace's generator (the ``seed`` fields given here are replaced),
  so one simulation seed fixes everything. The receivers hold the newest packet (ZOH).
* The backward direction needs at least one tick of delay (``delay_ms`` ≥ 0.5): the force
  computed at tick t is displayed at tick t + 1 at the earliest.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..network.channel import Channel, ChannelConfig, arrival_table
from ..network.deadband import DeadbandConfig

__all__ = ["LinkParams", "Schedules", "draw_schedules"]


@dataclass(frozen=True)
class LinkParams:
    """Deadband triggers and channel impairments of both directions."""

    velocity_deadband: DeadbandConfig = DeadbandConfig(k=0.1, floor=0.01)  # m/s, forward
    position_cap_m: float = 0.1e-3  # forward: also send when the position moved this far (m)
    force_deadband: DeadbandConfig = DeadbandConfig(k=0.1, floor=0.05)  # N, backward
    forward: ChannelConfig = ChannelConfig(delay_ms=1.0, jitter_ms=0.5)
    backward: ChannelConfig = ChannelConfig(delay_ms=1.0, jitter_ms=0.5)

    def __post_init__(self) -> None:
        for name, cls in (("velocity_deadband", DeadbandConfig), ("force_deadband", DeadbandConfig),
                          ("forward", ChannelConfig), ("backward", ChannelConfig)):
            if not isinstance(getattr(self, name), cls):
                raise ConfigError(f"LinkParams.{name} must be a {cls.__name__}; got "
                                  f"{type(getattr(self, name)).__name__}")
        if not (math.isfinite(self.position_cap_m) and self.position_cap_m > 0):
            raise ConfigError(f"LinkParams.position_cap_m must be a positive length in m; "
                              f"got {self.position_cap_m!r}")
        if self.backward.delay_ms < 0.5:
            raise ConfigError(
                f"LinkParams.backward.delay_ms must be >= 0.5 ms (at least one 1 ms tick: the "
                f"force computed at tick t reaches the hand at t + 1 at the earliest); got "
                f"{self.backward.delay_ms!r}"
            )

    def to_dict(self) -> dict[str, Any]:
        return {
            "forward": {"velocity_deadband": dataclasses.asdict(self.velocity_deadband),
                        "position_cap_m": self.position_cap_m,
                        "channel": dataclasses.asdict(self.forward)},
            "backward": {"force_deadband": dataclasses.asdict(self.force_deadband),
                         "channel": dataclasses.asdict(self.backward)},
        }


@dataclass(frozen=True)
class Schedules:
    """Arrival ticks (−1 = lost) of each direction and the per-tick tables the loop reads."""

    forward: ChannelConfig
    backward: ChannelConfig
    forward_arrival: np.ndarray  # int64 (n,)
    backward_arrival: np.ndarray
    forward_table: tuple[np.ndarray, np.ndarray]  # (starts (n+1,), packets) from arrival_table
    backward_table: tuple[np.ndarray, np.ndarray]


def draw_schedules(link: LinkParams, n: int, dt_s: float, rng: np.random.Generator) -> Schedules:
    """Seed both channels from ``rng`` and draw their delivery schedules for n ticks."""
    fwd = dataclasses.replace(link.forward, seed=int(rng.integers(0, 2**62)))
    bwd = dataclasses.replace(link.backward, seed=int(rng.integers(0, 2**62)))
    fa = Channel(fwd).schedule(n, dt_s)
    ba = Channel(bwd).schedule(n, dt_s)
    return Schedules(fwd, bwd, fa, ba, arrival_table(fa, n), arrival_table(ba, n))
