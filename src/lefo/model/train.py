"""Training configuration and entry points: both players at once (:func:`train_pair`, the
game of Algorithm 1) or one side alone (:func:`train_side`, used by ``LefoPredictor.fit``).

Follow one trace: ``trace.split()`` (70/10/20, chronological) → per side, windows of the
training part (:class:`~lefo.windows.WindowSpec`) → :class:`~lefo.model.normalise.Normaliser`
from the training windows only → normalised tensors (:func:`prepare_side`) → two
:class:`~lefo.model.trainer.SideTrainer` → :func:`~lefo.model.game.run_game` (the
follower's best response, then the leader's move, per iteration; the MiniMax value on the
validation part picks the step) → two :class:`~lefo.model.predictor.LefoPredictor`.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch

from ..errors import ConfigError
from ..trace import Trace
from ..windows import WindowSpec
from .losses import output_dim, side_loss
from .nets import build_network
from .normalise import TARGET_FORMS, Normaliser
from .predictor import LefoPredictor, preprocess

__all__ = ["TrainConfig", "TrainResult", "prepare_side", "train_pair", "train_side", "METHODS"]

log = logging.getLogger(__name__)

METHODS: tuple[str, str] = ("lefo", "mse")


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


@dataclass(frozen=True, eq=False)
class TrainResult:
    """Both trained players and the game's history (lists per iteration; see game.py)."""

    human: LefoPredictor
    robot: LefoPredictor
    history: dict[str, Any] = field(default_factory=dict)


def prepare_side(part: Trace, spec: WindowSpec, normaliser: Normaliser) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised (X (m, input_dim), Y (m, 9)) float32 tensors of one side over a trace part."""
    part.require_length(spec.first_target + 1, f"windows of {spec.window} samples ({spec.side} side)")
    win = spec.build_trace(part)
    z, ref = preprocess(win.human, win.robot, spec, normaliser)
    y = (win.target - ref - normaliser.out_mean) / normaliser.out_std
    return torch.from_numpy(z), torch.from_numpy(y.astype(np.float32))


def _setup_side(side: str, train: Trace, val: Trace | None, config: TrainConfig, method: str,
                seed: int):
    from .trainer import SideTrainer

    spec = config.spec(side)
    train.require_length(spec.first_target + 2, f"training the {side} side with a window of {spec.window}")
    win = spec.build_trace(train)
    normaliser = Normaliser.fit(win, spec, config.target)
    x, y = prepare_side(train, spec, normaliser)
    xv, yv = prepare_side(val, spec, normaliser) if val is not None and len(val) > spec.first_target else (None, None)
    net = build_network(spec.input_dim, output_dim(side, method), config.depth(side), config.width, config.dropout)
    present = train.present_mask(spec.target_side)  # absent features: out of the loss and the measurements
    loss = side_loss(side, method, config.measurement_std, config.fidelity, config.mi_ridge, present=present)
    trainer = SideTrainer(side, net, loss, x, y, xv, yv, config, seed, absent=~present)
    return spec, normaliser, trainer


def _check_method(method: str) -> None:
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}; got {method!r}")


def _train(sides: tuple[str, ...], train: Trace, val: Trace | None, config: TrainConfig, seed: int,
           method: str, progress: Callable[[dict], None] | None) -> tuple[dict[str, LefoPredictor], dict]:
    from .game import run_game

    _check_method(method)
    torch.manual_seed(seed)  # He init of both networks (build order: human, then robot)
    setups = {side: _setup_side(side, train, val, config, method, seed) for side in sides}
    history = run_game({s: t for s, (_, _, t) in setups.items()}, config, method, progress)
    players = {}
    for side, (spec, normaliser, trainer) in setups.items():
        players[side] = LefoPredictor(spec, trainer.net, normaliser, method, config.to_json(), history, seed)
    return players, history


def train_pair(trace: Trace, config: TrainConfig | None = None, seed: int = 0, method: str = "lefo",
               progress: Callable[[dict], None] | None = None) -> TrainResult:
    """Train both players on ``trace`` (its training part; validation part picks the step).

    ``progress`` is called after every game iteration with that iteration's record.
    """
    config = config or TrainConfig()
    train, val, _ = trace.split()
    players, history = _train(("human", "robot"), train, val, config, seed, method, progress)
    log.info("trained %s pair on %s (seed %d): best iteration %s, L=%.4f", method, trace.name, seed,
             history["best_iteration"], history["best_value"])
    return TrainResult(players["human"], players["robot"], history)


def train_side(side: str, train: Trace, val: Trace | None, config: TrainConfig | None = None,
               seed: int = 0, method: str = "lefo") -> LefoPredictor:
    """Train one side alone on ``train`` (``val`` picks the step; without it, the training part)."""
    players, _ = _train((side,), train, val, config or TrainConfig(), seed, method, None)
    return players[side]
