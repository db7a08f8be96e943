"""The haptic device: a Novint Falcon as Chai3D drives it.

* Workspace: the vendor's cube, ±5 cm per axis about the centre (chosen over Chai3D's
  nominal 4 cm radius because it is the mechanical limit; the hand is stopped there).
* Position resolution: 400 dpi, i.e. 25.4 mm / 400 = 63.5 µm per count; reported positions
  are whole multiples of it.
* Velocity: Chai3D's estimate, the backward difference of the reported position over a
  15 ms window, v[t] = (p[t] − p[t − 15]) / 0.015 s at 1 kHz. Before the recording starts the
  device rests at its first position, so p[t − 15] is p[0] for t < 15. (This is why velocity
  traces are smooth and about 7.5 ms late; at 1 kHz a one-sample difference of 63.5 µm steps
  would be pure noise.)
* Force: clamped to 8 N (the vector's norm) by the driver.

The ``@njit`` helpers are used inside the simulator's 1 kHz loop; the NumPy function
:func:`backward_difference_velocity` is the same rule for whole arrays.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..errors import ConfigError

__all__ = [
    "FalconParams", "backward_difference_velocity", "quantise", "clamp_norm",
    "velocity_window_samples",
]


@dataclass(frozen=True)
class FalconParams:
    """Novint Falcon limits (Chai3D's figures)."""

    workspace_half_width_m: float = 0.05  # cube ±5 cm per axis
    resolution_m: float = 25.4e-3 / 400.0  # 400 dpi = 63.5 µm
    velocity_window_s: float = 0.015  # Chai3D's backward-difference window
    max_force_n: float = 8.0

    def __post_init__(self) -> None:
        for name in ("workspace_half_width_m", "velocity_window_s", "max_force_n"):
            if not float(getattr(self, name)) > 0:
                raise ConfigError(f"FalconParams.{name} must be > 0; got {getattr(self, name)!r}")
        if not float(self.resolution_m) >= 0:
            raise ConfigError(f"FalconParams.resolution_m must be >= 0 (0 = no quantisation); "
                              f"got {self.resolution_m!r}")


def velocity_window_samples(params: FalconParams, dt_s: float) -> int:
    """The velocity window in samples (15 at 1 kHz)."""
    w = int(round(params.velocity_window_s / dt_s))
    if w < 1:
        raise ConfigError(f"velocity window {params.velocity_window_s} s is shorter than one "
                          f"sample of {dt_s} s")
    return w


def backward_difference_velocity(position_m: np.ndarray, window: int, dt_s: float) -> np.ndarray:
    """v[t] = (p[t] − p[max(t − window, 0)]) / (window · dt): Chai3D's velocity, (n, d) m/s."""
    p = np.asarray(position_m, dtype=np.float64)
    past = p[np.maximum(np.arange(p.shape[0]) - window, 0)]
    return (p - past) / (window * dt_s)


@njit(cache=True, nogil=True)
def quantise(x, resolution, half_width):  # pragma: no cover - compiled
    """Nearest multiple of ``resolution`` not beyond ±``half_width`` (scalar, m)."""
    if resolution <= 0.0:
        return x
    q = resolution * math.floor(x / resolution + 0.5)
    if q > half_width:
        q -= resolution
    elif q < -half_width:
        q += resolution
    return q


@njit(cache=True, nogil=True)
def clamp_norm(fx, fy, fz, limit):  # pragma: no cover - compiled
    """Scale the vector down to norm ``limit`` when it is longer (direction kept)."""
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    if norm > limit:
        s = limit / norm
        return fx * s, fy * s, fz * s
    return fx, fy, fz
