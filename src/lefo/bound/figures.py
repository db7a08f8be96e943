"""Figures of the bound: per-step verification (paper Fig. 3) and parameter space (Fig. 4).

Both are written atomically as PNG (matplotlib's Agg backend, small dpi) and take the result
objects of :mod:`lefo.bound.verify` and :mod:`lefo.bound.sweep`, or their JSON read back.
"""

from __future__ import annotations

import os
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from ..errors import ConfigError
from .sweep import SweepResult
from .verify import BoundResult

__all__ = ["plot_verification", "plot_parameter_space"]


def _save(fig, path: str | os.PathLike, dpi: int) -> Path:
    from .._files import atomic_file

    path = Path(path)
    with atomic_file(path, "wb") as fh:
        fig.savefig(fh, format="png", dpi=dpi, bbox_inches="tight")
    return path


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    return plt


def _linthresh(*arrays: np.ndarray) -> float:
    vals = np.concatenate([np.abs(a[np.isfinite(a) & (a != 0)]) for a in arrays] or [np.ones(1)])
    return float(np.quantile(vals, 0.05)) if vals.size else 1e-12


def plot_verification(results: BoundResult | Mapping[str, BoundResult], path: str | os.PathLike,
                      dpi: int = 90) -> Path:
    """Per update step: actual L (Eq. 24), ½ΔθᵀHΔθ, the bound ½λ_max‖Δθ‖² (Eq. 29) and the
    first-order term Δθᵀ∇L; steps where L exceeds the bound are marked. One panel per side."""
    plt = _pyplot()
    results = {results.side: results} if isinstance(results, BoundResult) else dict(results)
    fig, axes = plt.subplots(len(results), 1, figsize=(7.5, 3.0 * len(results)), squeeze=False)
    for ax, (side, r) in zip(axes[:, 0], results.items()):
        step = r.segment
        ax.plot(step, r.bound, color="tab:red", lw=1.6, label=r"bound $\frac{1}{2}\lambda_{max}\|\Delta\theta\|^2$")
        ax.plot(step, r.second_order, color="tab:blue", lw=1.0, label=r"$\frac{1}{2}\Delta\theta^T H \Delta\theta$")
        ax.plot(step, r.actual, color="black", lw=1.2, label=r"actual $L$")
        ax.plot(step, r.first_order, color="tab:green", lw=0.8, ls="--", label=r"$\Delta\theta^T\nabla L$")
        ax.plot(step, r.higher_order, color="grey", lw=0.8, ls=":", label=r"higher order $L$ − 1st − 2nd")
        bad = ~r.holds
        if bad.any():
            ax.scatter(step[bad], r.actual[bad], marker="x", color="tab:red", zorder=5, label=r"$L$ > bound")
        ax.set_yscale("symlog", linthresh=_linthresh(r.actual, r.second_order, r.first_order))
        ax.xaxis.get_major_locator().set_params(integer=True)
        ax.set_xlabel(f"online update step n (segments of {r.online.get('segment_len')} samples)")
        ax.set_ylabel("loss change (nats)")
        ax.set_title(f"{r.name}, {side} side: bound held at {int(r.holds.sum())}/{r.n_steps} steps "
                     f"({100 * r.fraction_held:.0f} %)", fontsize=10)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.tight_layout()
    out = _save(fig, path, dpi)
    plt.close(fig)
    return out


def plot_parameter_space(result: SweepResult, path: str | os.PathLike, dpi: int = 90) -> Path:
    """Each training setting as a point (λ_max, ‖Δθ‖²), coloured by the measured L and sized by
    |L|; grey lines are levels of the bound ½ λ_max ‖Δθ‖² (Eq. 29)."""
    plt = _pyplot()
    from matplotlib.colors import SymLogNorm

    ok = np.isfinite(result.column("lambda_max")) & np.isfinite(result.column("step_sq"))
    points = [p for p, good in zip(result.points, ok) if good]
    lam, sq, loss = (result.column(k)[ok] for k in ("lambda_max", "step_sq", "actual"))
    if not points:
        raise ConfigError(f"the sweep on {result.name!r} has no completed training to plot")
    fig, ax = plt.subplots(figsize=(7.0, 4.8))
    positive = bool((lam > 0).all() and (sq > 0).all())
    if positive:
        ax.set_xscale("log")
        ax.set_yscale("log")
        gx = np.geomspace(lam.min() / 2, lam.max() * 2, 100)
        for level in np.geomspace(max(0.5 * (lam * sq).min(), 1e-12), 0.5 * (lam * sq).max(), 4):
            ax.plot(gx, 2 * level / gx, color="grey", lw=0.6, alpha=0.6)
            ax.annotate(f"bound {level:.2g}", (gx[-1], 2 * level / gx[-1]), fontsize=6, color="grey")
    size = 30 + 300 * np.abs(loss) / max(np.abs(loss).max(), 1e-300)
    lim = max(np.abs(loss).max(), 1e-12)
    sc = ax.scatter(lam, sq, c=loss, s=size, cmap="coolwarm", edgecolors="black", linewidths=0.5,
                    norm=SymLogNorm(linthresh=max(lim * 1e-3, 1e-12), vmin=-lim, vmax=lim))
    for p, x, y in zip(points, lam, sq):
        ax.annotate(p["name"] + ("" if p["holds"] else " (L > bound)"), (x, y), fontsize=6,
                    xytext=(4, 3), textcoords="offset points")
    fig.colorbar(sc, ax=ax, label=r"measured $L = L_{n-1}(\theta_n) - L_{n-1}(\theta_{n-1})$")
    ax.set_xlabel(r"$\lambda_{max}$ of $\nabla^2L_{n-1}(\theta_{n-1})$")
    ax.set_ylabel(r"$\|\Delta\theta\|^2$")
    diverged = f", {len(result.failed)} diverged" if result.failed else ""
    ax.set_title(f"{result.name}, {result.side} side: {len(points)} trainings{diverged}, bound held at "
                 f"{sum(p['holds'] for p in points)}", fontsize=10)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    out = _save(fig, path, dpi)
    plt.close(fig)
    return out
