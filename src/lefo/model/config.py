"""The training configuration: everything that decides a training run (:class:`TrainConfig`).

Its own module so that the code that trains (trainer, game, train) and the code that reads a
checkpoint's config import it without importing each other. The window fields are the
:class:`~lefo.windows.WindowSpec` of the run (``spec(side)``): every method compared with a
trained pair is built with that spec.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from ..errors import ConfigError
from ..windows import WindowSpec
from .normalise import TARGET_FORMS

__all__ = ["TrainConfig"]


@dataclass(frozen=True)
class TrainConfig:
    """Everything that decides a training run. Defaults are the paper's where it gives one."""

    window: int = 10  # past samples of each side in a window (paper: 10)
    leader_sees_next: bool = True  # human side sees its own H(n+1) (Stackelberg asymmetry)
    target: str = "residual"  # "residual" (predict s[t] − s[t−1]) or "absolute" (paper-literal); see normalise.py
    human_depth: int = 12  # hidden layers of the leader network (paper: 12)
    robot_depth: int = 8  # hidden layers of the follower network (paper: 8)
    width: int = 100  # ReLU units per hidden layer (paper: 100)
    dropout: float = 0.0  # dropout after each hidden ReLU; the paper uses dropout without a rate
    lr: float = 0.01  # initial SGD learning rate (paper: 0.01)
    momentum: float = 0.9  # SGD momentum (paper: 0.9)
    batch_size: int = 32  # minibatch (paper: 32); also the batch of the Gaussian MI estimate
    lr_decay: float = 0.7  # learning rate × lr_decay after every game iteration (step schedule)
    grad_clip: float = 1.0  # max gradient L2 norm per step (SGD+momentum spikes in deep ReLU stacks)
    max_iterations: int = 8  # game iterations of Algorithm 1 at most
    tolerance: float = 0.001  # stop when the validation criterion (L, nats) changes by less than this
    follower_epochs: int = 1  # epochs of the follower's best response per iteration
    leader_epochs: int = 1  # epochs of the leader's move per iteration
    max_steps_per_epoch: int | None = None  # cap on minibatches per epoch (None: the whole training part)
    measurement_std: float = 0.1  # σ₀ of the measurement N(s, σ₀²) in normalised target units (Eq. 5)
    fidelity: float = 1.0  # β of the leader's loss −I + β·MSE: MI cannot fix scale / offset
    mi_ridge: float = 1e-3  # ridge added to the covariances of the Gaussian MI (normalised units²)
    eval_samples: int = 4000  # windows (evenly spaced) used for KSG I and KL per iteration
    mi_k: int = 11  # k of the KSG estimator for the reported I (paper: 11)

    def __post_init__(self) -> None:
        if self.target not in TARGET_FORMS:
            raise ConfigError(f"target must be one of {TARGET_FORMS}; got {self.target!r}")
        positive = ("window", "human_depth", "robot_depth", "width", "batch_size", "max_iterations",
                    "eval_samples", "mi_k")
        for name in positive:
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ConfigError(f"TrainConfig.{name} must be an integer >= 1; got {v!r}")
        for name in ("follower_epochs", "leader_epochs"):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 0:
                raise ConfigError(f"TrainConfig.{name} must be an integer >= 0; got {v!r}")
        if self.max_steps_per_epoch is not None and self.max_steps_per_epoch < 1:
            raise ConfigError(f"TrainConfig.max_steps_per_epoch must be >= 1 or None; got {self.max_steps_per_epoch!r}")
        if not (self.lr > 0 and 0 <= self.momentum < 1 and 0 < self.lr_decay <= 1 and self.grad_clip > 0):
            raise ConfigError("TrainConfig needs lr > 0, 0 <= momentum < 1, 0 < lr_decay <= 1, grad_clip > 0; "
                              f"got lr={self.lr}, momentum={self.momentum}, lr_decay={self.lr_decay}, grad_clip={self.grad_clip}")
        if not (0 <= self.dropout < 1) or self.tolerance < 0 or self.measurement_std <= 0 or self.fidelity < 0 \
                or self.mi_ridge <= 0:
            raise ConfigError("TrainConfig needs 0 <= dropout < 1, tolerance >= 0, measurement_std > 0, "
                              "fidelity >= 0, mi_ridge > 0")

    def spec(self, side: str) -> WindowSpec:
        """The run's window spec for ``side`` (the one owner of what each player may see)."""
        return WindowSpec(side, self.window, self.leader_sees_next)

    def depth(self, side: str) -> int:
        return self.human_depth if side == "human" else self.robot_depth

    def to_json(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "TrainConfig":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise ConfigError(f"unknown TrainConfig fields {unknown}; known: {sorted(known)}")
        return cls(**data)
