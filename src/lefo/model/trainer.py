"""One player's optimisation: SGD with momentum over shuffled minibatches of its windows.

The game (game.py) moves each player by calling :meth:`SideTrainer.run_epochs`; the
learning-rate schedule (×``lr_decay`` per game iteration) and gradient clipping live here.
"""

from __future__ import annotations

import copy
import math
from typing import TYPE_CHECKING, Callable

import numpy as np
import torch
from torch import nn

from ..errors import DataError
from ..features import FEATURES

if TYPE_CHECKING:
    from .train import TrainConfig

__all__ = ["SideTrainer", "evenly_spaced"]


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
        x, y: training tensors (m, input_dim), (m, 9).
        x_val, y_val: validation tensors, or ``None`` (then the training part stands in).
        config: the :class:`~lefo.model.train.TrainConfig`.
        seed: seeds the minibatch shuffling.
        absent: (9,) bool, target features the recording does not have, or ``None``. Their
            outputs are set to what their (constant, zero) normalised target makes exact (mean
            0, log-variance ln σ₀²) in :meth:`outputs`, so the game's measurements ignore them
            as the loss does.
    """

    def __init__(self, side: str, net: nn.Sequential, loss: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
                 x: torch.Tensor, y: torch.Tensor, x_val: torch.Tensor | None, y_val: torch.Tensor | None,
                 config: "TrainConfig", seed: int, absent: np.ndarray | None = None) -> None:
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
                out = self.net(self.x[idx])
                loss = self.loss(out, self.y[idx])
                value = float(loss.detach())
                if not math.isfinite(value):
                    raise DataError(
                        f"the {self.side}-side loss became {value} at step {self.steps} (minibatch {i}); "
                        "training diverged: lower TrainConfig.lr or check the trace for outliers"
                    )
                self.optimizer.zero_grad(set_to_none=True)
                loss.backward()
                nn.utils.clip_grad_norm_(self.net.parameters(), self.config.grad_clip)
                self.optimizer.step()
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
        out = self.outputs(self.x_val)[:, :len(FEATURES)]
        return float(torch.mean((out - self.y_val) ** 2))

    def keep_best(self) -> None:
        self._best_state = copy.deepcopy(self.net.state_dict())

    def restore_best(self) -> None:
        if self._best_state is not None:
            self.net.load_state_dict(self._best_state)
        self.net.eval()
