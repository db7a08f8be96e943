"""Per-step verification of the Taylor bound along a trace (the paper's Fig. 3).

Paper Sec. 2.4 (equation numbers counted in the paper's source; labels in brackets):

    L_n(θ_n) = (1/|S_n|) Σ_{S_n} ℓ_n(θ_n; S_n)                                          (Eq. 23)
    L  = L_{n−1}(θ_n) − L_{n−1}(θ_{n−1})                                                 (Eq. 24)
    L_{n−1}(θ_n) ≈ L_{n−1}(θ_{n−1}) + Δθᵀ ∇L_{n−1}(θ_{n−1}) + ½ Δθᵀ ∇²L_{n−1}(θ_{n−1}) Δθ   (Eqs. 25–26)
    L ≈ ½ Δθᵀ ∇²L_{n−1} Δθ     if ∇L_{n−1}(θ_{n−1}) ≈ 0                                  (Eq. 27)
    Δθᵀ ∇²L_{n−1} Δθ ≤ λ_max ‖Δθ‖²                                                       (Eq. 28)
    L ≤ ½ λ_max ‖Δθ‖²                                                                    (Eq. 29, [Eq: Upper bound])

At every online update step n (θ_{n−1} → θ_n on segment S_n, :mod:`lefo.bound.online`) we
measure, on the previous segment S_{n−1} and with dropout off:

- ``actual``: L of Eq. 24 (two loss evaluations);
- ``first_order``: Δθᵀ ∇L_{n−1}(θ_{n−1}), the term the bound assumes is ≈ 0;
- ``second_order``: ½ Δθᵀ H Δθ (one Hessian-vector product);
- ``bound``: ½ λ_max ‖Δθ‖², λ_max by Lanczos (warm-started from the previous step's vector);
- ``higher_order``: L − first − second, what the second-order expansion leaves out.

Where L > bound the step's ``reason`` says which omitted term carries the excess: the
first-order term (θ_{n−1} is not a stationary point of L_{n−1}) or the higher-order terms.
Nothing is tuned: the fraction of steps where the bound held is what was measured.
All analysis runs in float64 on a copy of the parameters, so it never disturbs training.
"""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
import torch
from torch.func import functional_call

from ..errors import ConfigError
from ..trace import Trace
from .hessian import HessianOperator, curvature_mode, flat_parameters, lambda_max, lambda_min, power_lambda_max
from .online import LossFn, OnlineConfig, OnlineUpdater, SegmentData

__all__ = ["BoundResult", "taylor_terms", "segment_operator", "segment_loss", "verify_online", "verify_bound",
           "REASONS"]

log = logging.getLogger(__name__)

#: ``reason`` values: the bound held, or which omitted term made L exceed it.
REASONS: tuple[str, str, str] = ("held", "first-order", "higher-order")

#: Caps of the sign check (λ_min, ARPACK restarts of ~20 HVPs) and the power cross-check (HVPs).
_SPECTRUM_RESTARTS = 25
_POWER_STEPS = 600

_ARRAYS = ("segment", "loss_before", "loss_after", "actual", "first_order", "second_order", "bound",
           "higher_order", "lambda_max", "lambda_residual", "lambda_converged", "n_hvp", "step_sq", "holds")


def _analysis_params(net: torch.nn.Module, dtype: torch.dtype) -> dict[str, torch.Tensor]:
    return {n: p.detach().to(dtype).clone().requires_grad_(True) for n, p in net.named_parameters()}


def segment_operator(net: torch.nn.Module, loss_fn: LossFn, data: SegmentData,
                     dtype: torch.dtype = torch.float64) -> HessianOperator:
    """H = ∇²L(θ) of ``loss_fn`` on one segment at the network's current θ (eval mode, a copy of θ)."""
    params = _analysis_params(net, dtype)
    x, y = data.x.to(dtype), data.y.to(dtype)
    with curvature_mode(net):
        return HessianOperator(lambda: loss_fn(functional_call(net, params, (x,)), y), list(params.values()))


def segment_loss(net: torch.nn.Module, loss_fn: LossFn, data: SegmentData, dtype: torch.dtype = torch.float64) -> float:
    """L(θ) on one segment at the network's current θ, dropout off, in ``dtype``."""
    params = {n: p.detach().to(dtype) for n, p in net.named_parameters()}
    with curvature_mode(net), torch.no_grad():
        return float(loss_fn(functional_call(net, params, (data.x.to(dtype),)), data.y.to(dtype)))


def taylor_terms(op: HessianOperator, delta: np.ndarray, lam_max: float, loss_before: float,
                 loss_after: float) -> dict[str, float]:
    """The step's quantities from H (at θ_{n−1}), Δθ, λ_max and the two losses (Eqs. 24–29)."""
    actual = loss_after - loss_before                       # Eq. 24
    first = float(delta @ op.gradient)                      # Δθᵀ ∇L_{n−1}(θ_{n−1})
    second = 0.5 * op.quadratic(delta)                      # ½ Δθᵀ H Δθ        (Eq. 27)
    step_sq = float(delta @ delta)
    bound = 0.5 * lam_max * step_sq                         # ½ λ_max ‖Δθ‖²     (Eq. 29)
    return {"loss_before": loss_before, "loss_after": loss_after, "actual": actual, "first_order": first,
            "second_order": second, "bound": bound, "higher_order": actual - first - second, "step_sq": step_sq}


