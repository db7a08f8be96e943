"""Training entry points: both players at once (:func:`train_pair`, the game of Algorithm 1)
or one side alone (:func:`train_side`).

Follow one trace: ``trace.split()`` (70/10/20, chronological) → per side, windows of the
training part (:class:`~lefo.windows.WindowSpec`, from :class:`~lefo.model.config.TrainConfig`)
→ :class:`~lefo.model.normalise.Normaliser` from the training windows only → normalised
tensors and a :class:`~lefo.model.trainer.SideTrainer` per side (:func:`~lefo.model.trainer.setup_side`)
→ :func:`~lefo.model.game.play` (the follower's best response, then the leader's move, per
iteration; the MiniMax value on the validation part picks the step) → two
:class:`~lefo.model.predictor.LefoPredictor`.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Callable

from ..trace import Trace
from .config import TrainConfig
from .game import METHODS, play
from .predictor import LefoPredictor
from .trainer import prepare_side

__all__ = ["TrainConfig", "TrainResult", "prepare_side", "train_pair", "train_side", "METHODS"]

log = logging.getLogger(__name__)


@dataclass(frozen=True, eq=False)
class TrainResult:
    """Both trained players and the game's history (lists per iteration; see game.py)."""

    human: LefoPredictor
    robot: LefoPredictor
    history: dict[str, Any] = field(default_factory=dict)


def _train(sides: tuple[str, ...], train: Trace, val: Trace | None, config: TrainConfig, seed: int,
           method: str, progress: Callable[[dict], None] | None) -> tuple[dict[str, LefoPredictor], dict]:
    players, history = play(sides, train, val, config, seed, method, progress)
    return {side: LefoPredictor(spec, net, norm, method, config.to_json(), history, seed)
            for side, (spec, norm, net) in players.items()}, history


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
