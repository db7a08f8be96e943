"""The concealment sweep: loss rates × mean burst lengths × datasets, every method, both
receivers, as a table (Markdown + JSON) and a plot (PNG).

Each cell is :func:`lefo.realtime.conceal.conceal_trace` on the dataset's chronological
test part, with the baselines fitted on its training part and the same seeded loss
schedule for every method. The headline number is the LeFo accuracy (the paper's metric,
mean over the nine features) of the *concealed* rows; the JSON keeps every metric and
subset.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..errors import ConfigError
from ..features import SIDES
from ..trace import Trace
from ._files import write_bytes, write_json
from .conceal import ConcealConfig, conceal_trace
from .lean import LeanModel
from .methods import METHODS, lean_models, streaming_predictors

__all__ = ["SweepTable", "concealment_sweep", "DEFAULT_RATES", "DEFAULT_BURSTS"]

log = logging.getLogger(__name__)

DEFAULT_RATES: tuple[float, ...] = (0.01, 0.05, 0.10, 0.20)
DEFAULT_BURSTS: tuple[float, ...] = (1.0, 5.0, 20.0)


@dataclass(frozen=True)
class SweepTable:
    """One row per (dataset, receiver, method, loss rate, mean burst)."""

    rows: list[dict[str, Any]]
    rates: tuple[float, ...]
    bursts: tuple[float, ...]
    methods: tuple[str, ...]
    seed: int
    guard: float | None = 0.5

    def to_json(self) -> dict[str, Any]:
        return {"rates": list(self.rates), "bursts": list(self.bursts), "methods": list(self.methods),
                "seed": self.seed, "guard": self.guard, "rows": self.rows}

    def value(self, dataset: str, receiver: str, method: str, rate: float, burst: float,
              metric: str = "accuracy_concealed") -> float:
        for r in self.rows:
            if (r["dataset"], r["receiver"], r["method"], r["loss_rate"], r["burst_mean"]) == (dataset, receiver, method, rate, burst):
                v = r.get(metric)
                return float("nan") if v is None else float(v)
        return float("nan")

    @property
    def datasets(self) -> list[str]:
        return list(dict.fromkeys(r["dataset"] for r in self.rows))

    def to_markdown(self, metric: str = "accuracy_concealed", higher_is_better: bool = True, scale: float = 1.0,
                    label: str = "LeFo accuracy of the concealed rows") -> str:
        """Per receiver, a table: rows = dataset × loss × burst, columns = methods (best in bold)."""
        out = []
        for side in SIDES:
            out.append(f"**{side} side receiving the {'robot' if side == 'human' else 'human'}'s samples** — {label}\n")
            out.append("| dataset | loss | burst | " + " | ".join(self.methods) + " |")
            out.append("|---|---|---|" + "---|" * len(self.methods))
            for ds in self.datasets:
                for rate in self.rates:
                    for burst in self.bursts:
                        vals = [self.value(ds, side, m, rate, burst, metric) * scale for m in self.methods]
                        finite = [v for v in vals if np.isfinite(v)]
                        best = (max(finite) if higher_is_better else min(finite)) if finite else None
                        cells = [("**%.4g**" % v) if best is not None and v == best else ("%.4g" % v if np.isfinite(v) else "–")
                                 for v in vals]
                        out.append(f"| {ds} | {rate:.0%} | {burst:g} | " + " | ".join(cells) + " |")
            out.append("")
        return "\n".join(out)

    def to_markdown_summary(self, metric: str = "accuracy_concealed", higher_is_better: bool = True,
                            scale: float = 1.0, label: str = "LeFo accuracy of the concealed rows") -> str:
        """Per receiver: the mean over datasets per (loss, burst), and each method's wins (cells where it is best)."""
        out = []
        for side in SIDES:
            wins = {m: 0 for m in self.methods}
            for ds in self.datasets:
                for rate in self.rates:
                    for burst in self.bursts:
                        vals = {m: self.value(ds, side, m, rate, burst, metric) for m in self.methods}
                        finite = {m: v for m, v in vals.items() if np.isfinite(v)}
                        if finite:
                            best = (max if higher_is_better else min)(finite.values())
                            for m, v in finite.items():
                                wins[m] += int(v == best)
            cells = len(self.datasets) * len(self.rates) * len(self.bursts)
            out.append(f"**{side} side** (receives the {'robot' if side == 'human' else 'human'}'s samples), {label}: mean over "
                       f"{len(self.datasets)} datasets; best of {cells} cells: "
                       + ", ".join(f"{m} {wins[m]}" for m in self.methods) + "\n")
            out.append("| loss | burst | " + " | ".join(self.methods) + " |")
            out.append("|---|---|" + "---|" * len(self.methods))
            for rate in self.rates:
                for burst in self.bursts:
                    vals = [scale * float(np.nanmean([self.value(ds, side, m, rate, burst, metric) for ds in self.datasets]))
                            for m in self.methods]
                    best = max(vals) if higher_is_better else min(vals)
                    out.append(f"| {rate:.0%} | {burst:g} | " + " | ".join(
                        ("**%.4f**" % v) if v == best else "%.4f" % v for v in vals) + " |")
            out.append("")
        return "\n".join(out)

    def plot(self, path: str | os.PathLike, metric: str = "accuracy_concealed",
             label: str = "LeFo accuracy, concealed rows (mean over datasets)") -> Path:
        """PNG: one panel per (receiver, mean burst); x = loss rate, a line per method."""
        import io

        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, axes = plt.subplots(len(SIDES), len(self.bursts), figsize=(3.2 * len(self.bursts), 2.8 * len(SIDES)),
                                 squeeze=False, sharex=True)
        for i, side in enumerate(SIDES):
            for j, burst in enumerate(self.bursts):
                ax = axes[i][j]
                for method in self.methods:
                    ys = [np.nanmean([self.value(ds, side, method, r, burst, metric) for ds in self.datasets])
                          for r in self.rates]
                    ax.plot([100 * r for r in self.rates], ys, marker="o", label=method)
                ax.set_title(f"{side} receiver, mean burst {burst:g}", fontsize=9)
                ax.grid(alpha=0.3)
                if i == len(SIDES) - 1:
                    ax.set_xlabel("packet loss (%)")
                if j == 0:
                    ax.set_ylabel(label, fontsize=7)
        axes[0][0].legend(fontsize=7)
        fig.tight_layout()
        buf = io.BytesIO()
        fig.savefig(buf, format="png", dpi=110)
        plt.close(fig)
        return write_bytes(path, buf.getvalue())

    def write(self, folder: str | os.PathLike, note: str = "") -> dict[str, Path]:
        """``sweep.json``, ``sweep.md`` and ``sweep.png`` in ``folder`` (created); ``note``
        (e.g. the command that made it) heads the Markdown."""
        folder = Path(folder)
        folder.mkdir(parents=True, exist_ok=True)
        guard = ("every method's concealment clipped to the training range widened by "
                 f"{self.guard:g}× its width" if self.guard is not None else "no envelope guard")
        md = (f"# Concealment sweep\n\n{note + chr(10) + chr(10) if note else ''}Seed {self.seed}; {guard}.\n\n## Summary\n\n" + self.to_markdown_summary() + "\n"
              + self.to_markdown_summary("rmse_position_concealed", False, 1e3, "position RMSE of the concealed rows (mm)")
              + "\n## Per dataset\n\n"
              + self.to_markdown() + "\n"
              + self.to_markdown("rmse_position_concealed", higher_is_better=False, scale=1e3,
                                 label="position RMSE of the concealed rows (mm)"))
        return {"json": write_json(folder / "sweep.json", self.to_json()),
                "markdown": write_bytes(folder / "sweep.md", md.encode()),
                "png": self.plot(folder / "sweep.png")}


