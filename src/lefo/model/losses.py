"""The players' utilities as differentiable losses on normalised tensors (Eqs. 5–9).

Robot side (follower), Eq. 5: a real KL divergence between distributions. The network
outputs the mean μ and log-variance ln σ² of a diagonal Gaussian over the next (normalised)
human sample; the measurement is N(s, σ₀²), σ₀ the sensor / quantisation noise in
normalised units. Per dimension (closed form of KL between two Gaussians):

    KL(N(s, σ₀²) ‖ N(μ, σ²)) = ln(σ / σ₀) + (σ₀² + (s − μ)²) / (2σ²) − ½        (≥ 0, = 0 iff μ = s, σ = σ₀)

Human side (leader), Eq. 7: mutual information between the actual and the predicted robot
signal, per feature group (position, velocity, force). The KSG estimator the paper uses
(``lefo.mi``) counts neighbours and has no gradient, so training uses the Gaussian
(second-moment) estimate from batch covariances,

    I_g = ½ [ln det Σ_S + ln det Σ_Ŝ − ln det Σ_(S,Ŝ)] = ½ [ln det Σ_S − ln det Σ_(S|Ŝ)],

which equals the Barber–Agakov lower bound on I(S; Ŝ) with the optimal linear-Gaussian
decoder, and equals the true MI when (S, Ŝ) is jointly Gaussian. KSG stays the reported
value of I and of the MiniMax value L (Eq. 9). MI is invariant to any invertible map of Ŝ
(scale, offset, rotation), so MI alone does not make Ŝ a prediction of S: a fidelity term
β·MSE fixes scale and offset (loss = −mean_g I_g + β·MSE; β is ``TrainConfig.fidelity``).
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import torch

from ..errors import ConfigError
from ..features import GROUPS, N_FEATURES

__all__ = [
    "gaussian_kl", "gaussian_mi", "gaussian_mi_grouped", "side_loss", "output_dim",
    "split_gaussian", "LOG_VAR_RANGE", "masked_mse", "masked_kl",
]

LossFn = Callable[[torch.Tensor, torch.Tensor], torch.Tensor]

#: Clamp of the follower's predicted log-variance (normalised units²): keeps exp() finite.
LOG_VAR_RANGE: tuple[float, float] = (-14.0, 8.0)


def output_dim(side: str, method: str) -> int:
    """Network outputs: the LeFo follower predicts mean and log-variance (18), else the mean (9)."""
    return 2 * N_FEATURES if (side == "robot" and method == "lefo") else N_FEATURES


def split_gaussian(output: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """(b, 2n) follower output → mean (b, n) and clamped log-variance (b, n); n = 9 for the
    one-step networks, H · 9 for the direct heads (:mod:`lefo.model.heads`)."""
    n = output.shape[1] // 2
    mu = output[:, :n]
    log_var = output[:, n:].clamp(*LOG_VAR_RANGE)
    return mu, log_var


def gaussian_kl(target: torch.Tensor, mu: torch.Tensor, log_var: torch.Tensor,
                measurement_std: float) -> torch.Tensor:
    """(b, d) elementwise KL(N(target, σ₀²) ‖ N(mu, exp(log_var))) in nats."""
    if not measurement_std > 0:
        raise ConfigError(f"measurement_std must be > 0; got {measurement_std!r}")
    # KL = ln(σ/σ₀) + (σ₀² + (s − μ)²) / (2σ²) − ½ = ½ [d + e^(−d) − 1 + (s − μ)²/σ²],
    # d = ln σ² − ln σ₀²; written with expm1 so that it is exactly 0 when μ = s and σ = σ₀.
    d = log_var - 2.0 * math.log(measurement_std)
    return 0.5 * (d + torch.expm1(-d) + (target - mu) ** 2 * torch.exp(-log_var))


def _logdet_spd(cov: torch.Tensor) -> torch.Tensor:
    # ln det Σ = 2 Σ ln diag(chol(Σ)); Σ is symmetric positive definite after the ridge.
    return 2.0 * torch.log(torch.diagonal(torch.linalg.cholesky(cov))).sum()


def gaussian_mi(s: torch.Tensor, s_hat: torch.Tensor, ridge: float = 1e-3) -> torch.Tensor:
    """Differentiable Gaussian MI estimate (nats) between (b, d) samples of S and Ŝ.

    ``ridge`` (added to every covariance diagonal, in units² of the normalised data) keeps
    the determinants finite for constant features (then I = 0) and bounds I at a perfect
    prediction (about ½ ln(var / 2·ridge) per dimension).
    """
    if s.shape != s_hat.shape or s.ndim != 2 or s.shape[0] < 2:
        raise ConfigError(f"gaussian_mi needs two (b, d) tensors with b >= 2; got {tuple(s.shape)}, {tuple(s_hat.shape)}")
    z = torch.cat([s, s_hat], dim=1)
    z = z - z.mean(dim=0, keepdim=True)
    d = s.shape[1]
    eye = torch.eye(2 * d, dtype=z.dtype, device=z.device)
    cov = z.T @ z / (z.shape[0] - 1) + ridge * eye  # (2d, 2d) joint covariance
    # I = ½ [ln det Σ_S + ln det Σ_Ŝ − ln det Σ_(S,Ŝ)]
    return 0.5 * (_logdet_spd(cov[:d, :d]) + _logdet_spd(cov[d:, d:]) - _logdet_spd(cov))


def gaussian_mi_grouped(s: torch.Tensor, s_hat: torch.Tensor, ridge: float = 1e-3) -> dict[str, torch.Tensor]:
    """Gaussian MI per feature group (position, velocity, force) of (b, 9) tensors."""
    return {g: gaussian_mi(s[:, sl], s_hat[:, sl], ridge) for g, sl in GROUPS.items()}



def masked_mse(keep: torch.Tensor) -> LossFn:
    """MSE over the output columns ``keep`` (bool) selects: the MSE ablation's loss."""
    def mse_loss(output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        return torch.mean((output[:, keep] - target[:, keep]) ** 2)
    return mse_loss


def masked_kl(keep: torch.Tensor, measurement_std: float) -> LossFn:
    """The follower's Gaussian KL (output = mean ‖ log-variance) over the columns ``keep`` selects."""
    def kl_loss(output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        mu, log_var = split_gaussian(output)
        return gaussian_kl(target[:, keep], mu[:, keep], log_var[:, keep], measurement_std).mean()
    return kl_loss

def side_loss(side: str, method: str, measurement_std: float = 0.1, fidelity: float = 1.0,
              ridge: float = 1e-3, present: Sequence[bool] | None = None) -> LossFn:
    """The training loss of one side: ``loss(output, target) -> scalar`` on normalised tensors.

    - ``method="lefo"``, robot side: mean over batch and the 9 dimensions of the Gaussian KL
      (output (b, 18) = mean, log-variance), Eq. 5;
    - ``method="lefo"``, human side: −mean_g I_g (Gaussian MI per group, Eq. 7) + β·MSE, the
      fidelity term fixing the scale / offset MI cannot see (β = ``fidelity``);
    - ``method="mse"``: mean squared error of the (b, 9) output, both sides (the ablation).

    ``present``: (9,) bool, the target features the recording has (all by default). Absent ones
    are kept out of the loss: the means run over present features only, and for the MI the
    absent outputs are replaced by their (constant) targets, so they carry no information and
    get no gradient.
    """
    if method not in ("lefo", "mse"):
        raise ConfigError(f"method must be 'lefo' or 'mse'; got {method!r}")
    if side not in ("human", "robot"):
        raise ConfigError(f"side must be 'human' or 'robot'; got {side!r}")
    if fidelity < 0:
        raise ConfigError(f"fidelity (β) must be >= 0; got {fidelity!r}")

    keep = torch.ones(N_FEATURES, dtype=torch.bool) if present is None else torch.as_tensor(list(present), dtype=torch.bool)
    if keep.shape != (N_FEATURES,) or not keep.any():
        raise ConfigError(f"present must be {N_FEATURES} booleans with at least one true; got {present!r}")

    if method == "mse":
        return masked_mse(keep)
    if side == "robot":
        return masked_kl(keep, measurement_std)

    def mi_loss(output: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        output = torch.where(keep, output, target)  # (b, 9): absent outputs = their constant targets
        mi = gaussian_mi_grouped(target, output, ridge)
        return -torch.stack(list(mi.values())).mean() + fidelity * torch.mean((output[:, keep] - target[:, keep]) ** 2)
    return mi_loss
