"""The concealment sweep's figures (PNG bytes; matplotlib, Agg backend). Hold is drawn beside
every method, in black, in every panel.

- :func:`ratio_figure`: RMSE of the concealed rows / hold's against the loss rate, a panel
  per (side, mean burst), the three groups as line styles, mean over sources;
- :func:`horizon_figure`: RMSE at the k-th concealed sample of a loss run, k = 1 … 200, a
  panel per (side, group), one setting (default 10 % loss, the longest burst);
- :func:`passivity_figure`: the energy generated at each port (mJ), per method and mean burst,
  beside the loss-free reference's.
"""

from __future__ import annotations

import io
from typing import Any

import numpy as np

from ..features import GROUPS, OTHER_SIDE, SIDES
from .sweep import BASELINE, SweepResult
from .sweep_tables import mean_over_sources

__all__ = ["ratio_figure", "horizon_figure", "passivity_figure", "figures"]

#: A horizon is drawn where at least this many concealed samples sit at it.
MIN_ROWS = 10
_STYLES = {"position": "-", "velocity": "--", "force": ":"}
_SCALE = {"position": (1e3, "mm"), "velocity": (1e3, "mm/s"), "force": (1.0, "N")}


def _plt():
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    return plt


def _png(fig) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    _plt().close(fig)
    return buf.getvalue()


def _colours(methods: tuple[str, ...]) -> dict[str, Any]:
    cmap = _plt().get_cmap("tab10")
    others = [m for m in methods if m != BASELINE]
    out = {m: cmap(i % 10) for i, m in enumerate(others)}
    out[BASELINE] = "black"
    return out


def _legend(axes, **kw: Any) -> None:
    """One legend, in the first panel that drew something labelled (methods of every panel)."""
    seen: dict[str, Any] = {}
    for ax in np.ravel(axes):
        for h, label in zip(*ax.get_legend_handles_labels()):
            seen.setdefault(label, h)
    if seen:
        np.ravel(axes)[0].legend(list(seen.values()), list(seen), frameon=False, **kw)


def ratio_figure(result: SweepResult, transport: str | None = None) -> bytes:
    cfg = result.config
    tr = transport or cfg.transports[0]
    plt = _plt()
    col = _colours(cfg.methods)
    fig, axes = plt.subplots(len(SIDES), len(cfg.bursts), figsize=(3.4 * len(cfg.bursts), 3.0 * len(SIDES)),
                             squeeze=False, sharex=True)
    x = [100 * r for r in cfg.rates]
    for i, side in enumerate(SIDES):
        for j, burst in enumerate(cfg.bursts):
            ax = axes[i][j]
            for m in cfg.methods:
                for g in GROUPS:
                    y = [mean_over_sources(result.rows, f"ratio_{g}", method=m, side=side, rate=r, burst=burst,
                                           transport=tr)[0] for r in cfg.rates]
                    ax.plot(x, y, _STYLES[g], marker="o", ms=3, color=col[m], lw=1.6 if m == BASELINE else 1.1,
                            label=f"{m} {g}" if (i, j) == (0, 0) else None)
            ax.set_title(f"{side} receiver ({OTHER_SIDE[side]}'s rows), mean burst {burst:g}", fontsize=8)
            ax.grid(alpha=0.3)
            ax.set_yscale("log")
            if i == len(SIDES) - 1:
                ax.set_xlabel("packet loss (%)")
            if j == 0:
                ax.set_ylabel("RMSE concealed / hold", fontsize=8)
    _legend(axes, fontsize=6, ncol=2)
    fig.suptitle(f"Concealment ({cfg.mode}, transport {tr}): ratio to hold, mean over sources; "
                 "position solid, velocity dashed, force dotted", fontsize=9)
    fig.tight_layout()
    return _png(fig)