def _reason(t: dict[str, float]) -> str:
    if t["actual"] <= t["bound"]:
        return "held"
    # L − bound ≤ first + higher (second ≤ bound by Eq. 28): name the larger contribution.
    return "first-order" if t["first_order"] >= t["higher_order"] else "higher-order"


@dataclass(frozen=True, eq=False)
class BoundResult:
    """The per-step verification of one side along one trace (arrays of shape (steps,)).

    Loss values are in the side's loss units (nats for the KL / MI losses), Δθ in parameter
    units. ``spectrum`` holds λ_min / λ_max estimates with their convergence at the first and
    last steps (the sign check) and the power-iteration cross-check of the first step.
    """

    name: str
    side: str
    method: str
    n_params: int
    online: dict[str, Any]
    arrays: dict[str, np.ndarray]
    reasons: tuple[str, ...]
    spectrum: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        lengths = {k: len(v) for k, v in self.arrays.items()}
        if set(lengths) != set(_ARRAYS) or len(set(lengths.values()) | {len(self.reasons)}) != 1:
            raise ConfigError(f"BoundResult arrays must be {_ARRAYS} of one length; got {lengths}")

    def __getattr__(self, key: str) -> np.ndarray:
        arrays = self.__dict__.get("arrays", {})
        if key in arrays:
            return arrays[key]
        raise AttributeError(key)

    @property
    def n_steps(self) -> int:
        return len(self.reasons)

    @property
    def fraction_held(self) -> float:
        """Fraction of steps with L ≤ ½ λ_max ‖Δθ‖² (NaN when there are no steps)."""
        return float(np.mean(self.arrays["holds"])) if self.n_steps else float("nan")

    def summary(self) -> dict[str, Any]:
        a = self.arrays
        counts = {r: int(sum(1 for x in self.reasons if x == r)) for r in REASONS}
        return {
            "name": self.name, "side": self.side, "method": self.method, "steps": self.n_steps,
            "fraction_held": self.fraction_held, "reasons": counts,
            # Where L ≤ 0 the bound (≥ 0 when λ_max ≥ 0) holds trivially; these steps test it.
            "steps_loss_grew": int(np.sum(a["actual"] > 0)),
            "fraction_held_when_loss_grew": float(np.mean(a["holds"][a["actual"] > 0])) if np.any(a["actual"] > 0)
            else float("nan"),
            "median_bound_over_actual_when_grew": float(np.median(a["bound"][a["actual"] > 0] / a["actual"][a["actual"] > 0]))
            if np.any(a["actual"] > 0) else float("nan"),
            "lambda_max_median": float(np.median(a["lambda_max"])) if self.n_steps else float("nan"),
            "lambda_converged_fraction": float(np.mean(a["lambda_converged"])) if self.n_steps else float("nan"),
            "median_abs_first_over_second": float(np.median(np.abs(a["first_order"]) / np.maximum(np.abs(a["second_order"]), 1e-300)))
            if self.n_steps else float("nan"),
            "mean_hvp_per_step": float(np.mean(a["n_hvp"])) if self.n_steps else float("nan"),
        }

    def to_json(self) -> dict[str, Any]:
        """JSON-ready dict (lists of floats / bools), readable back with :meth:`from_json`."""
        return {"name": self.name, "side": self.side, "method": self.method, "n_params": self.n_params,
                "online": dict(self.online), "summary": self.summary(), "spectrum": self.spectrum,
                "steps": {k: np.asarray(v).tolist() for k, v in self.arrays.items()}, "reasons": list(self.reasons)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "BoundResult":
        arrays = {k: np.asarray(data["steps"][k], dtype=bool if k in ("holds", "lambda_converged") else
                                (np.int64 if k in ("segment", "n_hvp") else np.float64)) for k in _ARRAYS}
        return cls(name=data["name"], side=data["side"], method=data["method"], n_params=int(data["n_params"]),
                   online=dict(data["online"]), arrays=arrays, reasons=tuple(data["reasons"]),
                   spectrum=dict(data.get("spectrum", {})))


def _require_segments(name: str, n: int, seg: int) -> None:
    if n // seg < 2:
        raise ConfigError(
            f"trace {name!r} has {n} samples to update on, {n // seg} segment(s) of {seg}; the verification needs "
            f"at least 2 (use a longer trace or a smaller --segment-len)"
        )


def verify_online(updater: OnlineUpdater, trace: Trace, max_segments: int | None = None, tol: float = 1e-6,
                  lanczos_maxiter: int | None = 300, check_every: int | None = None,
                  progress: Callable[[int, int], None] | None = None) -> BoundResult:
    """Update ``updater`` segment by segment along ``trace`` and verify the bound at every step.

    The first segment S_0 is learned without a check (it makes θ_0); then for n = 1, 2, …:
    H and ∇L of S_{n−1} at θ_{n−1}, λ_max (warm start from step n−1), update on S_n, and the
    Taylor terms of Δθ = θ_n − θ_{n−1}. ``check_every`` (default: first and last step) adds
    λ_min and a power-iteration cross-check of λ_max to ``spectrum``.
    """
    seg = updater.config.segment_len
    n = len(trace)
    starts = list(range(0, n - seg + 1, seg))
    if max_segments is not None:
        starts = starts[: max_segments + 1]
    _require_segments(trace.name, n, seg)
    net, loss_fn = updater.network, updater.loss_fn
    updater.reset()
    prev = updater.prepare(trace.slice(starts[0], starts[0] + seg))
    updater.update_on(prev)
    updater.commit(trace.slice(starts[0], starts[0] + seg))
    rows: dict[str, list] = {k: [] for k in _ARRAYS}
    reasons: list[str] = []
    spectrum: dict[str, Any] = {}
    v0 = None
    last = len(starts) - 1
    for i, start in enumerate(starts[1:], start=1):
        segment = trace.slice(start, start + seg)
        op = segment_operator(net, loss_fn, prev)           # ∇L_{n−1}, H at θ_{n−1}, graph cached
        top = lambda_max(op, v0=v0, tol=tol, maxiter=lanczos_maxiter)
        v0 = top.vector
        diagnostic_hvp = 0
        if i == 1 or i == last or (check_every and i % check_every == 0):
            # λ_min sits near the bulk of the spectrum and converges slowly: a capped effort,
            # reported with its residual and converged flag.
            low = lambda_min(op, tol=tol, maxiter=_SPECTRUM_RESTARTS)
            power = power_lambda_max(op, v0=None, tol=max(tol, 1e-6), maxiter=_POWER_STEPS, seed=i)
            spectrum[str(i)] = {"lambda_max": top.summary(), "lambda_min": low.summary(), "power": power.summary(),
                                "largest_magnitude": max(top.value, low.value, key=abs)}
            diagnostic_hvp = low.n_hvp + power.n_hvp
        theta_prev = flat_parameters(list(net.parameters()))
        data = updater.prepare(segment)
        updater.update_on(data)                             # θ_{n−1} → θ_n on S_n
        updater.commit(segment)
        delta = flat_parameters(list(net.parameters())) - theta_prev
        terms = taylor_terms(op, delta, top.value, op.loss, segment_loss(net, loss_fn, prev))
        for k, v in terms.items():
            rows[k].append(v)
        rows["segment"].append(i)
        rows["lambda_max"].append(top.value)
        rows["lambda_residual"].append(top.residual)
        rows["lambda_converged"].append(top.converged)
        rows["n_hvp"].append(op.n_hvp - diagnostic_hvp)  # λ_max and ½ΔθᵀHΔθ (the sign checks not counted)
        rows["holds"].append(terms["actual"] <= terms["bound"])
        reasons.append(_reason(terms))
        prev = data
        if progress is not None:
            progress(i, last)
    arrays = {k: np.asarray(v) for k, v in rows.items()}
    result = BoundResult(name=trace.name, side=updater.side, method=updater.predictor.method,
                         n_params=int(theta_prev.size), online=updater.config.to_json(), arrays=arrays,
                         reasons=tuple(reasons), spectrum=spectrum)
    log.info("%s side on %s: bound held at %d of %d steps", updater.side, trace.name,
             int(arrays["holds"].sum()), result.n_steps)
    return result


def verify_bound(trace: Trace, predictor=None, side: str = "human", online: OnlineConfig | None = None,
                 train_config=None, seed: int = 0, method: str = "lefo", max_segments: int | None = None,
                 tol: float = 1e-6, progress: Callable[[int, int], None] | None = None) -> BoundResult:
    """The Fig. 3 verification of one side on one trace.

    Without ``predictor`` the side is first trained on the trace's training part (70 %; the
    validation part picks the game step) with ``train_config`` (default: the paper's
    settings). The online updates then run along the rest of the trace (validation and test
    parts), which the network was not trained on. A given ``predictor`` is copied (the
    caller's network is not changed). ``online`` defaults to the training optimiser's
    settings (:meth:`OnlineConfig.from_train`).
    """
    from ..model.predictor import LefoPredictor
    from ..model.config import TrainConfig

    a, b = trace.split_indices()
    seg = (online.segment_len if online is not None else OnlineConfig().segment_len)
    _require_segments(trace.name, len(trace) - a, seg)
    if predictor is None:
        cfg = train_config or TrainConfig()
        predictor = LefoPredictor(cfg.spec(side), method=method, config=cfg.to_json(), seed=seed)
        predictor.fit(trace.slice(0, a, f"{trace.name}[train]"), trace.slice(a, b, f"{trace.name}[val]"))
    else:
        cfg = TrainConfig.from_json(predictor.config) if predictor.config else (train_config or TrainConfig())
        predictor = copy.copy(predictor)
        predictor.network = copy.deepcopy(predictor.network)
    updater = OnlineUpdater(predictor, online or OnlineConfig.from_train(cfg, seed=seed))
    return verify_online(updater, trace.slice(a, len(trace), trace.name), max_segments=max_segments, tol=tol,
                         progress=progress)
