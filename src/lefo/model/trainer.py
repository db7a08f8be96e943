"""One player's optimisation: its tensors, its network, SGD with momentum, and the one
training step and learning-rate schedule every training in lefo uses.

- :func:`prepare_side` / :func:`setup_side`: a trace part → normalised tensors → a
  :class:`SideTrainer` (network, loss, optimiser) for one side;
- :func:`sgd_step`: one optimiser step (forward, loss, divergence check, backward, clip, step):
  the game and the MSE ablation (:meth:`SideTrainer.run_epochs`), the bound's parameter sweep
  and online updating (:func:`lefo.bound.online.sgd_steps`) all step through it;
- :func:`learning_rate`: the schedule, lr · lr_decay^k after k rounds (a round is one game
  iteration in the game, one epoch in the bound's sweep), set by :meth:`SideTrainer.run_round`.
"""

from __future__ import annotations

import copy
import math
from typing import Callable

import numpy as np
import torch
from torch import nn

from ..errors import DataError
from ..features import FEATURES
from ..trace import Trace
from ..windows import WindowSpec
from .config import TrainConfig
from .forward import preprocess
from .losses import output_dim, side_loss
from .nets import build_network
from .normalise import Normaliser

__all__ = ["SideTrainer", "evenly_spaced", "sgd_step", "learning_rate", "prepare_side", "setup_side"]

LossFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


def learning_rate(lr: float, lr_decay: float, rounds: int) -> float:
    """The step schedule: ``lr · lr_decay^rounds`` after ``rounds`` finished rounds."""
    return lr * lr_decay ** rounds


def sgd_step(net: nn.Module, loss_fn: LossFn, optimizer: torch.optim.Optimizer, x: torch.Tensor,
             y: torch.Tensor, grad_clip: float | None, diverged: str) -> float:
    """One optimiser step on the minibatch (x, y); returns its loss.

    ``diverged`` is the error message (``{value}`` is filled in) when the loss is not finite.
    """
    loss = loss_fn(net(x), y)
    value = float(loss.detach())
    if not math.isfinite(value):
        raise DataError(diverged.format(value=value))
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    if grad_clip is not None:
        nn.utils.clip_grad_norm_(net.parameters(), grad_clip)
    optimizer.step()
    return value


def evenly_spaced(m: int, k: int) -> np.ndarray:
    """At most ``k`` indices spread evenly over range(m) (all of them when m <= k)."""
    if m <= k:
        return np.arange(m)
    return np.linspace(0, m - 1, k).round().astype(np.int64)


