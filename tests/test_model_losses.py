"""The utilities: the follower's Gaussian KL and the leader's differentiable MI."""

import math

import numpy as np
import pytest
import torch
from scipy.stats import spearmanr

from lefo.mi import mutual_information
from lefo.model.losses import gaussian_kl, gaussian_mi, gaussian_mi_grouped, side_loss


def test_kl_zero_exactly_when_distributions_agree():
    s = torch.tensor([[0.3, -1.2, 5.0]], dtype=torch.float64)
    sigma0 = 0.1
    kl = gaussian_kl(s, s.clone(), torch.full_like(s, 2 * math.log(sigma0)), sigma0)
    assert torch.all(kl == 0)


@pytest.mark.parametrize("dmu, dlogvar", [(0.05, 0.0), (0.0, 0.3), (0.0, -0.3), (-1.0, 1.0)])
def test_kl_positive_otherwise(dmu, dlogvar):
    s = torch.zeros(1, 4, dtype=torch.float64)
    sigma0 = 0.2
    kl = gaussian_kl(s, s + dmu, torch.full_like(s, 2 * math.log(sigma0) + dlogvar), sigma0)
    assert torch.all(kl > 0)


def test_kl_equals_torch_distributions():
    g = torch.Generator().manual_seed(0)
    s = torch.randn(50, 9, generator=g, dtype=torch.float64)
    mu = torch.randn(50, 9, generator=g, dtype=torch.float64)
    log_var = torch.randn(50, 9, generator=g, dtype=torch.float64)
    sigma0 = 0.3
    ours = gaussian_kl(s, mu, log_var, sigma0)
    ref = torch.distributions.kl_divergence(torch.distributions.Normal(s, sigma0),
                                            torch.distributions.Normal(mu, torch.exp(0.5 * log_var)))
    torch.testing.assert_close(ours, ref, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9])
def test_gaussian_mi_closed_form(rho):
    rng = np.random.default_rng(0)
    n = 20000
    x = rng.standard_normal((n, 1))
    y = rho * x + math.sqrt(1 - rho ** 2) * rng.standard_normal((n, 1))
    mi = float(gaussian_mi(torch.from_numpy(x), torch.from_numpy(y), ridge=1e-9))
    assert mi == pytest.approx(-0.5 * math.log(1 - rho ** 2), abs=0.01)


def test_gaussian_mi_zero_for_constant_target_and_has_gradient():
    s = torch.zeros(64, 3, dtype=torch.float64)
    s_hat = torch.randn(64, 3, dtype=torch.float64, requires_grad=True)
    mi = gaussian_mi(s, s_hat)
    assert abs(float(mi.detach())) < 1e-9
    s2 = torch.randn(64, 3, dtype=torch.float64)
    mi2 = gaussian_mi(s2, s_hat)
    mi2.backward()
    assert torch.isfinite(s_hat.grad).all() and s_hat.grad.abs().sum() > 0


def test_gaussian_mi_moves_with_ksg():
    # Predictors of graded quality: ŝ = s + noise·σ_k, plus a nonlinear monotone distortion.
    rng = np.random.default_rng(3)
    n = 3000
    s = rng.standard_normal((n, 3)) @ np.array([[1, 0.3, 0], [0, 1, 0.4], [0, 0, 1.0]])
    ksg, gauss = [], []
    for sigma in (0.05, 0.15, 0.4, 0.8, 1.5, 3.0):
        s_hat = s + sigma * rng.standard_normal((n, 3))
        s_hat = s_hat + 0.1 * s_hat ** 3 / (1 + np.abs(s_hat))  # not Gaussian any more
        ksg.append(mutual_information(s, s_hat, k=11))
        gauss.append(float(gaussian_mi(torch.from_numpy(s), torch.from_numpy(s_hat))))
    rho, _ = spearmanr(ksg, gauss)
    assert rho == pytest.approx(1.0)
    assert np.all(np.diff(ksg) < 0) and np.all(np.diff(gauss) < 0)


def test_grouped_mi_and_side_losses():
    g = torch.Generator().manual_seed(0)
    y = torch.randn(32, 9, generator=g)
    groups = gaussian_mi_grouped(y, y + 0.1 * torch.randn(32, 9, generator=g))
    assert set(groups) == {"position", "velocity", "force"} and all(float(v) > 1 for v in groups.values())
    out = torch.randn(32, 9, generator=g)
    assert float(side_loss("human", "mse")(out, y)) == pytest.approx(float(((out - y) ** 2).mean()))
    assert float(side_loss("robot", "mse")(out, y)) == pytest.approx(float(((out - y) ** 2).mean()))
    # leader: a better prediction has a lower loss (higher MI, lower MSE)
    lead = side_loss("human", "lefo")
    assert float(lead(y + 0.05 * out, y)) < float(lead(y + 0.5 * out, y)) < float(lead(out, y))
    # follower: output (b, 18) = mean, log-variance; KL loss ≥ 0
    follow = side_loss("robot", "lefo", measurement_std=0.1)
    assert float(follow(torch.cat([y, torch.full_like(y, 2 * math.log(0.1))], 1), y)) == pytest.approx(0.0, abs=1e-6)
    assert float(follow(torch.cat([out, torch.zeros_like(y)], 1), y)) > 0
