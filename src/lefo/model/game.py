"""Algorithm 1: the leader-follower MiniMax game and its value L (Eq. 9).

Per iteration: the follower (robot side) plays its best response, minimising its KL
utility (Eq. 5) for ``follower_epochs``; then the leader (human side) moves, maximising its
MI utility (Eq. 7) for ``leader_epochs``. Then, on the validation part,

    L = E[I] − E[KL]                                                          (Eq. 9)

with I = Σ_g I_KSG(S_R^g; Ŝ_R^g) over the groups position / velocity / force (KSG, k = 11,
``lefo.mi``) of the leader's predictions, and KL = Σ_d KL_d, the follower's Gaussian KL
summed over the 9 dimensions and averaged over samples, both in nats and in the normalised
target space of the networks (with ``target="residual"`` that is the increment over the
last sample: MI of absolute samples at 1 kHz is dominated by the sample both share).
The game stops when |L_i − L_{i−1}| < tolerance or at max_iterations. The number of LeFo
steps is chosen on the validation part, per player: the leader keeps its state of the
iteration with the highest I, the follower its state with the lowest KL. Because L is the
sum of the two players' terms, that pair of states is the one with the highest L among all
recorded ones (``best_value`` = max I − min KL); picking one joint iteration instead would
let one player's overfitting roll the other back.

The two utilities are separable (each player's loss depends only on its own network), so
the alternation is a schedule rather than a coupling; the leader's advantage comes from the
information it sees (its own next sample, windows.py), as in the paper's U_H(S_H(n+1), S_R(n)).

Networks with direct heads for horizons 1 … H (:mod:`lefo.model.heads`) play the same game on
(m, H·9) targets: KL is averaged over the horizons, I over the probe horizons 1, 5, 20, H.

``method="mse"`` trains the same networks with MSE (the ablation); each player keeps its
state of lowest validation MSE, and its KL is that of a Gaussian with the mean prediction and
the constant variance σ₀² + training MSE per dimension (the best a point predictor can claim).
"""

from __future__ import annotations

import logging
import math
from typing import Any, Callable

import numpy as np
import torch

from ..errors import ConfigError
from ..features import GROUPS, N_FEATURES
from ..mi import mutual_information
from ..trace import Trace
from ..windows import WindowSpec
from .config import TrainConfig
from .losses import gaussian_kl, split_gaussian
from .normalise import Normaliser
from .trainer import SideTrainer, learning_rate, setup_side

__all__ = ["run_game", "play", "ksg_information", "heads_information", "probe_horizons", "follower_kl", "METHODS"]

#: The training methods: the game (``lefo``) and the MSE ablation (``mse``).
METHODS: tuple[str, str] = ("lefo", "mse")

log = logging.getLogger(__name__)


def ksg_information(s: np.ndarray, s_hat: np.ndarray, k: int = 11) -> dict[str, float]:
    """KSG I(S^g; Ŝ^g) per group (nats) and ``"total"``; constant columns carry no information
    and are left out (a group with nothing left on either side has I_g = 0)."""
    s = np.asarray(s, dtype=np.float64)
    s_hat = np.asarray(s_hat, dtype=np.float64)
    varying_s = s.std(axis=0) > 1e-12 * (1 + np.abs(s).max(axis=0))
    varying_h = s_hat.std(axis=0) > 1e-12 * (1 + np.abs(s_hat).max(axis=0))
    out: dict[str, float] = {}
    for name, sl in GROUPS.items():
        cs = np.arange(N_FEATURES)[sl][varying_s[sl]]
        ch = np.arange(N_FEATURES)[sl][varying_h[sl]]
        out[name] = mutual_information(s[:, cs], s_hat[:, ch], k) if cs.size and ch.size else 0.0
    out["total"] = float(sum(out.values()))
    return out


def probe_horizons(heads: int) -> tuple[int, ...]:
    """The horizons whose KSG I is measured for a network with ``heads`` direct heads:
    1, 5, 20 and H where they exist (KSG at every one of 64 horizons would cost more than the
    training; (1,) for the one-step networks)."""
    return tuple(sorted({h for h in (1, 5, 20, heads) if 1 <= h <= heads}))


def heads_information(s: np.ndarray, s_hat: np.ndarray, k: int = 11) -> float:
    """Mean over :func:`probe_horizons` of the KSG I (nats, summed over groups) of (m, H·9)
    targets and predictions, h-major; for H = 1 it is ``ksg_information(...)["total"]``."""
    heads = s.shape[1] // N_FEATURES
    cols = [slice((h - 1) * N_FEATURES, h * N_FEATURES) for h in probe_horizons(heads)]
    return float(np.mean([ksg_information(s[:, c], s_hat[:, c], k)["total"] for c in cols]))


