"""Online (segment-by-segment) updating of a LeFo player: θ_{n−1} → θ_n on segment S_n (Sec. 2.4).

The bound of Sec. 2.4 describes a model trained on signal segment S_{n−1} (parameters θ_{n−1})
that is then updated on the next segment S_n to θ_n. That is also how a deployed predictor
adapts during a session, so :class:`OnlineUpdater` is a usable predictor mode:

- it wraps a trained :class:`~lefo.model.predictor.LefoPredictor` and keeps its normalisation
  (training-part statistics stay fixed; only the weights move);
- :meth:`OnlineUpdater.update` takes the next segment (a :class:`~lefo.trace.Trace` of
  ``segment_len`` samples, or any length) and runs ``update_steps`` SGD-with-momentum steps on
  the side's own loss (KL for the robot side, MI for the human side), carrying the last
  ``window`` rows over so the windows that straddle two segments are not lost;
- :meth:`OnlineUpdater.adapt_series` predicts each segment with the current θ_{n−1} before
  it updates on it (causal: a prediction never uses the sample it predicts);
- :meth:`OnlineUpdater.predict_batch` predicts with the current weights.

The optimiser (and its momentum) persists across segments, as in a running session.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass
from typing import Callable

import numpy as np
import torch

from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..model.losses import side_loss
from ..model.trainer import prepare_side, sgd_step
from ..predictors.base import Predictor
from ..trace import Trace

__all__ = ["OnlineConfig", "SegmentData", "OnlineUpdater", "sgd_steps", "side_loss_of"]

log = logging.getLogger(__name__)

LossFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


@dataclass(frozen=True)
class OnlineConfig:
    """How a player adapts along a trace.

    Attributes:
        segment_len: samples per segment S_n (ms at 1 kHz).
        update_steps: optimiser steps on each segment (θ_{n−1} → θ_n).
        lr: SGD learning rate (the paper's 0.01).
        momentum: SGD momentum (the paper's 0.9).
        batch_size: windows per step, drawn without replacement from the segment; ``None``
            or a value ≥ the segment's windows uses the whole segment (full-batch steps).
        dropout: keep dropout active during updates (training mode), as in training.
        grad_clip: max gradient L2 norm per step, as in training (``None``: no clipping).
        seed: seed of the mini-batch draws.
    """

    segment_len: int = 250
    update_steps: int = 10
    lr: float = 0.01
    momentum: float = 0.9
    batch_size: int | None = 32
    dropout: bool = True
    grad_clip: float | None = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        for name in ("segment_len", "update_steps"):
            value = getattr(self, name)
            if not isinstance(value, (int, np.integer)) or value < 1:
                raise ConfigError(f"{name} must be an integer >= 1; got {value!r}")
        if not self.lr > 0:
            raise ConfigError(f"lr must be > 0; got {self.lr!r}")
        if not 0 <= self.momentum < 1:
            raise ConfigError(f"momentum must be in [0, 1); got {self.momentum!r}")
        if self.batch_size is not None and (not isinstance(self.batch_size, (int, np.integer)) or self.batch_size < 2):
            raise ConfigError(f"batch_size must be None or an integer >= 2 (the MI loss needs 2 samples); got {self.batch_size!r}")
        if self.grad_clip is not None and not self.grad_clip > 0:
            raise ConfigError(f"grad_clip must be None or > 0; got {self.grad_clip!r}")

    @classmethod
    def from_train(cls, config, **overrides) -> "OnlineConfig":
        """The optimiser settings of a :class:`~lefo.model.train.TrainConfig` (lr, momentum,
        batch, clipping, dropout on when the network has dropout), with ``overrides``."""
        base = {"lr": config.lr, "momentum": config.momentum, "batch_size": config.batch_size,
                "grad_clip": config.grad_clip, "dropout": config.dropout > 0}
        base.update(overrides)
        return cls(**base)

    def to_json(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SegmentData:
    """One segment's normalised training pairs: x (m, input_dim), y (m, 9) float32 tensors."""

    x: torch.Tensor
    y: torch.Tensor
    index: np.ndarray  # (m,) rows t of the targets inside the segment

    def __len__(self) -> int:
        return int(self.x.shape[0])


def side_loss_of(predictor) -> LossFn:
    """The training loss of a LefoPredictor's side, with the settings it was trained with."""
    cfg = dict(predictor.config or {})
    names = {"measurement_std": "measurement_std", "fidelity": "fidelity", "mi_ridge": "ridge"}
    kwargs = {arg: float(cfg[key]) for key, arg in names.items() if key in cfg}
    return side_loss(predictor.side, predictor.method, **kwargs)


def sgd_steps(net: torch.nn.Module, loss_fn: LossFn, data: SegmentData, optimizer: torch.optim.Optimizer,
              steps: int, batch_size: int | None, generator: torch.Generator, dropout: bool = True,
              grad_clip: float | None = None) -> float:
    """``steps`` optimiser steps on ``data``; returns the mean training loss over the steps.

    Each step is :func:`lefo.model.trainer.sgd_step`, the step of every training in lefo.

    A step uses ``batch_size`` windows drawn without replacement (the whole segment when
    ``batch_size`` is None or not smaller than it); gradients are clipped to ``grad_clip`` (L2).
    """
    m = len(data)
    if m < 2:
        raise DataError(f"a segment needs at least 2 windows to update on; got {m}")
    net.train(dropout)
    full = batch_size is None or batch_size >= m
    total = 0.0
    for _ in range(steps):
        if full:
            xb, yb = data.x, data.y
        else:
            pick = torch.randperm(m, generator=generator)[:batch_size]
            xb, yb = data.x[pick], data.y[pick]
        total += sgd_step(net, loss_fn, optimizer, xb, yb, grad_clip,
                          "the online update diverged (loss {value}); lower the learning rate or update_steps")
    net.eval()
    return total / steps


class OnlineUpdater(Predictor):
    """A LefoPredictor that keeps learning, segment by segment (θ_{n−1} → θ_n).

    Args:
        predictor: a trained :class:`~lefo.model.predictor.LefoPredictor`; its network is
            updated in place (copy it first to keep the original).
        config: segment length, update steps and optimiser settings.

    Attributes:
        segments_seen_: segments updated on so far.
        last_loss_: mean training loss of the last update.
    """

    def __init__(self, predictor, config: OnlineConfig | None = None) -> None:
        if getattr(predictor, "network", None) is None or getattr(predictor, "normaliser", None) is None:
            raise ConfigError("OnlineUpdater needs a trained LefoPredictor (fit it or load a checkpoint first)")
        super().__init__(predictor.spec)
        self.predictor = predictor
        self.config = config or OnlineConfig()
        self.name = f"{predictor.name}-online"
        self._tail: tuple[np.ndarray, np.ndarray] | None = None
        self._restart()

    def _restart(self) -> None:
        """A fresh optimiser (no momentum yet), minibatch generator and counters."""
        self.loss_fn = side_loss_of(self.predictor)
        self._optimizer = torch.optim.SGD(self.predictor.network.parameters(), lr=self.config.lr,
                                          momentum=self.config.momentum)
        self._generator = torch.Generator().manual_seed(self.config.seed)
        self._tail = None
        self.segments_seen_ = 0
        self.last_loss_ = float("nan")

    @property
    def network(self) -> torch.nn.Sequential:
        return self.predictor.network

    def fit(self, train: Trace, val: Trace | None = None) -> "OnlineUpdater":
        """Train the wrapped predictor from scratch, then reset the online state."""
        self.predictor.fit(train, val)
        self._restart()
        return self

    def reset(self) -> None:
        """Forget the carried-over rows (the next segment starts a new stream)."""
        self._tail = None

    def prepare(self, segment: Trace) -> SegmentData:
        """Normalised pairs whose targets lie in ``segment`` (earlier rows come from the carried tail)."""
        part, offset = segment, 0
        if self._tail is not None:
            offset = self._tail[0].shape[0]
            dt = 1.0 / segment.sample_rate_hz
            time = np.concatenate([segment.time[0] - dt * np.arange(offset, 0, -1), segment.time])
            part = Trace(time=time, human=np.concatenate([self._tail[0], segment.human]),
                         robot=np.concatenate([self._tail[1], segment.robot]), name=segment.name,
                         sample_rate_hz=segment.sample_rate_hz)
        w = self.spec.window
        if len(part) <= w:
            raise DataError(
                f"segment {segment.name!r} has {len(segment)} samples and {offset} carried over; windows of "
                f"{w} need at least {w + 1} rows (use a longer --segment-len)"
            )
        x, y = prepare_side(part, self.spec, self.predictor.normaliser)
        return SegmentData(x, y, np.arange(w, len(part)) - offset)

    def commit(self, segment: Trace) -> None:
        """Carry ``segment``'s last ``window`` rows over to the next segment's windows."""
        w = self.spec.window
        human, robot = np.asarray(segment.human), np.asarray(segment.robot)
        if self._tail is not None:
            human = np.concatenate([self._tail[0], human])
            robot = np.concatenate([self._tail[1], robot])
        self._tail = (human[-w:].copy(), robot[-w:].copy())

    def update_on(self, data: SegmentData) -> float:
        """``update_steps`` optimiser steps on prepared data; returns their mean loss."""
        c = self.config
        loss = sgd_steps(self.network, self.loss_fn, data, self._optimizer, c.update_steps, c.batch_size,
                         self._generator, dropout=c.dropout, grad_clip=c.grad_clip)
        self.segments_seen_ += 1
        self.last_loss_ = loss
        log.debug("%s side: segment %d updated, mean loss %.5g", self.side, self.segments_seen_, loss)
        return loss

    def update(self, segment: Trace) -> float:
        """Adapt to the next segment S_n: θ_{n−1} → θ_n. Returns the mean training loss."""
        data = self.prepare(segment)
        loss = self.update_on(data)
        self.commit(segment)
        return loss

    def predict_batch(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """(m, 9) predictions with the current weights θ_n."""
        return self.predictor.predict_batch(human_win, robot_win)

    def adapt_series(self, trace: Trace) -> np.ndarray:
        """(n, 9) one-step predictions along ``trace``, adapting segment by segment.

        Segment S_n is predicted with θ_{n−1} and only then learned (θ_n): a prediction never
        comes from weights that saw its target. Rows without a full window are NaN.
        """
        n = len(trace)
        out = np.full((n, N_FEATURES), np.nan)
        w, seg = self.spec.window, self.config.segment_len
        self.reset()
        for start in range(0, n, seg):
            segment = trace.slice(start, min(start + seg, n))
            have = (0 if self._tail is None else self._tail[0].shape[0]) + len(segment)
            if have <= w:
                self.commit(segment)
                continue
            human = segment.human if self._tail is None else np.concatenate([self._tail[0], segment.human])
            robot = segment.robot if self._tail is None else np.concatenate([self._tail[1], segment.robot])
            offset = have - len(segment)
            win = self.spec.build(human, robot)
            out[start + win.index - offset] = self.predict_batch(win.human, win.robot)
            data = self.prepare(segment)
            if len(data) >= 2:
                self.update_on(data)
            self.commit(segment)
        return out