def _cell_rows(dataset: str, config: ConcealConfig, result: Any) -> list[dict[str, Any]]:
    rows = []
    for side, methods in result.scores.items():
        for method, subsets in methods.items():
            row: dict[str, Any] = {"dataset": dataset, "receiver": side, "method": method,
                                   "loss_rate": config.loss_rate, "burst_mean": config.burst_mean,
                                   "rows": subsets["all"]["rows"], "concealed": subsets["concealed"]["rows"],
                                   "measured_mean_burst": result.channel[side]["mean_burst"]}
            for subset in ("all", "concealed"):
                entry = subsets[subset]
                for name in ("accuracy", "range_accuracy", "nrmse_accuracy"):
                    vals = [v for v in entry.get("metrics", {}).get(name, []) if v is not None]
                    row[f"{name}_{subset}"] = float(np.mean(vals)) if vals else None
                for g, v in entry.get("rmse_group", {}).items():
                    row[f"rmse_{g}_{subset}"] = v
            rows.append(row)
    return rows


def concealment_sweep(items: Sequence[tuple[Trace, Any]], rates: Sequence[float] = DEFAULT_RATES,
                      bursts: Sequence[float] = DEFAULT_BURSTS, seed: int = 0,
                      methods: Sequence[str] = METHODS, delay_ms: float = 0.0, jitter_ms: float = 0.0,
                      progress: Callable[[str], None] | None = None, guard: float | None = 0.5) -> SweepTable:
    """Run the sweep over ``items`` = (trace, checkpoint) pairs.

    ``trace`` is the whole trace (its test part is concealed, its training part fits the
    baselines); ``checkpoint`` a path accepted by :func:`lefo.realtime.methods.side_folders`
    or a dict side → :class:`LeanModel` (None when ``lefo`` is not among the methods).
    ``guard``: envelope margin clipping every method's concealment (None: unguarded).
    """
    if not items:
        raise ConfigError("the sweep needs at least one (trace, checkpoint) pair")
    rows: list[dict[str, Any]] = []
    for trace, checkpoint in items:
        lean: dict[str, LeanModel] | None
        if checkpoint is None:
            lean = None
        elif isinstance(checkpoint, dict):
            lean = checkpoint
        else:
            lean = lean_models(checkpoint)
        predictors = streaming_predictors(tuple(methods), trace, lean, guard=guard)
        test = trace.split()[2]
        name = str(trace.name)
        for rate in rates:
            for burst in bursts:
                config = ConcealConfig(loss_rate=float(rate), burst_mean=float(burst), delay_ms=delay_ms,
                                       jitter_ms=jitter_ms, seed=seed)
                result = conceal_trace(test, predictors, config)
                rows.extend(_cell_rows(name, config, result))
                if progress is not None:
                    progress(f"{name}: loss {rate:.0%}, burst {burst:g}")
    return SweepTable(rows=rows, rates=tuple(float(r) for r in rates), bursts=tuple(float(b) for b in bursts),
                      methods=tuple(methods), seed=seed, guard=guard)