def follower_kl(trainer: SideTrainer, out: torch.Tensor, target: torch.Tensor, method: str,
                measurement_std: float) -> float:
    """Mean over samples (and horizons, for direct heads) of Σ_d KL(N(s, σ₀²) ‖ N(μ, σ²)) in
    nats (see the module docstring)."""
    n = target.shape[1]  # 9, or H · 9 for direct heads
    if method == "lefo":
        mu, log_var = split_gaussian(out)
    else:
        mu = out[:, :n]
        t_out, t_y = trainer.eval_set("train")
        mse = torch.mean((t_out[:, :n] - t_y) ** 2, dim=0)
        log_var = torch.log(measurement_std ** 2 + mse).expand_as(mu)
    per_sample = gaussian_kl(target, mu, log_var, measurement_std).sum(dim=1) / (n // N_FEATURES)
    return float(per_sample.mean())


def _measure(trainers: dict[str, SideTrainer], part: str, config: TrainConfig, method: str) -> dict[str, float]:
    rec: dict[str, float] = {}
    if "human" in trainers:
        out, y = trainers["human"].eval_set(part)
        rec["I"] = heads_information(y.numpy(), out[:, :y.shape[1]].numpy(), config.mi_k)
    if "robot" in trainers:
        out, y = trainers["robot"].eval_set(part)
        rec["KL"] = follower_kl(trainers["robot"], out, y, method, config.measurement_std)
    rec["L"] = rec.get("I", 0.0) - rec.get("KL", 0.0)  # Eq. 9
    return rec


def run_game(trainers: dict[str, SideTrainer], config: TrainConfig, method: str,
             progress: Callable[[dict], None] | None = None) -> dict[str, Any]:
    """Play Algorithm 1 with the given players (both, or one for single-side training).

    Returns the history: per iteration ``iteration, lr, loss_human, loss_robot, L, I, KL``
    (validation) and ``L_train, I_train, KL_train``, ``mse_human, mse_robot`` (validation,
    normalised units), plus ``best_iteration_human`` / ``best_iteration_robot`` (each player's
    chosen step), ``best_iteration`` (the later of them: the number of game steps used),
    ``best_value`` (L of the chosen pair for LeFo, −Σ validation MSE for the ablation),
    ``stopped`` and ``criterion`` (per iteration: L, or −Σ validation MSE).
    The players are left in their best state.
    """
    keys = ("iteration", "lr", "loss_human", "loss_robot", "L", "I", "KL", "L_train", "I_train",
            "KL_train", "mse_human", "mse_robot", "criterion")
    history: dict[str, Any] = {k: [] for k in keys}
    best = {side: (-math.inf, 0) for side in trainers}  # side -> (own utility, iteration)
    previous, stopped = None, "max_iterations"
    for it in range(1, config.max_iterations + 1):
        rec: dict[str, Any] = {"iteration": it, "lr": learning_rate(config.lr, config.lr_decay, it - 1)}
        # Follower's best response first (Algorithm 1, line "U_R ← argmin Utility_Robot").
        for side, epochs in (("robot", config.follower_epochs), ("human", config.leader_epochs)):
            if side in trainers:
                rec[f"loss_{side}"] = trainers[side].run_round(it - 1, epochs)
        rec.update(_measure(trainers, "val", config, method))
        rec.update({f"{k}_train": v for k, v in _measure(trainers, "train", config, method).items()})
        for side, t in trainers.items():
            rec[f"mse_{side}"] = t.val_mse()
        # The criterion that picks the step: L (Eq. 9) for LeFo, −validation MSE for the ablation.
        value = rec["L"] if method == "lefo" else -sum(rec[f"mse_{s}"] for s in trainers)
        rec["criterion"] = value
        for k in keys:
            history[k].append(rec.get(k, math.nan))
        log.debug("game iteration %d: %s", it, rec)
        if progress is not None:
            progress(rec)
        for side, t in trainers.items():
            # Each player's own utility on the validation part: I (leader), −KL (follower), −MSE (ablation).
            own = (rec["I"] if side == "human" else -rec["KL"]) if method == "lefo" else -rec[f"mse_{side}"]
            if own > best[side][0]:
                best[side] = (own, it)
                t.keep_best()
        if previous is not None and abs(value - previous) < config.tolerance:
            stopped = "tolerance"
            break
        previous = value
    for t in trainers.values():
        t.restore_best()
    for side in trainers:
        history[f"best_iteration_{side}"] = best[side][1]
    history.update(best_iteration=max(it for _, it in best.values()),
                   best_value=sum(u for u, _ in best.values()), stopped=stopped,
                   method=method, has_validation=all(t.has_val for t in trainers.values()))
    return history


def play(sides: tuple[str, ...], train: Trace, val: Trace | None, config: TrainConfig, seed: int, method: str,
         progress: Callable[[dict], None] | None = None
         ) -> tuple[dict[str, tuple[WindowSpec, Normaliser, torch.nn.Sequential]], dict[str, Any]]:
    """Set up ``sides`` on ``train`` (``val`` picks the step) and play the game (or the ablation).

    Returns per side (spec, normaliser, trained network) and the history of :func:`run_game`.
    """
    if method not in METHODS:
        raise ConfigError(f"method must be one of {METHODS}; got {method!r}")
    torch.manual_seed(seed)  # He init of both networks (build order: human, then robot)
    setups = {side: setup_side(side, train, val, config, method, seed) for side in sides}
    history = run_game({s: t for s, (_, _, t) in setups.items()}, config, method, progress)
    return {side: (spec, norm, trainer.net) for side, (spec, norm, trainer) in setups.items()}, history
