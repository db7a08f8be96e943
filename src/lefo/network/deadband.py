"""Weber-rule perceptual deadband codec (vector form with an absolute floor).

A haptic sample x (a 3-vector: one feature group, e.g. velocity in m/s or force in N) is
sent only when it leaves a sphere around the last sent vector:

    send  ⇔  ‖x − x_last‖₂ > max(k · ‖x_last‖₂, floor)

k is Weber's relative just-noticeable difference (0.1 = 10 % for velocity and force in the
paper) and ``floor`` an absolute threshold in the signal's own units, so that noise around
zero (where k·‖x_last‖ → 0) is not sent at every tick. The receiver holds the last value it
got (zero-order hold). The first sample is always sent.

The decision is an inherently sequential recursion (what counts as "last sent" depends on
every earlier decision), so it runs as a numba kernel. :func:`weber_should_send` and
:func:`deadband_step` are ``@njit`` functions and may be called from other jitted code
(the simulator's 1 kHz loop) as well as from Python.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from lefo.errors import ConfigError, DataError

__all__ = [
    "DeadbandConfig",
    "DeadbandEncoder",
    "weber_should_send",
    "deadband_step",
    "deadband_mask",
    "apply_deadband",
    "packet_rate_reduction",
]

logger = logging.getLogger(__name__)


@dataclass(frozen=True)
class DeadbandConfig:
    """Thresholds of the Weber deadband.

    k: relative threshold (dimensionless; 0.1 = 10 % of the last sent vector's norm).
    floor: absolute threshold in the signal's units (m/s for velocity, N for force); the
        effective threshold is ``max(k·‖x_last‖, floor)``. 0 disables it.
    """

    k: float = 0.1
    floor: float = 0.0

    def __post_init__(self) -> None:
        for name in ("k", "floor"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, (int, float, np.floating, np.integer)):
                raise ConfigError(
                    f"DeadbandConfig.{name} must be a real number >= 0; got {value!r} "
                    f"({type(value).__name__})"
                )
            if not math.isfinite(float(value)) or float(value) < 0.0:
                raise ConfigError(
                    f"DeadbandConfig.{name} must be a finite number >= 0; got {value!r}. "
                    f"Use e.g. {name}={0.1 if name == 'k' else 0.0}."
                )
            object.__setattr__(self, name, float(value))


@njit(cache=True, nogil=True)
def weber_should_send(x, last_sent, k, floor):  # pragma: no cover - compiled
    """True when ``‖x − last_sent‖₂ > max(k·‖last_sent‖₂, floor)`` (1-D float64 arrays)."""
    d2 = 0.0
    n2 = 0.0
    for i in range(x.shape[0]):
        diff = x[i] - last_sent[i]
        d2 += diff * diff
        n2 += last_sent[i] * last_sent[i]
    # Weber rule: |x − x_last| > k |x_last|, with an absolute floor
    threshold = max(k * math.sqrt(n2), floor)
    return math.sqrt(d2) > threshold


@njit(cache=True, nogil=True)
def deadband_step(x, last_sent, k, floor):  # pragma: no cover - compiled
    """One encoder step: decide, and copy ``x`` into ``last_sent`` in place when sending."""
    if weber_should_send(x, last_sent, k, floor):
        for i in range(x.shape[0]):
            last_sent[i] = x[i]
        return True
    return False


@njit(cache=True, nogil=True)
def _mask_kernel(signal, k, floor, sent):  # pragma: no cover - compiled
    n, d = signal.shape
    last = np.empty(d, dtype=np.float64)
    for j in range(d):
        last[j] = signal[0, j]
    sent[0] = True
    for t in range(1, n):
        sent[t] = deadband_step(signal[t], last, k, floor)


def _as_signal(signal: object, name: str = "signal") -> np.ndarray:
    arr = np.asarray(signal, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2:
        raise DataError(
            f"{name} must be an array of shape (n, d) (n samples of a d-vector, e.g. d=3 for "
            f"one feature group); got shape {arr.shape}."
        )
    if not np.isfinite(arr).all():
        row = int(np.flatnonzero(~np.isfinite(arr).all(axis=1))[0])
        raise DataError(
            f"{name} must be finite; row {row} holds {arr[row].tolist()}. "
            "Remove or interpolate NaN/inf samples before applying the deadband."
        )
    return np.ascontiguousarray(arr)


def deadband_mask(signal: np.ndarray, config: DeadbandConfig) -> np.ndarray:
    """Which samples of ``signal`` (n, d) the Weber deadband sends: bool (n,); the first is True.

    A 1-D signal is treated as (n, 1) (the scalar rule ``|x − x_last| > k|x_last|``).
    """
    arr = _as_signal(signal)
    sent = np.zeros(arr.shape[0], dtype=np.bool_)
    if arr.shape[0] == 0:
        return sent
    _mask_kernel(arr, config.k, config.floor, sent)
    return sent


def apply_deadband(signal: np.ndarray, config: DeadbandConfig) -> tuple[np.ndarray, np.ndarray]:
    """Deadband-code ``signal`` (n, d) and reconstruct it as a receiver with zero-order hold would.

    Returns ``(held, sent)``: ``held[t]`` is the last sent sample at or before t (exactly the
    sent values, no interpolation) with the input's shape, and ``sent`` the bool (n,) mask.
    A lossless, zero-delay link is assumed; see :mod:`lefo.network.channel` for the rest.
    """
    original = np.asarray(signal, dtype=np.float64)
    arr = _as_signal(signal)
    sent = deadband_mask(arr, config)
    if arr.shape[0] == 0:
        return arr.reshape(original.shape).copy(), sent
    # index of the last sent sample at or before t
    last_index = np.maximum.accumulate(np.where(sent, np.arange(arr.shape[0]), 0))
    held = arr[last_index].reshape(original.shape)
    logger.debug("deadband k=%g floor=%g sent %d of %d samples", config.k, config.floor,
                 int(sent.sum()), sent.size)
    return held, sent


def packet_rate_reduction(sent: np.ndarray) -> float:
    """Fraction of samples *not* sent (0 = every sample sent, 0.9 = 90 % fewer packets)."""
    mask = np.asarray(sent)
    if mask.dtype != np.bool_ or mask.ndim != 1:
        raise DataError(
            f"sent must be a 1-D bool array (the deadband's send mask); got dtype {mask.dtype} "
            f"and shape {mask.shape}."
        )
    if mask.size == 0:
        raise DataError("sent is empty: the packet-rate reduction of zero samples is undefined.")
    return 1.0 - float(np.count_nonzero(mask)) / mask.size


class DeadbandEncoder:
    """Stateful sender side of the deadband, one sample at a time (e.g. a live 1 kHz loop).

    ``step(x)`` returns whether ``x`` is sent; the first sample after construction or
    :meth:`reset` is always sent. Steps with a C-contiguous float64 array of length ``dim``
    allocate no arrays (about 0.7 µs a step from Python); other inputs (lists, float32)
    are copied into an internal buffer. Non-finite samples are not checked here (a NaN
    after the first sample is never sent); inside a jitted loop call :func:`deadband_step` directly.
    """

    def __init__(self, config: DeadbandConfig, dim: int = 3) -> None:
        if not isinstance(config, DeadbandConfig):
            raise ConfigError(f"config must be a DeadbandConfig; got {type(config).__name__}.")
        if isinstance(dim, bool) or not isinstance(dim, (int, np.integer)) or dim < 1:
            raise ConfigError(f"dim must be a positive integer (vector length); got {dim!r}.")
        self.config = config
        self.dim = int(dim)
        self._k = config.k
        self._floor = config.floor
        self._last = np.zeros(self.dim, dtype=np.float64)
        self._buffer = np.zeros(self.dim, dtype=np.float64)
        self._started = False

    def reset(self) -> None:
        """Forget the last sent value: the next sample is sent unconditionally."""
        self._last[:] = 0.0
        self._started = False

    @property
    def last_sent(self) -> np.ndarray | None:
        """A copy of the last sent vector, or None before the first step."""
        return self._last.copy() if self._started else None

    def step(self, x: np.ndarray) -> bool:
        """Decide whether to send ``x`` (length ``dim``); updates ``last_sent`` only when sending."""
        if not (isinstance(x, np.ndarray) and x.dtype == np.float64 and x.shape == (self.dim,)
                and x.flags.c_contiguous):
            arr = np.asarray(x, dtype=np.float64)
            if arr.shape != (self.dim,):
                raise DataError(
                    f"DeadbandEncoder.step expects a vector of length {self.dim}; "
                    f"got shape {arr.shape}."
                )
            self._buffer[:] = arr
            x = self._buffer
        if not self._started:
            self._last[:] = x
            self._started = True
            return True
        return bool(deadband_step(x, self._last, self._k, self._floor))
