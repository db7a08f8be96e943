"""Hessian-vector products of a training loss and its extreme eigenvalues (paper Sec. 2.4).

The bound of Eq. 29 (the paper's ``Eq: Upper bound``) needs λ_max, the largest eigenvalue of
the Hessian ∇²L_{n−1}(θ_{n−1}) of a network's loss with respect to all its parameters. For the
12-layer, 100-unit human network that Hessian has ~10¹⁰ entries, so it is never formed:

- :class:`HessianOperator` builds the gradient g = ∇L(θ) once with ``create_graph=True`` and
  then answers each product H v = ∇(gᵀv) by one more backward pass through that cached graph
  (double backprop, Pearlmutter's trick). It is a scipy ``LinearOperator`` in float64.
- :func:`lambda_max` runs Lanczos (ARPACK ``eigsh``, ``which="LA"``: the *algebraically*
  largest eigenvalue, so a direction of negative curvature can never be reported as a
  positive λ_max); :func:`lambda_min` (``which="SA"``) shows the other end and so the sign
  structure of the spectrum.
- :func:`power_lambda_max` is an independent cross-check: power iteration, shifted by the
  spectral radius when the dominant eigenvalue is negative, so it too converges to the
  algebraic maximum.

Every estimate reports its convergence: HVPs used, iterations, the residual ‖Hv − λv‖ and a
``converged`` flag. Work is reused: the gradient graph is cached per loss (per segment), and
``v0`` warm-starts an estimate from the previous segment's eigenvector.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Iterator

import numpy as np
import torch
from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigsh
from threadpoolctl import threadpool_limits

from ..errors import ConfigError

__all__ = [
    "HessianOperator",
    "EigenEstimate",
    "flat_parameters",
    "curvature_mode",
    "lambda_max",
    "lambda_min",
    "power_lambda_max",
]

log = logging.getLogger(__name__)


def flat_parameters(params: Sequence[torch.Tensor]) -> np.ndarray:
    """(p,) float64 copy of the parameters, concatenated in order (θ as one vector)."""
    return torch.cat([p.detach().reshape(-1).to(torch.float64) for p in params]).cpu().numpy()


@contextmanager
def curvature_mode(module: torch.nn.Module) -> Iterator[torch.nn.Module]:
    """Evaluation mode (dropout off) for deterministic curvature; restores the previous mode."""
    was_training = module.training
    module.eval()
    try:
        yield module
    finally:
        module.train(was_training)


class HessianOperator(LinearOperator):
    """H = ∇²L(θ) as a float64 ``LinearOperator`` over all of ``params`` (never formed densely).

    Args:
        loss_fn: computes the scalar loss L(θ) from the current values of ``params`` (put the
            module in :func:`curvature_mode` first so dropout is off).
        params: the tensors θ (``requires_grad=True``), in the order of the flat vector.

    Attributes:
        loss: L(θ) at construction.
        gradient: (p,) float64 ∇L(θ), the first-order term's gradient.
        n_hvp: Hessian-vector products computed so far.
    """

    def __init__(self, loss_fn: Callable[[], torch.Tensor], params: Sequence[torch.Tensor]) -> None:
        self._params = [p for p in params]
        if not self._params:
            raise ConfigError("HessianOperator needs at least one parameter tensor; got none")
        if any(not p.requires_grad for p in self._params):
            raise ConfigError("every parameter given to HessianOperator must have requires_grad=True")
        loss = loss_fn()
        if loss.ndim != 0:
            raise ConfigError(f"loss_fn must return a scalar tensor; got shape {tuple(loss.shape)}")
        # g = ∇L(θ), kept with its graph so that each H v = ∇(gᵀ v) is one extra backward pass.
        grads = torch.autograd.grad(loss, self._params, create_graph=True, allow_unused=True)
        self._grads = [g if g is not None else torch.zeros_like(p) for g, p in zip(grads, self._params)]
        self._flat_grad = torch.cat([g.reshape(-1) for g in self._grads])
        self._dtype = self._params[0].dtype
        self._device = self._params[0].device
        self.loss = float(loss.detach())
        self.gradient = self._flat_grad.detach().to(torch.float64).cpu().numpy()
        self.n_hvp = 0
        p = int(self._flat_grad.numel())
        super().__init__(dtype=np.dtype(np.float64), shape=(p, p))

    @property
    def dim(self) -> int:
        """Number of parameters p."""
        return int(self.shape[0])

    def hvp(self, v: np.ndarray) -> np.ndarray:
        """(p,) float64 H v for a (p,) vector v (one double-backward pass)."""
        v = np.asarray(v, dtype=np.float64).reshape(-1)
        if v.shape[0] != self.dim:
            raise ConfigError(f"vector has {v.shape[0]} entries; the Hessian is {self.dim} x {self.dim}")
        vt = torch.from_numpy(v).to(dtype=self._dtype, device=self._device)
        # H v = ∇_θ (∇L(θ)ᵀ v)
        hv = torch.autograd.grad(self._flat_grad, self._params, grad_outputs=vt, retain_graph=True,
                                 allow_unused=True)
        self.n_hvp += 1
        parts = [h.reshape(-1) if h is not None else torch.zeros(p.numel(), dtype=self._dtype, device=self._device)
                 for h, p in zip(hv, self._params)]
        return torch.cat(parts).detach().to(torch.float64).cpu().numpy()

    def quadratic(self, v: np.ndarray) -> float:
        """vᵀ H v (one HVP)."""
        v = np.asarray(v, dtype=np.float64).reshape(-1)
        return float(v @ self.hvp(v))

    # scipy LinearOperator interface
    def _matvec(self, x: np.ndarray) -> np.ndarray:
        return self.hvp(x)

    def _rmatvec(self, x: np.ndarray) -> np.ndarray:  # H is symmetric
        return self.hvp(x)

    def _adjoint(self) -> "HessianOperator":
        return self


@dataclass(frozen=True)
class EigenEstimate:
    """One extreme eigenvalue of H and how it was found.

    Attributes:
        value: the eigenvalue (loss units per parameter unit²), with its sign.
        vector: (p,) unit eigenvector (warm start for the next segment).
        method: ``"lanczos"`` or ``"power"``.
        which: ``"LA"`` (algebraically largest) or ``"SA"`` (algebraically smallest).
        iterations: Lanczos steps (each one HVP) or power-iteration steps.
        n_hvp: HVPs used, including the one for the residual.
        residual: ‖H v − λ v‖₂ for the returned (λ, v).
        converged: the method's own stopping test was met.
    """

    value: float
    vector: np.ndarray
    method: str
    which: str
    iterations: int
    n_hvp: int
    residual: float
    converged: bool

    @property
    def relative_residual(self) -> float:
        """‖H v − λ v‖ / |λ| (inf when λ = 0)."""
        return self.residual / abs(self.value) if self.value != 0 else float("inf")

    def summary(self) -> dict:
        """JSON-ready fields (without the vector)."""
        return {"value": self.value, "method": self.method, "which": self.which, "iterations": self.iterations,
                "n_hvp": self.n_hvp, "residual": self.residual, "converged": self.converged}


def _start_vector(op: LinearOperator, v0: np.ndarray | None, seed: int) -> np.ndarray:
    n = op.shape[0]
    if v0 is None or np.asarray(v0).shape != (n,) or not np.isfinite(v0).all() or not np.any(v0):
        v0 = np.random.default_rng(seed).standard_normal(n)
    v0 = np.asarray(v0, dtype=np.float64)
    return v0 / np.linalg.norm(v0)


def _count(op: LinearOperator) -> int:
    return int(getattr(op, "n_hvp", 0))


def _residual(op: LinearOperator, lam: float, v: np.ndarray) -> float:
    return float(np.linalg.norm(op.matvec(v) - lam * v))


def _eigsh_extreme(op: LinearOperator, which: str, v0: np.ndarray | None, tol: float,
                   maxiter: int | None, ncv: int | None, seed: int) -> EigenEstimate:
    n = op.shape[0]
    before = _count(op)
    start = _start_vector(op, v0, seed)
    if n <= 2:  # ARPACK needs n > k + 1; a 1×1 or 2×2 Hessian is solved directly
        dense = np.column_stack([op.matvec(e) for e in np.eye(n)])
        w, vecs = np.linalg.eigh(0.5 * (dense + dense.T))
        i = -1 if which == "LA" else 0
        lam, vec, converged, steps = float(w[i]), vecs[:, i], True, n
    else:
        # Krylov basis size: the top of a network Hessian is well separated, so 10 vectors per
        # restart converge in about 12–22 HVPs (20 always costs ≥ 21); λ_min sits next to the
        # bulk of the spectrum and gets 20.
        ncv = ncv if ncv is not None else min(n - 1, 10 if which == "LA" else 20)
        counted = _CountingOperator(op)
        try:
            # ARPACK's vector work is tiny (p × ncv); a multi-threaded BLAS only spins against the
            # HVPs on a small machine (measured: 0.94 s → 0.08 s of pure ARPACK time), so one thread.
            with threadpool_limits(limits=1, user_api="blas"):
                w, vecs = eigsh(counted, k=1, which=which, v0=start, tol=tol, maxiter=maxiter, ncv=ncv)
            lam, vec, converged = float(w[0]), vecs[:, 0], True
        except ArpackNoConvergence as exc:
            if len(exc.eigenvalues):
                lam, vec = float(exc.eigenvalues[0]), exc.eigenvectors[:, 0]
            else:  # nothing converged: report the Rayleigh quotient of the start vector
                vec = start
                lam = float(start @ op.matvec(start))
            converged = False
            log.warning("Lanczos (%s) did not converge after %d HVPs; reporting the best estimate",
                        which, counted.calls)
        steps = counted.calls
    vec = np.asarray(vec, dtype=np.float64)
    vec = vec / np.linalg.norm(vec)
    res = _residual(op, lam, vec)
    return EigenEstimate(value=lam, vector=vec, method="lanczos", which=which, iterations=steps,
                         n_hvp=_count(op) - before, residual=res, converged=converged)


class _CountingOperator(LinearOperator):
    """Wraps an operator and counts its matvecs (for operators that do not count themselves)."""

    def __init__(self, op: LinearOperator) -> None:
        self._op = op
        self.calls = 0
        super().__init__(dtype=np.dtype(np.float64), shape=op.shape)

    def _matvec(self, x: np.ndarray) -> np.ndarray:
        self.calls += 1
        return np.asarray(self._op.matvec(np.asarray(x, dtype=np.float64).reshape(-1)), dtype=np.float64)


def lambda_max(op: LinearOperator, v0: np.ndarray | None = None, tol: float = 1e-6,
               maxiter: int | None = None, ncv: int | None = None, seed: int = 0) -> EigenEstimate:
    """The algebraically largest eigenvalue of the symmetric operator (Lanczos, ``which="LA"``).

    ``tol`` is ARPACK's relative accuracy on the eigenvalue; ``v0`` warm-starts (e.g. the previous
    segment's eigenvector); ``seed`` draws the start vector when ``v0`` is None.
    """
    return _eigsh_extreme(op, "LA", v0, tol, maxiter, ncv, seed)


def lambda_min(op: LinearOperator, v0: np.ndarray | None = None, tol: float = 1e-6,
               maxiter: int | None = None, ncv: int | None = None, seed: int = 0) -> EigenEstimate:
    """The algebraically smallest eigenvalue (``which="SA"``): negative when H is indefinite."""
    return _eigsh_extreme(op, "SA", v0, tol, maxiter, ncv, seed)


def _power(op: LinearOperator, v: np.ndarray, shift: float, tol: float, maxiter: int) -> tuple[float, np.ndarray, int, bool]:
    """Power iteration on B = H + shift·I; returns (λ of H, v, steps, converged)."""
    lam_b = 0.0
    for step in range(1, maxiter + 1):
        bv = op.matvec(v) + shift * v
        lam_b = float(v @ bv)  # Rayleigh quotient of B
        # Residual of B at (λ_B, v): ‖B v − λ_B v‖ = ‖H v − λ_H v‖ with λ_H = λ_B − shift.
        res = float(np.linalg.norm(bv - lam_b * v))
        norm = float(np.linalg.norm(bv))
        if norm == 0.0:
            return lam_b - shift, v, step, True
        if res <= tol * max(abs(lam_b), abs(shift), 1e-300):
            return lam_b - shift, v, step, True
        v = bv / norm
    return lam_b - shift, v, maxiter, False


def power_lambda_max(op: LinearOperator, v0: np.ndarray | None = None, tol: float = 1e-6,
                     maxiter: int = 2000, seed: int = 0) -> EigenEstimate:
    """Cross-check of :func:`lambda_max` by (shifted) power iteration.

    Plain power iteration finds μ, the eigenvalue of largest magnitude. If μ ≥ 0 it is λ_max.
    If μ < 0 the spectrum lies in [μ, λ_max] with |μ| ≥ |λ_max|, so B = H + |μ| I has
    eigenvalues in [0, λ_max + |μ|] and its dominant one is λ_max + |μ|: iterate on B.
    Stops when ‖Hv − λv‖ ≤ tol · max(|λ|, shift).
    """
    if maxiter < 1:
        raise ConfigError(f"maxiter must be >= 1; got {maxiter}")
    before = _count(op)
    v = _start_vector(op, v0, seed)
    mu, v_mu, steps, converged = _power(op, v, 0.0, tol, maxiter)
    total = steps
    lam, vec = mu, v_mu
    if mu < 0:
        shift = abs(mu)
        lam, vec, steps2, converged = _power(op, _start_vector(op, None, seed + 1), shift, tol, maxiter)
        total += steps2
    vec = vec / np.linalg.norm(vec)
    res = _residual(op, lam, vec)
    return EigenEstimate(value=float(lam), vector=vec, method="power", which="LA", iterations=total,
                         n_hvp=_count(op) - before, residual=res, converged=converged)
