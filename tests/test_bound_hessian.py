"""Known answers for the Hessian machinery: dense Hessians, a known quadratic, finite differences."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from lefo.bound.hessian import (
    HessianOperator,
    curvature_mode,
    flat_parameters,
    lambda_max,
    lambda_min,
    power_lambda_max,
)


def _quadratic(a: np.ndarray, seed: int = 0):
    """L(x) = ½ xᵀ A x with a parameter x; its Hessian is A."""
    at = torch.tensor(a, dtype=torch.float64)
    x = torch.nn.Parameter(torch.tensor(np.random.default_rng(seed).standard_normal(a.shape[0])))
    return (lambda: 0.5 * x @ at @ x), [x]


def _symmetric(eigs: np.ndarray, seed: int) -> np.ndarray:
    q, _ = np.linalg.qr(np.random.default_rng(seed).standard_normal((eigs.size, eigs.size)))
    return (q * eigs) @ q.T


def _tiny_net(seed: int, dropout: float = 0.2):
    torch.manual_seed(seed)
    net = torch.nn.Sequential(
        torch.nn.Linear(4, 12), torch.nn.Tanh(), torch.nn.Dropout(dropout), torch.nn.Linear(12, 8),
        torch.nn.Tanh(), torch.nn.Linear(8, 3),
    ).double()
    g = torch.Generator().manual_seed(seed + 1)
    x = torch.randn(64, 4, generator=g, dtype=torch.float64)
    y = torch.randn(64, 3, generator=g, dtype=torch.float64)
    return net, x, y


def _dense_hessian(net, x, y) -> np.ndarray:
    """Reference: torch.autograd.functional.hessian of the functional loss, flattened."""
    names = [n for n, _ in net.named_parameters()]
    shapes = [p.shape for p in net.parameters()]
    sizes = [p.numel() for p in net.parameters()]

    def f(flat):
        parts = torch.split(flat, sizes)
        params = {n: t.reshape(s) for n, t, s in zip(names, parts, shapes)}
        out = torch.func.functional_call(net, params, (x,))
        return torch.mean((out - y) ** 2)

    theta = torch.tensor(flat_parameters(list(net.parameters())))
    with curvature_mode(net):  # dropout off, as in HessianOperator's use
        return torch.autograd.functional.hessian(f, theta).numpy()


def test_hvp_of_quadratic_is_a_times_v():
    a = _symmetric(np.array([3.0, 1.0, -2.0, 0.5, 0.0]), seed=1)
    loss, params = _quadratic(a)
    op = HessianOperator(loss, params)
    v = np.random.default_rng(2).standard_normal(5)
    np.testing.assert_allclose(op.hvp(v), a @ v, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(op.gradient, a @ flat_parameters(params), rtol=1e-12)
    assert op.n_hvp == 1


@pytest.mark.parametrize("eigs", [
    np.array([5.0, 2.0, 1.0, 0.3, -0.5, -1.0, 0.1, 0.7]),      # indefinite, positive end dominant
    np.array([0.4, 0.2, -0.1, -3.0, -6.0, 0.05, -1.0, 0.3]),    # negative end dominant in magnitude
    np.array([-0.2, -1.0, -2.0, -4.0, -0.5, -0.3, -0.1, -3.0]), # negative definite: λ_max < 0
])
def test_lambda_extremes_keep_sign_on_known_quadratic(eigs):
    a = _symmetric(eigs, seed=3)
    loss, params = _quadratic(a)
    op = HessianOperator(loss, params)
    top = lambda_max(op, tol=1e-12)
    bottom = lambda_min(op, tol=1e-12)
    power = power_lambda_max(op, tol=1e-10, maxiter=20000)
    assert top.value == pytest.approx(eigs.max(), rel=1e-4)
    assert bottom.value == pytest.approx(eigs.min(), rel=1e-4)
    assert power.value == pytest.approx(eigs.max(), rel=1e-4)
    assert top.converged and bottom.converged and power.converged
    assert top.residual < 1e-6 and power.residual < 1e-6
    assert top.n_hvp > 0 and power.n_hvp >= power.iterations


def test_lambda_max_matches_dense_hessian_of_small_network():
    net, x, y = _tiny_net(seed=4)
    dense = _dense_hessian(net, x, y)
    assert dense.shape[0] > 150  # a few hundred parameters
    eig = np.linalg.eigvalsh(0.5 * (dense + dense.T))
    with curvature_mode(net):
        op = HessianOperator(lambda: torch.mean((net(x) - y) ** 2), list(net.parameters()))
        v = np.random.default_rng(5).standard_normal(op.dim)
        np.testing.assert_allclose(op.hvp(v), dense @ v, rtol=1e-8, atol=1e-10)
        top = lambda_max(op, tol=1e-10)
        bottom = lambda_min(op, tol=1e-10, maxiter=5000)
        power = power_lambda_max(op, tol=1e-9, maxiter=20000)
    assert net.training  # mode restored
    assert eig.min() < 0 < eig.max()  # a real network's Hessian is indefinite
    assert top.value == pytest.approx(eig.max(), rel=1e-4)
    assert bottom.value == pytest.approx(eig.min(), rel=1e-4)
    assert power.value == pytest.approx(eig.max(), rel=1e-4)


def test_hvp_matches_central_differences_of_gradient():
    net, x, y = _tiny_net(seed=6, dropout=0.0)
    params = list(net.parameters())
    theta = flat_parameters(params)
    v = np.random.default_rng(7).standard_normal(theta.size)
    v /= np.linalg.norm(v)

    def grad_at(t: np.ndarray) -> np.ndarray:
        torch.nn.utils.vector_to_parameters(torch.tensor(t), params)
        loss = torch.mean((net(x) - y) ** 2)
        return torch.cat([g.reshape(-1) for g in torch.autograd.grad(loss, params)]).numpy()

    h = 1e-5
    fd = (grad_at(theta + h * v) - grad_at(theta - h * v)) / (2 * h)
    torch.nn.utils.vector_to_parameters(torch.tensor(theta), params)
    op = HessianOperator(lambda: torch.mean((net(x) - y) ** 2), params)
    np.testing.assert_allclose(op.hvp(v), fd, rtol=1e-5, atol=1e-8)


def test_warm_start_from_previous_eigenvector_needs_fewer_hvps():
    net, x, y = _tiny_net(seed=8)
    with curvature_mode(net):
        op = HessianOperator(lambda: torch.mean((net(x) - y) ** 2), list(net.parameters()))
        cold = power_lambda_max(op, tol=1e-8, maxiter=20000)
        warm = power_lambda_max(op, v0=cold.vector, tol=1e-8, maxiter=20000)
    assert warm.value == pytest.approx(cold.value, rel=1e-6)
    assert warm.n_hvp < cold.n_hvp


def test_curvature_is_deterministic_with_dropout_off():
    net, x, y = _tiny_net(seed=9, dropout=0.5)
    with curvature_mode(net):
        a = HessianOperator(lambda: torch.mean((net(x) - y) ** 2), list(net.parameters()))
        b = HessianOperator(lambda: torch.mean((net(x) - y) ** 2), list(net.parameters()))
        v = np.ones(a.dim)
        np.testing.assert_array_equal(a.hvp(v), b.hvp(v))
