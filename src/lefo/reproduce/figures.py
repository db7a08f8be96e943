"""The report's figures, drawn with matplotlib (Agg) from the assembled results, as PNG bytes.

Each function takes the section of the report data it draws (see :mod:`lefo.reproduce.report`
for the layout) and returns PNG bytes, or ``None`` when the section is empty.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from ..features import FEATURES
from .published import DATASET_TITLES, FIG2_RANGE_PERCENT

__all__ = ["fig2_accuracy", "fig3_bound", "fig4_parameter_space",
           "METHOD_COLOURS", "SIDE_COLOURS"]

SIDE_COLOURS = {"human": "#1f5fa8", "robot": "#d9822b"}
METHOD_COLOURS = {"lefo": "#1f5fa8", "mse": "#6baed6", "hold": "#7f7f7f", "extrapolation": "#2ca02c",
                  "kalman": "#9467bd", "var": "#8c564b", "truth": "#111111"}
SHORT = ["pos x", "pos y", "pos z", "vel x", "vel y", "vel z", "force x", "force y", "force z"]
DPI = 96


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update({"font.size": 9, "axes.spines.top": False, "axes.spines.right": False,
                         "axes.grid": True, "grid.alpha": 0.25, "figure.dpi": DPI})
    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=DPI, bbox_inches="tight", metadata={"Software": None})
    import matplotlib.pyplot as plt

    plt.close(fig)
    return buf.getvalue()


def title(dataset: str) -> str:
    return DATASET_TITLES.get(dataset, dataset.replace("_", " "))


def fig2_accuracy(rows: list[dict[str, Any]], datasets: list[str]) -> bytes | None:
    """Fig. 2: LeFo accuracy ± std per feature, human side beside robot side, one panel per dataset."""
    rows = [r for r in rows if r["method"] == "lefo" and r["metric"] == "accuracy"]
    if not rows:
        return None
    plt = _plt()
    ncol = 2
    nrow = int(np.ceil(len(datasets) / ncol))
    fig, axes = plt.subplots(nrow, ncol, figsize=(11, 2.3 * nrow), sharey=True, squeeze=False)
    x = np.arange(len(FEATURES))
    width = 0.38
    for ax, ds in zip(axes.flat, datasets):
        for j, side in enumerate(("human", "robot")):
            vals = {r["feature"]: r for r in rows if r["dataset"] == ds and r["side"] == side}
            mean = np.array([vals[f]["mean"] if f in vals and vals[f]["mean"] is not None else np.nan for f in FEATURES])
            std = np.array([vals[f]["std"] or 0.0 if f in vals else 0.0 for f in FEATURES])
            ax.bar(x + (j - 0.5) * width, 100 * mean, width, yerr=100 * std, capsize=2,
                   color=SIDE_COLOURS[side], label=f"{side} side", error_kw={"elinewidth": 0.8})
        ax.set_title(title(ds), fontsize=9)
        ax.set_xticks(x, SHORT, fontsize=7, rotation=30)
        ax.set_ylim(0, 100)
    for ax in axes.flat[len(datasets):]:
        ax.axis("off")
    for ax in axes[:, 0]:
        ax.set_ylabel("accuracy (%)")
    handles, labels = axes.flat[0].get_legend_handles_labels()
    lo_h, hi_h = FIG2_RANGE_PERCENT["human"]
    lo_r, hi_r = FIG2_RANGE_PERCENT["robot"]
    fig.legend(handles, ["human side (predicts robot)", "robot side (predicts human)"], loc="upper center",
               ncol=2, frameon=False, bbox_to_anchor=(0.5, 1.02))
    fig.text(0.5, -0.01, f"paper (recorded data): human side {lo_h}–{hi_h} %, robot side {lo_r}–{hi_r} %",
             ha="center", fontsize=8, color="#555")
    fig.tight_layout()
    return _png(fig)


def fig3_bound(verification: dict[str, Any], dataset: str) -> bytes | None:
    """Fig. 3: per update step the actual loss change L, ½ΔθᵀHΔθ, the bound ½λ_max‖Δθ‖², and Δθᵀ∇L."""
    item = verification.get(dataset)
    if not item or not item.get("steps"):
        return None
    plt = _plt()
    steps = item["steps"]
    k = np.arange(1, len(steps) + 1)
    fig, ax = plt.subplots(figsize=(8, 3.2))
    series = [("L", "actual L = L(θₙ) − L(θₙ₋₁)", "#111111", "-"),
              ("second_order", "½ ΔθᵀHΔθ", "#2ca02c", "--"),
              ("bound", "bound ½ λ_max ‖Δθ‖²", "#d62728", "-"),
              ("first_order", "Δθᵀ∇L (assumed ≈ 0)", "#9467bd", ":")]
    for field, label, colour, style in series:
        vals = np.array([s.get(field) if s.get(field) is not None else np.nan for s in steps], dtype=float)
        ax.plot(k, vals, style, color=colour, label=label, lw=1.4, marker="o" if len(k) < 40 else None, ms=3)
    ax.axhline(0, color="#999", lw=0.6)
    ax.set_xlabel("online update step n")
    ax.set_ylabel("loss change (normalised units)")
    side = item.get("side", "")
    held = item.get("fraction_held")
    ax.set_title(f"{title(dataset)}, {side} side: bound held at "
                 f"{'–' if held is None else f'{100 * held:.0f} %'} of {len(steps)} steps", fontsize=9)
    ax.legend(fontsize=8, frameon=False, ncol=2)
    fig.tight_layout()
    return _png(fig)


def fig4_parameter_space(points: list[dict[str, Any]]) -> bytes | None:
    """Fig. 4: one point per training setting, λ_max against ‖Δθ‖², coloured by the measured L."""
    pts = [p for p in points if p.get("lambda_max") is not None and p.get("dtheta_sq") is not None]
    if not pts:
        return None
    plt = _plt()
    fig, ax = plt.subplots(figsize=(8, 3.6))
    x = np.array([p["dtheta_sq"] for p in pts], dtype=float)
    y = np.array([p["lambda_max"] for p in pts], dtype=float)
    c = np.array([p["L"] if p.get("L") is not None else np.nan for p in pts], dtype=float)
    sc = ax.scatter(x, y, c=c, cmap="viridis", s=46, edgecolor="k", linewidth=0.4)
    for p, xi, yi in zip(pts, x, y):
        ax.annotate(p.get("setting", ""), (xi, yi), fontsize=6.5, xytext=(3, 3), textcoords="offset points")
    if np.all(x > 0):
        ax.set_xscale("log")
    fig.colorbar(sc, ax=ax, label="measured L")
    ax.set_xlabel("‖Δθ‖²")
    ax.set_ylabel("λ_max of the Hessian")
    ax.set_title("parameter space of the bound: one point per training setting", fontsize=9)
    fig.tight_layout()
    return _png(fig)
