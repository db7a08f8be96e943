"""LeFo's networks with direct multi-horizon heads and a linear skip path (issue 11).

The paper's networks predict one step and are rolled forward on their own outputs over a
burst. The direct form predicts every horizon h = 1 … H at once from the window at the newest
received row j, so a burst is filled without feeding guesses back. With n = H · 9 outputs,

    z     = (x₀ − mean) / std          # (b, D₀) the direct features that depend on j only
    mean  = skip + mlp(z)[:, :n]       # (b, n) normalised increments rem[j+h] − rem[j], h-major
    logσ² = mlp(z)[:, n:]              # (b, n) the LeFo follower only (its KL utility, Eq. 5)

``skip`` is the linear path beside the MLP: the fitted ridge-direct prediction of the same
normalised increments (a fixed input column, computed once per training row), so the MLP
learns the residual of the linear model. Its output layer starts at zero (and the follower's
log-variance at the skip's training residual), so training starts from ridge-direct exactly.

The utilities are the game's (:mod:`lefo.model.losses`), per horizon: the follower's Gaussian
KL over the n outputs (Eq. 5), the leader's Gaussian MI per feature group and horizon, averaged,
plus the fidelity term β·MSE (Eq. 7); the ablation is MSE over the n outputs. Targets constant
in training (force in free air) are masked out of every loss as in :func:`~lefo.model.losses.side_loss`.
"""

from __future__ import annotations

from typing import Callable

import numpy as np
import torch
from torch import nn

from ..errors import ConfigError
from ..features import GROUPS, N_FEATURES
from .losses import LOG_VAR_RANGE, masked_kl, masked_mse
from .nets import build_network, hidden_linears

__all__ = ["DirectHeads", "heads_loss", "gaussian_mi_heads", "residual_log_var"]

LossFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]


class DirectHeads(nn.Module):
    """The MLP (``depth`` × ``width`` ReLU, He init) plus the skip column; input ``[z | skip]``.

    Args:
        d_in: D₀, the MLP's input features.
        heads: H, the horizons; the mean has n = H · 9 outputs.
        depth, width, dropout: the MLP (the paper's: 12 × 100 leader, 8 × 100 follower).
        log_var_init: (n,) initial log-variances (normalised units²) for a network that also
            predicts its variance (the LeFo follower), else None.
    """

    def __init__(self, d_in: int, heads: int, depth: int, width: int, dropout: float = 0.0,
                 log_var_init: np.ndarray | None = None) -> None:
        super().__init__()
        self.d_in, self.n_out = int(d_in), int(heads) * N_FEATURES
        self.with_var = log_var_init is not None
        self.mlp = build_network(self.d_in, self.n_out * (2 if self.with_var else 1), depth, width, dropout)
        last = hidden_linears(self.mlp)[-1]
        with torch.no_grad():
            last.weight.zero_()  # start at the skip path: the MLP learns the residual
            if self.with_var:
                lv = np.clip(np.asarray(log_var_init, dtype=np.float64), *LOG_VAR_RANGE)
                if lv.shape != (self.n_out,):
                    raise ConfigError(f"log_var_init must have shape ({self.n_out},); got {lv.shape}")
                last.bias[self.n_out:] = torch.from_numpy(lv.astype(np.float32))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        z, skip = x[:, :self.d_in], x[:, self.d_in:]  # (b, D₀), (b, n)
        y = self.mlp(z)
        mean = y[:, :self.n_out] + skip
        return torch.cat([mean, y[:, self.n_out:]], dim=1) if self.with_var else mean


def _logdet_spd(cov: torch.Tensor) -> torch.Tensor:
    # ln det Σ = 2 Σ ln diag(chol(Σ)), batched over the leading axis
    return 2.0 * torch.log(torch.diagonal(torch.linalg.cholesky(cov), dim1=-2, dim2=-1)).sum(-1)


def gaussian_mi_heads(s: torch.Tensor, s_hat: torch.Tensor, ridge: float = 1e-3) -> torch.Tensor:
    """(H,) the Gaussian MI estimate (nats) of each horizon, from (b, H, d) samples of S and Ŝ:
    per horizon the same ½ [ln det Σ_S + ln det Σ_Ŝ − ln det Σ_(S,Ŝ)] as
    :func:`lefo.model.losses.gaussian_mi`, batched."""
    if s.shape != s_hat.shape or s.ndim != 3 or s.shape[0] < 2:
        raise ConfigError(f"gaussian_mi_heads needs two (b, H, d) tensors with b >= 2; got "
                          f"{tuple(s.shape)}, {tuple(s_hat.shape)}")
    z = torch.cat([s, s_hat], dim=2)  # (b, H, 2d)
    z = z - z.mean(dim=0, keepdim=True)
    d = s.shape[2]
    eye = torch.eye(2 * d, dtype=z.dtype, device=z.device)
    cov = torch.einsum("bhi,bhj->hij", z, z) / (z.shape[0] - 1) + ridge * eye  # (H, 2d, 2d)
    return 0.5 * (_logdet_spd(cov[:, :d, :d]) + _logdet_spd(cov[:, d:, d:]) - _logdet_spd(cov))


def heads_loss(side: str, method: str, heads: int, measurement_std: float = 0.1, fidelity: float = 1.0,
               ridge: float = 1e-3, present: np.ndarray | None = None) -> LossFn:
    """The training loss of one side's direct heads on normalised (b, H·9) targets.

    - ``"lefo"``, robot side: mean Gaussian KL over the H·9 outputs (mean, log-variance), Eq. 5;
    - ``"lefo"``, human side: −mean over horizons and groups of the Gaussian MI + β·MSE (Eq. 7);
    - ``"mse"``: the mean squared error (the ablation).

    ``present``: (H·9,) bool, the outputs with something to learn (targets not constant in
    training); the others are left out of the means, and of the MI (their outputs are replaced
    by their targets).
    """
    if method not in ("lefo", "mse") or side not in ("human", "robot"):
        raise ConfigError(f"heads_loss needs method 'lefo' or 'mse' and side 'human' or 'robot'; "
                          f"got {method!r}, {side!r}")
    n = int(heads) * N_FEATURES
    keep = torch.ones(n, dtype=torch.bool) if present is None else torch.as_tensor(np.asarray(present, bool))
    if keep.shape != (n,) or not keep.any():
        raise ConfigError(f"present must be {n} booleans with at least one true; got shape {tuple(keep.shape)}")

    if method == "mse":
        return masked_mse(keep)
    if side == "robot":
        return masked_kl(keep, measurement_std)

    def mi_loss(output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        out = torch.where(keep, output, target)
        b = output.shape[0]
        s, s_hat = target.reshape(b, heads, N_FEATURES), out.reshape(b, heads, N_FEATURES)  # (b, H, 9)
        mi = torch.stack([gaussian_mi_heads(s[:, :, sl], s_hat[:, :, sl], ridge) for sl in GROUPS.values()])
        return -mi.mean() + fidelity * torch.mean((out[:, keep] - target[:, keep]) ** 2)
    return mi_loss


def residual_log_var(y: np.ndarray, skip: np.ndarray, floor: float = 1e-6) -> np.ndarray:
    """(n,) ln of the skip path's mean squared residual per output (the follower's initial σ²)."""
    return np.log(np.maximum(((y - skip) ** 2).mean(axis=0), floor))