class SideTrainer:
    """Holds one side's network, optimiser, loss and normalised tensors.

    Args:
        side: ``"human"`` or ``"robot"``.
        net: the network to train (modified in place).
        loss: ``loss(output, target) -> scalar`` (see :func:`lefo.model.losses.side_loss`).
        x, y: training tensors (m, input_dim), (m, 9) (or (m, H·9) for direct heads, :mod:`lefo.model.heads`).
        x_val, y_val: validation tensors, or ``None`` (then the training part stands in).
        config: the :class:`~lefo.model.train.TrainConfig`.
        seed: seeds the minibatch shuffling.
        absent: (9,) bool, target features the recording does not have, or ``None``. Their
            outputs are set to what their (constant, zero) normalised target makes exact (mean
            0, log-variance ln σ₀²) in :meth:`outputs`, so the game's measurements ignore them
            as the loss does.
    """

    def __init__(self, side: str, net: nn.Module, loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
                 x: torch.Tensor, y: torch.Tensor, x_val: torch.Tensor | None, y_val: torch.Tensor | None,
                 config: TrainConfig, seed: int, absent: np.ndarray | None = None) -> None:
        self.side = side
        self.absent = None if absent is None or not np.any(absent) else torch.as_tensor(np.asarray(absent, bool))
        self.net = net
        self.loss = loss
        self.x, self.y = x, y
        self.has_val = x_val is not None
        self.x_val = x_val if x_val is not None else x
        self.y_val = y_val if y_val is not None else y
        self.config = config
        self.optimizer = torch.optim.SGD(net.parameters(), lr=config.lr, momentum=config.momentum)
        self.generator = torch.Generator().manual_seed(int(seed) * 2 + (0 if side == "human" else 1))
        self.steps = 0
        self._best_state: dict[str, torch.Tensor] | None = None

    def set_lr(self, lr: float) -> None:
        for group in self.optimizer.param_groups:
            group["lr"] = lr

    def set_data(self, x: torch.Tensor, y: torch.Tensor) -> None:
        """Train on other windows from now on (the bound's sweep moves on to the next segment)."""
        self.x, self.y = x, y

    def run_round(self, rounds_done: int, epochs: int) -> float:
        """Set the scheduled learning rate after ``rounds_done`` rounds, then :meth:`run_epochs`."""
        self.set_lr(learning_rate(self.config.lr, self.config.lr_decay, rounds_done))
        return self.run_epochs(epochs)

    def run_epochs(self, epochs: int) -> float:
        """Train ``epochs`` passes over shuffled minibatches; mean training loss (nan if none)."""
        m = self.x.shape[0]
        b = min(self.config.batch_size, m)
        n_batches = m // b
        if self.config.max_steps_per_epoch is not None:
            n_batches = min(n_batches, self.config.max_steps_per_epoch)
        self.net.train()
        total, count = 0.0, 0
        for _ in range(epochs):
            order = torch.randperm(m, generator=self.generator)
            for i in range(n_batches):
                idx = order[i * b:(i + 1) * b]
                value = sgd_step(self.net, self.loss, self.optimizer, self.x[idx], self.y[idx], self.config.grad_clip,
                                 f"the {self.side}-side loss became {{value}} at step {self.steps} (minibatch {i}); "
                                 "training diverged: lower TrainConfig.lr or check the trace for outliers")
                self.steps += 1
                total += value
                count += 1
        return total / count if count else math.nan

    def outputs(self, x: torch.Tensor) -> torch.Tensor:
        """Network outputs in eval mode without gradient."""
        self.net.eval()
        with torch.no_grad():
            out = self.net(x)
        if self.absent is not None:
            n = len(FEATURES)
            out[:, :n][:, self.absent] = 0.0
            if out.shape[1] == 2 * n:  # the LeFo follower's log-variances
                out[:, n:][:, self.absent] = 2.0 * math.log(self.config.measurement_std)
        return out

    def eval_set(self, part: str) -> tuple[torch.Tensor, torch.Tensor]:
        """(outputs, targets) on ≤ eval_samples evenly spaced windows of ``"train"`` or ``"val"``."""
        x, y = (self.x, self.y) if part == "train" else (self.x_val, self.y_val)
        idx = torch.from_numpy(evenly_spaced(x.shape[0], self.config.eval_samples))
        out = self.outputs(x[idx])
        if not torch.isfinite(out).all():
            col = int(torch.nonzero(~torch.isfinite(out))[0, 1]) % len(FEATURES)
            raise DataError(f"the {self.side}-side network outputs non-finite values ({FEATURES[col]}) on the {part} part")
        return out, y[idx]

    def val_mse(self) -> float:
        out = self.outputs(self.x_val)[:, :self.y_val.shape[1]]  # the means (9, or H · 9 for direct heads)
        return float(torch.mean((out - self.y_val) ** 2))

    def keep_best(self) -> None:
        self._best_state = copy.deepcopy(self.net.state_dict())

    def restore_best(self) -> None:
        if self._best_state is not None:
            self.net.load_state_dict(self._best_state)
        self.net.eval()


def prepare_side(part: Trace, spec: WindowSpec, normaliser: Normaliser) -> tuple[torch.Tensor, torch.Tensor]:
    """Normalised (X (m, input_dim), Y (m, 9)) float32 tensors of one side over a trace part."""
    part.require_length(spec.first_target + 1, f"windows of {spec.window} samples ({spec.side} side)")
    win = spec.build_trace(part)
    z, ref = preprocess(win.human, win.robot, spec, normaliser)
    y = (win.target - ref - normaliser.out_mean) / normaliser.out_std
    return torch.from_numpy(z), torch.from_numpy(y.astype(np.float32))


def setup_side(side: str, train: Trace, val: Trace | None, config: TrainConfig, method: str,
               seed: int) -> tuple[WindowSpec, Normaliser, SideTrainer]:
    """One side ready to train: its window spec, the normaliser of its training windows, and a
    :class:`SideTrainer` (a fresh network: seed torch before calling for a reproducible init)."""
    spec = config.spec(side)
    train.require_length(spec.first_target + 2, f"training the {side} side with a window of {spec.window}")
    win = spec.build_trace(train)
    normaliser = Normaliser.fit(win, spec, config.target)
    x, y = prepare_side(train, spec, normaliser)
    xv, yv = prepare_side(val, spec, normaliser) if val is not None and len(val) > spec.first_target else (None, None)
    net = build_network(spec.input_dim, output_dim(side, method), config.depth(side), config.width, config.dropout)
    present = train.present_mask(spec.target_side)  # absent features: out of the loss and the measurements
    loss = side_loss(side, method, config.measurement_std, config.fidelity, config.mi_ridge, present=present)
    return spec, normaliser, SideTrainer(side, net, loss, x, y, xv, yv, config, seed, absent=~present)
