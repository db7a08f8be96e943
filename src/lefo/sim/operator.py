"""The human operator: voluntary intent, arm impedance, physiological tremor.

Coordinates follow Chai3D's device frame: x points out of the Falcon toward the operator
(the grip's own axis, "along the stylus"), y to the operator's right, z up; metres.

* **Intent** is a chain of minimum-jerk segments (Flash & Hogan),
  ``x(τ) = x0 + (xf − x0)(10τ³ − 15τ⁴ + 6τ⁵)``, τ = (t − t0)/D, whose peak speed is
  1.875·|xf − x0|/D. A :class:`MotionPlan` collects the segments of one trace together with
  a grip level in [0, 1] (co-contraction) and renders position, velocity and acceleration
  at the sample times in closed form.
* **Arm impedance** (:class:`OperatorParams`): mass M, damping B and stiffness K about the
  intended trajectory, both rising with grip (co-contraction), B more steeply than K so
  that stiff contact is well damped. The loop integrates the deviation
  e = x − x_intent of the hand from its intent, ``M ë + B ė + K e = F_displayed``: the
  operator tracks the intent exactly in free air (an internal model supplies the
  feed-forward) and yields to the force the device displays.
* **Tremor**: band-pass filtered Gaussian noise around a centre frequency of about 8 Hz,
  0.15–0.25 mm RMS laterally (y, z) and a fraction of that along the stylus (x), added to
  the intent so that it passes through the same impedance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from ..errors import ConfigError

__all__ = ["OperatorParams", "minimum_jerk", "MotionPlan", "tremor", "press_depth_m"]


@dataclass(frozen=True)
class OperatorParams:
    """Arm impedance and tremor of the simulated operator."""

    mass_kg: float = 0.55  # effective mass of hand, arm and Falcon grip (one measured trial)
    damping_ns_per_m: float = 6.5  # B at zero grip
    stiffness_n_per_m: float = 135.0  # K at zero grip
    stiffness_grip_gain: float = 2.0  # K scales by (1 + gain·grip), grip in [0, 1]
    damping_grip_gain: float = 4.0  # B scales by (1 + gain·grip): co-contraction damps more
    tremor_centre_hz: tuple[float, float] = (7.0, 9.5)  # centre drawn uniformly per trace
    tremor_band_ratio: float = 1.35  # pass band [f0 / ratio, f0 · ratio]
    tremor_rms_lateral_m: tuple[float, float] = (0.15e-3, 0.25e-3)  # drawn uniformly per trace
    tremor_stylus_ratio: float = 0.3  # RMS along the stylus (x) relative to lateral

    def __post_init__(self) -> None:
        for name in ("mass_kg", "damping_ns_per_m", "stiffness_n_per_m", "tremor_band_ratio"):
            if not float(getattr(self, name)) > 0:
                raise ConfigError(f"OperatorParams.{name} must be > 0; got {getattr(self, name)!r}")
        if not (self.stiffness_grip_gain >= 0 and self.damping_grip_gain >= 0
                and 0 <= self.tremor_stylus_ratio <= 1):
            raise ConfigError(
                "OperatorParams grip gains must be >= 0 and tremor_stylus_ratio in [0, 1]; got "
                f"{self.stiffness_grip_gain!r}, {self.damping_grip_gain!r}, {self.tremor_stylus_ratio!r}"
            )
        for name in ("tremor_centre_hz", "tremor_rms_lateral_m"):
            lo, hi = getattr(self, name)
            if not 0 <= lo <= hi:
                raise ConfigError(f"OperatorParams.{name} must be (low, high) with 0 <= low <= high; "
                                  f"got {(lo, hi)!r}")

    def stiffness_at(self, grip: float) -> float:
        """K (N/m) at a grip level in [0, 1]."""
        return self.stiffness_n_per_m * (1.0 + self.stiffness_grip_gain * grip)

    def damping_at(self, grip: float) -> float:
        """B (N·s/m) at a grip level in [0, 1]."""
        return self.damping_ns_per_m * (1.0 + self.damping_grip_gain * grip)


def press_depth_m(force_n: float, grip: float, operator: OperatorParams, surface_stiffness_n_per_m: float) -> float:
    """How far below a surface the intent must go for a steady contact force ``force_n``.

    Arm and surface act as springs in series: F = d · K k / (K + k), so d = F (1/K + 1/k).
    """
    return force_n * (1.0 / operator.stiffness_at(grip) + 1.0 / surface_stiffness_n_per_m)


def minimum_jerk(x0: np.ndarray, xf: np.ndarray, duration_s: float,
                 t_s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Position, velocity, acceleration of the minimum-jerk path x0 → xf at times ``t_s``.

    ``t_s`` is measured from the segment's start and clipped to [0, duration]; x0 and xf are
    vectors of the same length d; each output has shape (len(t_s), d).
    """
    if not duration_s > 0:
        raise ConfigError(f"minimum_jerk: duration_s must be > 0; got {duration_s!r}")
    x0 = np.asarray(x0, dtype=np.float64)
    dx = np.asarray(xf, dtype=np.float64) - x0
    tau = np.clip(np.asarray(t_s, dtype=np.float64) / duration_s, 0.0, 1.0)[:, None]
    # s(τ) = 10τ³ − 15τ⁴ + 6τ⁵ and its derivatives with respect to time
    s = tau**3 * (10.0 + tau * (-15.0 + 6.0 * tau))
    ds = tau**2 * (30.0 + tau * (-60.0 + 30.0 * tau)) / duration_s
    dds = tau * (60.0 + tau * (-180.0 + 120.0 * tau)) / duration_s**2
    return x0 + dx * s, dx * ds, dx * dds


