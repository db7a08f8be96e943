"""Input / target normalisation from the training part only, and the target form.

Two target forms (``TrainConfig.target``):

- ``"absolute"`` (the paper's literal setup): the network maps the normalised window to the
  normalised next sample, ``pred = y·out_std + out_mean``.
- ``"residual"``: every window sample is expressed relative to the newest sample of the
  target side (row t−1; ``ref``), and the network predicts the increment
  ``s[t] − s[t−1]``: ``pred = ref + y·out_std + out_mean``. At 1 kHz consecutive samples are
  nearly equal, so the absolute form spends its capacity reproducing hold-last-sample;
  the residual form starts from hold and learns only what changes.

Zero-variance features (force is constant 0 in free air) keep std 1, so they never divide
by zero; a target feature that is constant over the training part has nothing to learn
from, so its output scale is 0 (``out_scale``): its prediction is ``ref + out_mean``, i.e.
hold the last sample (residual) or the training constant (absolute), whatever the network says.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, DataError
from ..features import FEATURES, N_FEATURES
from ..windows import WindowSpec, Windows

__all__ = ["Normaliser", "TARGET_FORMS", "reference", "safe_std", "is_constant"]

TARGET_FORMS: tuple[str, str] = ("residual", "absolute")


def is_constant(x: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Columns whose standard deviation is (numerically) zero."""
    std = x.std(axis=0)
    return (std <= 1e-12) | (std <= 1e-9 * np.abs(mean))


def safe_std(x: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Column standard deviations with (near-)constant columns set to 1."""
    return np.where(is_constant(x, mean), 1.0, x.std(axis=0))


def reference(human_win: np.ndarray, robot_win: np.ndarray, target_side: str, target: str) -> np.ndarray:
    """(m, 9) the reference each prediction is made relative to: the target side's newest
    sample (row t−1) for ``"residual"``, zeros for ``"absolute"``."""
    last = (robot_win if target_side == "robot" else human_win)[:, -1, :]
    return last if target == "residual" else np.zeros_like(last)


@dataclass(frozen=True, eq=False)
class Normaliser:
    """Statistics of the training part: inputs (input_dim,), targets (9,), all float64.

    z = (x − in_mean) / in_std with x = flatten(windows) − tile(ref); y = (s − ref − out_mean) / out_std;
    pred = ref + y·out_scale + out_mean, where out_scale = out_std except 0 for target features
    that were constant in training.
    """

    in_mean: np.ndarray
    in_std: np.ndarray
    out_mean: np.ndarray
    out_std: np.ndarray
    target: str = "residual"
    out_constant: np.ndarray | None = None  # (9,) bool: target features constant in training

    def __post_init__(self) -> None:
        if self.target not in TARGET_FORMS:
            raise ConfigError(f"target must be one of {TARGET_FORMS}; got {self.target!r}")
        for name in ("in_mean", "in_std", "out_mean", "out_std"):
            a = np.ascontiguousarray(getattr(self, name), dtype=np.float64)
            a.setflags(write=False)
            object.__setattr__(self, name, a)
        if self.in_mean.shape != self.in_std.shape or self.out_mean.shape != (N_FEATURES,) \
                or self.out_std.shape != (N_FEATURES,):
            raise ConfigError(
                f"normaliser shapes do not match: in {self.in_mean.shape}/{self.in_std.shape}, "
                f"out {self.out_mean.shape}/{self.out_std.shape} (expected out ({N_FEATURES},))"
            )
        constant = np.zeros(N_FEATURES, bool) if self.out_constant is None else np.asarray(self.out_constant, bool)
        if constant.shape != (N_FEATURES,):
            raise ConfigError(f"out_constant must have shape ({N_FEATURES},); got {constant.shape}")
        constant = constant.copy()
        constant.setflags(write=False)
        object.__setattr__(self, "out_constant", constant)
        if (self.in_std <= 0).any() or (self.out_std <= 0).any():
            raise ConfigError("normaliser standard deviations must be > 0")

    @classmethod
    def fit(cls, windows: Windows, spec: WindowSpec, target: str = "residual") -> "Normaliser":
        """Statistics of one side's training windows."""
        if target not in TARGET_FORMS:
            raise ConfigError(f"target must be one of {TARGET_FORMS}; got {target!r}")
        if len(windows) < 2:
            raise DataError(f"normalisation needs at least 2 training windows; got {len(windows)}")
        ref = reference(windows.human, windows.robot, spec.target_side, target)
        x = spec.flatten(windows.human, windows.robot) - _tile(ref, spec)
        y = windows.target - ref
        in_mean, out_mean = x.mean(axis=0), y.mean(axis=0)
        return cls(in_mean, safe_std(x, in_mean), out_mean, safe_std(y, out_mean), target,
                   out_constant=is_constant(y, out_mean))

    @property
    def out_scale(self) -> np.ndarray:
        """(9,) multiplier of the network's mean outputs: out_std, 0 for constant targets."""
        return np.where(self.out_constant, 0.0, self.out_std)

    def to_json(self) -> dict:
        return {"target": self.target, "features": list(FEATURES)}


def _tile(ref: np.ndarray, spec: WindowSpec) -> np.ndarray:
    # (m, 9) → (m, input_dim): the same reference subtracted from every window row.
    return np.tile(ref, spec.human_rows + spec.robot_rows)
