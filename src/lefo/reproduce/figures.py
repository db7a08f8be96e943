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

__all__ = ["fig2_accuracy", "fig3_bound", "fig4_parameter_space", "conceal_sweep", "conceal_stretch",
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


def conceal_sweep(rows: list[dict[str, Any]], metric: str = "accuracy_concealed") -> bytes | None:
    """Concealment accuracy on the lost samples against loss rate, one panel per mean burst length."""
    rows = [r for r in rows if r.get(metric) is not None]
    if not rows:
        return None
    plt = _plt()
    bursts = sorted({r["burst"] for r in rows})
    methods = sorted({r["method"] for r in rows}, key=lambda m: list(METHOD_COLOURS).index(m)
                     if m in METHOD_COLOURS else 99)
    fig, axes = plt.subplots(1, len(bursts), figsize=(3.6 * len(bursts), 3.0), sharey=True, squeeze=False)
    for ax, burst in zip(axes[0], bursts):
        for m in methods:
            sel = [r for r in rows if r["burst"] == burst and r["method"] == m]
            losses = sorted({r["loss"] for r in sel})
            mean = [np.mean([r[metric] for r in sel if r["loss"] == lo]) for lo in losses]
            ax.plot(100 * np.array(losses), 100 * np.array(mean), marker="o", ms=3,
                    color=METHOD_COLOURS.get(m, None), label=m)
        ax.set_title(f"mean burst {burst:g} samples", fontsize=9)
        ax.set_xlabel("loss rate (%)")
    axes[0, 0].set_ylabel("accuracy on lost samples (%)")
    axes[0, -1].legend(fontsize=8, frameon=False)
    fig.tight_layout()
    return _png(fig)


def conceal_stretch(stretch: dict[str, Any]) -> bytes | None:
    """A stretch of one feature: the truth, the lost samples shaded, each method's concealment over it."""
    if not stretch or not stretch.get("time_s"):
        return None
    plt = _plt()
    t = np.asarray(stretch["time_s"], dtype=float)
    truth = np.asarray(stretch["truth"], dtype=float)
    lost = np.asarray(stretch["lost"], dtype=bool)
    fig, ax = plt.subplots(figsize=(10, 3.2))
    edges = np.flatnonzero(np.diff(np.concatenate([[0], lost.astype(int), [0]])))
    for a, b in zip(edges[::2], edges[1::2]):
        ax.axvspan(t[a] - 0.0005, t[min(b, len(t)) - 1] + 0.0005, color="#f4a6a6", alpha=0.45, lw=0)
    ax.plot(t, truth, color="#9aa3ad", lw=3.0, label="truth", zorder=1)
    # each method's output only where it concealed (plus the samples either side of each gap):
    # where a sample arrived, every method passes the true value through
    near = lost | np.concatenate([lost[1:], [False]]) | np.concatenate([[False], lost[:-1]])
    for name, vals in stretch["methods"].items():
        v = np.where(near, np.asarray(vals, dtype=float), np.nan)
        ax.plot(t, v, lw=1.4, color=METHOD_COLOURS.get(name), label=name, marker=".", ms=3, zorder=2)
    ax.plot([], [], color="#f4a6a6", lw=6, alpha=0.6, label="lost samples")
    ax.set_xlabel("time (s)")
    ax.set_ylabel(stretch.get("unit_label", stretch.get("feature", "")))
    ax.set_title(f"{title(stretch['dataset'])}, {stretch['side']} side receives {stretch['feature']}: "
                 f"{100 * stretch.get('loss', 0):.0f} % loss, mean burst {stretch.get('burst', 0):g}", fontsize=9)
    ax.legend(fontsize=8, frameon=False, ncol=4, loc="best")
    fig.tight_layout()
    return _png(fig)