def horizon_figure(result: SweepResult, rate: float | None = None, burst: float | None = None,
                   transport: str | None = None) -> bytes:
    cfg = result.config
    rate = rate if rate is not None else (0.10 if 0.10 in cfg.rates else cfg.rates[-1])
    burst = burst if burst is not None else max(cfg.bursts)
    tr = transport or cfg.transports[0]
    plt = _plt()
    col = _colours(cfg.methods)
    fig, axes = plt.subplots(len(SIDES), len(GROUPS), figsize=(11, 3.0 * len(SIDES)), squeeze=False)
    for i, side in enumerate(SIDES):
        for j, g in enumerate(GROUPS):
            ax = axes[i][j]
            scale, unit = _SCALE[g]
            for m in cfg.methods:
                rmse, count = result.horizon_rmse(side, m, rate, burst, tr)
                k = np.flatnonzero(count >= MIN_ROWS) + 1
                if k.size:
                    ax.plot(k, scale * rmse[k - 1, j], color=col[m], lw=1.8 if m == BASELINE else 1.1, label=m)
            ax.set_title(f"{side} receiver: {OTHER_SIDE[side]}'s {g}", fontsize=8)
            ax.set_xlabel("k-th concealed sample of a loss run (ms)")
            ax.set_ylabel(f"RMSE ({unit})", fontsize=8)
            ax.grid(alpha=0.3)
    _legend(axes, fontsize=7)
    fig.suptitle(f"Error against horizon ({cfg.mode}, {rate:.0%} loss, mean burst {burst:g}, transport {tr}), "
                 f"pooled over sources and seeds, k with >= {MIN_ROWS} samples; hold in black", fontsize=9)
    fig.tight_layout()
    return _png(fig)


def passivity_figure(result: SweepResult, rate: float | None = None, transport: str | None = None) -> bytes | None:
    """None for a replay sweep (no loop, no port energy)."""
    if not result.loops:
        return None
    cfg = result.config
    rate = rate if rate is not None else (0.10 if 0.10 in cfg.rates else cfg.rates[-1])
    tr = transport or cfg.transports[0]
    plt = _plt()
    col = _colours(cfg.methods)
    fig, axes = plt.subplots(1, len(SIDES), figsize=(5.2 * len(SIDES), 3.2), squeeze=False)
    width = 0.8 / (len(cfg.methods) + 1)
    x = np.arange(len(cfg.bursts))
    for ax, side in zip(axes[0], SIDES):
        for n, m in enumerate(cfg.methods):
            y = [1e3 * mean_over_sources(result.loops, f"generated_{side}_j", method=m, rate=rate, burst=b,
                                         transport=tr)[0] for b in cfg.bursts]
            ax.bar(x + n * width, y, width, color=col[m], label=m)
        ref = [1e3 * mean_over_sources(result.loops, f"reference_generated_{side}_j", method=BASELINE, rate=rate,
                                       burst=b, transport=tr)[0] for b in cfg.bursts]
        ax.bar(x + len(cfg.methods) * width, ref, width, color="#cccccc", hatch="//", label="loss-free reference")
        ax.set_xticks(x + 0.4 - width / 2, [f"burst {b:g}" for b in cfg.bursts])
        ax.set_ylabel("energy generated (mJ)")
        ax.set_ylim(bottom=0.0)
        ax.set_title(f"{side} port: max(0, −min E), E = −Σ F·v·Δt", fontsize=8)
        ax.grid(alpha=0.3, axis="y")
    _legend(axes, fontsize=7)
    fig.suptitle(f"Passivity observer ({cfg.mode}, {rate:.0%} loss, transport {tr}), mean over sources", fontsize=9)
    fig.tight_layout()
    return _png(fig)


def figures(result: SweepResult, transport: str | None = None) -> dict[str, bytes]:
    """File name → PNG bytes at ``transport`` (default: the sweep's first); the passivity figure
    only in closed loop."""
    tr = transport if transport in result.config.transports else None
    out = {"sweep_ratio.png": ratio_figure(result, tr), "sweep_horizon.png": horizon_figure(result, transport=tr)}
    p = passivity_figure(result, transport=tr)
    if p is not None:
        out["sweep_passivity.png"] = p
    return out