class MotionPlan:
    """A chain of minimum-jerk segments in 3-D plus a grip level, built move by move.

    >>> plan = MotionPlan(start=(0.0, 0.0, 0.0))
    >>> plan.move((0.0, 0.02, 0.0), 0.5).hold(0.2)  # doctest: +ELLIPSIS
    <...MotionPlan...>
    """

    def __init__(self, start: tuple[float, float, float] | np.ndarray, grip: float = 0.0) -> None:
        self._times = [0.0]
        self._points = [np.asarray(start, dtype=np.float64).reshape(3)]
        self._grips = [float(grip)]

    @property
    def duration_s(self) -> float:
        """End time of the last segment (s)."""
        return self._times[-1]

    @property
    def position(self) -> np.ndarray:
        """Where the plan currently ends (m)."""
        return self._points[-1].copy()

    @property
    def grip(self) -> float:
        return self._grips[-1]

    def move(self, target: tuple[float, float, float] | np.ndarray, duration_s: float,
             grip: float | None = None) -> "MotionPlan":
        """Append a minimum-jerk segment to ``target`` lasting ``duration_s``; grip ramps along."""
        if not duration_s > 0:
            raise ConfigError(f"MotionPlan.move: duration_s must be > 0; got {duration_s!r}")
        g = self._grips[-1] if grip is None else float(grip)
        if not 0.0 <= g <= 1.0:
            raise ConfigError(f"MotionPlan: grip must be in [0, 1]; got {g!r}")
        self._times.append(self._times[-1] + float(duration_s))
        self._points.append(np.asarray(target, dtype=np.float64).reshape(3))
        self._grips.append(g)
        return self

    def hold(self, duration_s: float, grip: float | None = None) -> "MotionPlan":
        """Stay where the plan ends for ``duration_s`` (grip may change smoothly)."""
        return self.move(self._points[-1], duration_s, grip)

    def render(self, n: int, dt_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Intent at t = k·dt, k = 0..n−1: position (n, 3) m, velocity m/s, acceleration m/s², grip (n,).

        After the last segment the plan holds its final point.
        """
        t = np.arange(n, dtype=np.float64) * dt_s
        bounds = np.asarray(self._times)
        seg = np.clip(np.searchsorted(bounds, t, side="right") - 1, 0, len(bounds) - 2) \
            if len(bounds) > 1 else np.zeros(n, dtype=np.int64)
        pos = np.empty((n, 3))
        vel = np.zeros((n, 3))
        acc = np.zeros((n, 3))
        grip = np.empty(n)
        if len(bounds) == 1:
            pos[:] = self._points[0]
            grip[:] = self._grips[0]
            return pos, vel, acc, grip
        for k in np.unique(seg):
            rows = np.flatnonzero(seg == k)
            d = bounds[k + 1] - bounds[k]
            p, v, a = minimum_jerk(self._points[k], self._points[k + 1], d, t[rows] - bounds[k])
            g, _, _ = minimum_jerk(np.array([self._grips[k]]), np.array([self._grips[k + 1]]), d,
                                   t[rows] - bounds[k])
            pos[rows], vel[rows], acc[rows], grip[rows] = p, v, a, g[:, 0]
        return pos, vel, acc, grip


def tremor(rng: np.random.Generator, n: int, dt_s: float,
           params: OperatorParams) -> tuple[np.ndarray, np.ndarray, dict[str, float]]:
    """Physiological tremor displacement (n, 3) m, its velocity (m/s), and what was drawn.

    Gaussian white noise through a 2nd-order Butterworth band pass around a centre
    frequency f0 drawn in ``tremor_centre_hz`` (1 s of filter start-up is discarded), each
    axis scaled to its RMS: lateral (y, z) ``rms`` drawn in ``tremor_rms_lateral_m``, the
    stylus axis (x) ``tremor_stylus_ratio · rms``.
    """
    f0 = float(rng.uniform(*params.tremor_centre_hz))
    rms = float(rng.uniform(*params.tremor_rms_lateral_m))
    fs = 1.0 / dt_s
    burn = int(round(fs))
    noise = rng.standard_normal((n + burn, 3))
    band = (f0 / params.tremor_band_ratio, min(f0 * params.tremor_band_ratio, 0.45 * fs))
    sos = signal.butter(2, band, btype="bandpass", fs=fs, output="sos")
    shaped = signal.sosfilt(sos, noise, axis=0)[burn:]
    info = {"centre_hz": f0, "rms_lateral_m": rms}
    if n < 2:
        return np.zeros((n, 3)), np.zeros((n, 3)), info
    shaped /= np.sqrt(np.mean(shaped**2, axis=0))
    shaped *= np.array([params.tremor_stylus_ratio * rms, rms, rms])
    return shaped, np.gradient(shaped, dt_s, axis=0), info
