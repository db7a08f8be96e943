"""The report's concealment section, from the concealment sweep the ``conceal`` cells ran.

The data is one merged :func:`lefo.conceal.sweep_tables.to_json` (every dataset's cell; the
mode says closed-loop or replay). The section holds issue 11's goals as PASS / FAIL rows, per
receiving side the ratio-to-hold and JND tables (mean over datasets), the closed loop's felt
force / tracking / passivity table, and three figures with hold beside every method.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..conceal.sweep import BASELINE, SweepResult
from ..conceal.sweep_figures import horizon_figure, passivity_figure, ratio_figure
from ..conceal.sweep_tables import from_json, goals, jnd_table, loop_table, merge_json, ratio_table
from ..features import OTHER_SIDE
from .tables import Table

__all__ = ["conceal_items", "conceal_figures", "conceal_csv_rows", "CONCEAL_FIGURES", "merge_conceal"]

CONCEAL_FIGURES = {
    "conceal_ratio.png": "Concealment: RMSE of the concealed samples over hold's against the loss rate, per receiving "
                         "side and mean burst (mean over datasets); position solid, velocity dashed, force dotted; "
                         "hold (black) is 1 by definition.",
    "conceal_horizon.png": "Error against horizon: RMSE at the k-th concealed sample of a loss run (10 % loss, the "
                           "longest mean burst), pooled over datasets and seeds; hold in black beside every method.",
    "conceal_passivity.png": "Passivity observer: energy generated at each port, max(0, −min E) with E = −Σ F·v·Δt, "
                             "per method and mean burst at 10 % loss, beside the loss-free run's.",
}


def merge_conceal(results: list[dict[str, Any]]) -> dict[str, Any] | None:
    """The conceal cells' results (one per dataset) as one sweep JSON (rows and loops joined,
    horizon sums pooled); None when there is none."""
    return merge_json(results) if results else None


def _result(data: dict[str, Any] | None) -> SweepResult | None:
    if not data or not data.get("rows"):
        return None
    return from_json(data)


def _table(title: str, grid: tuple[list[str], list[list[str]]], note: str = "") -> Table:
    return Table(title, grid[0], grid[1], note=note)


def conceal_items(data: dict[str, Any] | None) -> list[Any]:
    """Tables and figure names of the section, in page order (empty without a sweep)."""
    res = _result(data)
    if res is None:
        return []
    cfg = res.config
    tr = cfg.transports[0]
    mode = cfg.mode
    how = ("closed loop: the losses inside the simulator's 1 kHz loop, the operator feels and the robot follows the "
           "concealed values" if mode == "closed-loop" else
           "replay of the recorded trace with the information boundary (no own sample that depends on the lost "
           "stream is seen during a loss run)")
    items: list[Any] = []
    body = []
    for side, m, found in goals(res, tr):
        for g in found:
            body.append([side, m or BASELINE, "PASS" if g.passed else "FAIL", g.text, f"{g.value:.3f}"])
    items.append(Table(f"concealment goals (issue 11), {mode}, best method per side", ["side", "method", "result",
                       "goal", "measured"], body, note=f"{how}; {len(cfg.seeds)} seed(s), transport {tr}."))
    for side in ("human", "robot"):
        items.append(_table(f"concealment ({mode}), {side} side receiving the {OTHER_SIDE[side]}'s samples: RMSE of the "
                            "concealed samples / hold's, position / velocity / force, mean over datasets",
                            ratio_table(res, side, tr), note="columns: loss rate / mean burst (1 = Bernoulli)."))
        items.append(_table(f"concealment ({mode}), {side} side: fraction of concealed samples within the JND, "
                            "position / velocity / force", jnd_table(res, side, tr),
                            note=f"JND: position {1e3 * cfg.jnd.position_m:g} mm; velocity and force the deadband's "
                                 f"Weber rule ({cfg.jnd.force.k:.0%} of the true value, floors "
                                 f"{cfg.jnd.velocity.floor:g} m/s, {cfg.jnd.force.floor:g} N)."))
    items += ["conceal_ratio.png", "conceal_horizon.png"]
    if res.loops:
        items.append(_table(f"closed loop: the force the operator felt against the loss-free run, the robot's tracking "
                            "error, and the energy generated at each port", loop_table(res, tr),
                            note="a run is active when it generates more than "
                                 f"{1e3 * cfg.jnd.active_margin_j:g} mJ beyond its loss-free reference at a port."))
        items.append("conceal_passivity.png")
    return items


def conceal_figures(data: dict[str, Any] | None) -> dict[str, bytes]:
    """The section's PNGs by file name."""
    res = _result(data)
    if res is None:
        return {}
    out = {"conceal_ratio.png": ratio_figure(res), "conceal_horizon.png": horizon_figure(res)}
    p = passivity_figure(res)
    if p is not None:
        out["conceal_passivity.png"] = p
    return out


#: The per-row yardsticks the report's CSV carries (mean over seeds).
CSV_METRICS = ("ratio_position", "ratio_velocity", "ratio_force", "rmse_position", "rmse_velocity", "rmse_force",
               "jnd_position", "jnd_velocity", "jnd_force", "accuracy")


def conceal_csv_rows(data: dict[str, Any] | None) -> list[dict[str, Any]]:
    """``results.csv`` rows: one per (dataset, side, method, setting, metric), mean / std / n over seeds."""
    if not data:
        return []
    groups: dict[tuple, list[dict[str, Any]]] = {}
    for r in data.get("rows", []):
        key = (r["source"], r["side"], r["method"], f"{data.get('mode')} loss={r['rate']:g} burst={r['burst']:g} "
               f"transport={r['transport']}")
        groups.setdefault(key, []).append(r)
    out = []
    for (src, side, method, setting), rows in groups.items():
        for metric in CSV_METRICS:
            vals = np.array([r[metric] for r in rows if isinstance(r.get(metric), (int, float))], dtype=float)
            vals = vals[np.isfinite(vals)]
            if vals.size:
                out.append({"table": "conceal", "dataset": src, "side": side, "method": method, "metric": metric,
                            "setting": setting, "mean": float(vals.mean()), "std": float(vals.std()),
                            "n": int(vals.size)})
    return out
