"""The results :func:`lefo.evaluate` and :func:`lefo.conceal` return: frozen, with a table
(``to_frame()``, pandas), the JSON the commands print (``to_json()``), a figure (``plot()``,
matplotlib axes, hold-last-sample drawn beside every method) and a readable ``repr``.

RMSE per feature group (position m, velocity m/s, force N) in the summaries is the root mean
square over the group's three features: sqrt(mean of the three per-feature MSEs).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pandas as pd

from .errors import ConfigError
from .evaluate import EvaluationResult
from .features import FEATURES, GROUPS, OTHER_SIDE, SIDES, UNITS, feature_index
from .metrics import REPORTED, TABLE
from .conceal.run import LoopRun
from .conceal.session import ConcealSession

__all__ = ["Evaluation", "Concealment"]

_GROUP_UNITS = ", ".join(f"{g} {u}" for g, u in UNITS.items())


def _group_rmse(per_feature: Any) -> dict[str, float]:
    v = np.asarray(per_feature, dtype=np.float64)
    return {g: float(np.sqrt(np.mean(v[sl] ** 2))) for g, sl in GROUPS.items()}


def _table(title: str, rows: dict[str, dict[str, float]]) -> list[str]:
    """Aligned text rows: method, then the RMSE per group and its ratio to hold."""
    hold = rows.get("hold")
    width = max(len(m) for m in rows)
    lines = [f"  {title}", "    " + " " * width + "".join(f"{g:>20}" for g in GROUPS)]
    for method, vals in rows.items():
        cells = []
        for g in GROUPS:
            ratio = f" ({vals[g] / hold[g]:.2f}x)" if hold and hold[g] > 0 and method != "hold" else ""
            cells.append(f"{vals[g]:.3g}{ratio}".rjust(20))
        lines.append(f"    {method:<{width}}" + "".join(cells))
    return lines


def _new_axes(ax: Any) -> Any:
    if ax is not None:
        return ax
    # pyplot only when a figure is drawn: it picks a GUI backend and costs ~0.3 s to import
    import matplotlib.pyplot as plt

    return plt.subplots(figsize=(8, 3.5), layout="constrained")[1]


@dataclass(frozen=True, eq=False)
class Evaluation:
    """One-step (or ``horizon``-step) scores on a trace's test part; see :func:`lefo.evaluate`.

    ``result`` is the :class:`~lefo.evaluate.EvaluationResult` ``lefo evaluate`` writes
    (``scores[side][method][metric]`` = {"mean": (9,), "std": (9,), "runs": int}).
    """

    result: EvaluationResult

    @property
    def methods(self) -> tuple[str, ...]:
        return self.result.methods

    @property
    def failed(self) -> dict[str, dict[str, str]]:
        """side → {method: why it could not be fitted}: reported, not silently dropped."""
        return self.result.failed

    def to_json(self) -> dict[str, Any]:
        return self.result.to_json()

    def to_markdown(self) -> str:
        return self.result.to_markdown()

    def to_frame(self) -> pd.DataFrame:
        """One row per side, method, metric and feature: mean, std (over runs) and runs."""
        rows = []
        for side, per in self.result.scores.items():
            for method in self.methods:
                for metric in REPORTED:
                    sc = per[method][metric]
                    for f, name in enumerate(FEATURES):
                        rows.append({"side": side, "method": method, "metric": metric, "feature": name,
                                     "mean": sc["mean"][f], "std": sc["std"][f], "runs": sc["runs"]})
        return pd.DataFrame(rows, columns=["side", "method", "metric", "feature", "mean", "std", "runs"])

    def plot(self, metric: str = "rmse", side: str = "human", ax: Any = None) -> Any:
        """Bars per feature and method (hold first) of one metric on one side; returns the axes."""
        if metric not in REPORTED:
            raise ConfigError(f"metric must be one of {REPORTED}; got {metric!r}")
        if side not in self.result.scores:
            raise ConfigError(f"side must be one of {tuple(self.result.scores)}; got {side!r}")
        ax = _new_axes(ax)
        order = ["hold", *(m for m in self.methods if m != "hold")]
        width = 0.8 / len(order)
        x = np.arange(len(FEATURES))
        for i, method in enumerate(order):
            sc = self.result.scores[side][method][metric]
            ax.bar(x + (i - (len(order) - 1) / 2) * width, sc["mean"], width, yerr=sc["std"], label=method,
                   color="0.6" if method == "hold" else None)
        ax.set_xticks(x, FEATURES, rotation=30, ha="right")
        if metric == "rmse":
            ax.set_yscale("log")
            ax.set_ylabel(f"RMSE ({_GROUP_UNITS})")
        else:
            ax.set_ylabel(TABLE[metric].label + (" (higher is better)" if TABLE[metric].higher_is_better else ""))
        ax.set_title(f"{self.result.dataset}: {side} side predicts the {OTHER_SIDE[side]}, "
                     f"horizon {self.result.horizon}")
        ax.legend(fontsize="small")
        return ax

    def __repr__(self) -> str:
        r = self.result
        lines = [f"Evaluation({r.dataset!r}, horizon {r.horizon}, {r.test_samples} test rows, "
                 f"methods {', '.join(self.methods)})"]
        for side, per in r.scores.items():
            rows = {m: _group_rmse(per[m]["rmse"]["mean"]) for m in self.methods}
            lines += _table(f"{side} side predicts the {OTHER_SIDE[side]}: RMSE ({_GROUP_UNITS}; × hold)", rows)
        for side, why in self.failed.items():
            lines += [f"  left out ({side} side): {m}: {msg}" for m, msg in why.items()]
        return "\n".join(lines)


@dataclass(frozen=True, eq=False)
class Concealment:
    """Both receivers of a lossy link concealed by every method; see :func:`lefo.conceal`.

    ``session`` is the :class:`~lefo.conceal.session.ConcealSession` ``lefo conceal`` prints:
    ``runs[method]`` the :class:`~lefo.conceal.run.LoopRun` (per receiver: ``used``, ``true``,
    ``concealed``, ``horizon``, ``scored`` rows), ``table`` the summary against hold.
    """

    session: ConcealSession
    guard: float | None = 0.5

    @property
    def mode(self) -> str:
        return self.session.mode

    @property
    def methods(self) -> tuple[str, ...]:
        return tuple(self.session.runs)

    @property
    def runs(self) -> dict[str, LoopRun]:
        return self.session.runs

    def to_json(self) -> dict[str, Any]:
        """The JSON of ``lefo conceal --json`` for the same settings."""
        return {**self.session.to_json(), "guard": self.guard}

    def to_markdown(self) -> str:
        return self.session.to_markdown()

    def to_frame(self) -> pd.DataFrame:
        """One row per receiver and method: scored concealed rows, RMSE per group and its ratio to hold."""
        rows = []
        for r in self.session.table:
            row = {"receiver": r["receiver"], "method": r["method"], "concealed_rows": r["concealed_rows"]}
            row.update({f"rmse_{g}": r["rmse"][g] for g in GROUPS})
            row.update({f"{g}_over_hold": np.nan if r["ratio_to_hold"][g] is None else r["ratio_to_hold"][g]
                        for g in GROUPS})
            rows.append(row)
        return pd.DataFrame(rows)

    def _window(self, side: str, rows: slice | None) -> slice:
        rec = self.session.runs["hold"].receivers[side]
        n = len(rec)
        if rows is not None:
            return slice(*rows.indices(n))
        k = np.where(rec.scored, rec.horizon, 0)  # k-th concealed row of a loss run
        centre = int(np.argmax(k)) if k.any() else n // 2  # the end of hold's longest loss run
        lo = max(0, min(centre - 150, n - 400))
        return slice(lo, min(n, lo + 400))

    def plot(self, side: str = "human", feature: str | int | None = None, ax: Any = None,
             rows: slice | None = None) -> Any:
        """What the ``side`` receiver used, every method and hold, against the true signal; returns the axes.

        ``feature``: name or index (default: the remote feature that moves most, relative to its
        range, in the rows shown); ``rows``: the rows drawn (default: 400 around hold's longest
        loss run), shaded where hold's receiver concealed. In closed loop each method's run is
        its own (the loop reacts to the concealment): its true signal is drawn dotted beside it.
        """
        if side not in SIDES:
            raise ConfigError(f"side must be one of {SIDES}; got {side!r}")
        win = self._window(side, rows)
        recs = {m: run.receivers[side] for m, run in self.session.runs.items()}
        hold = recs["hold"]
        if feature is None:
            scale = np.ptp(hold.true, axis=0)
            f = int(np.argmax(np.ptp(hold.true[win], axis=0) / np.where(scale > 0, scale, 1.0)))
        else:
            f = feature if isinstance(feature, int) else feature_index(feature)
        ax = _new_axes(ax)
        t = np.arange(win.start, win.stop)
        ax.fill_between(t, 0, 1, where=hold.concealed[win], transform=ax.get_xaxis_transform(), color="0.9",
                        step="mid", label="concealed rows (hold)")
        shared = all(np.array_equal(r.true[win, f], hold.true[win, f]) for r in recs.values())
        if shared:
            ax.plot(t, hold.true[win, f], color="k", lw=1.5, label="true")
        for method, rec in recs.items():
            style = {"color": "0.5", "ls": "--"} if method == "hold" else {}
            line = ax.plot(t, rec.used[win, f], lw=1, label=method, **style)[0]
            if not shared:
                ax.plot(t, rec.true[win, f], lw=0.8, ls=":", color=line.get_color(), label=f"true ({method}'s run)")
        name = FEATURES[f]
        ax.set_xlabel("row (ms)")
        ax.set_ylabel(f"{OTHER_SIDE[side]} {name} ({UNITS[name.split('_')[0]]})")
        c = self.session.runs["hold"].config
        ax.set_title(f"{side} receiver, {self.session.source} ({self.mode}): loss {c['loss_rate']:.0%}, "
                     f"mean burst {c['burst_mean']:g}")
        ax.legend(fontsize="small", ncol=2)
        return ax

    def __repr__(self) -> str:
        c = self.session.runs["hold"].config
        lines = [f"Concealment({self.session.source!r}, {self.mode}, loss {c['loss_rate']:.0%} ({c['loss']}, "
                 f"mean burst {c['burst_mean']:g}), seed {c['seed']}, guard {self.guard})"]
        for side in SIDES:
            rows = {r["method"]: r["rmse"] for r in self.session.table if r["receiver"] == side}
            count = next(r["concealed_rows"] for r in self.session.table if r["receiver"] == side and r["method"] == "hold")
            lines += _table(f"{side} receiver ({count} rows concealed with hold): RMSE on the concealed rows "
                            f"({_GROUP_UNITS}; × hold)", rows)
        return "\n".join(lines)
