"""The concealment sweep's tables: means over sources per side, the goals as pass/fail lines,
Markdown, CSV and JSON.

Averaging: a value is first averaged over the seeds of one source (dataset or trace), then
over sources. A ratio to hold is undefined where hold's RMSE is 0 (e.g. force in free air,
which hold conceals exactly): such a ratio is +inf when the method erred at all; it is left
out of the mean over sources (the mean says over how many) but counts in the "never worse
than hold" check, where it fails.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from typing import Any, Iterable

import numpy as np

from ..features import GROUPS, OTHER_SIDE, SIDES, UNITS
from ..network.deadband import DeadbandConfig
from .sweep import BASELINE, SweepConfig, SweepResult, merge, method_parts
from .yardsticks import MAX_K, JndConfig, ratio_to_hold

__all__ = ["source_means", "mean_over_sources", "Goal", "goal_lines", "best_method", "csv_text",
           "to_json", "from_json", "merge_json", "md", "Grid", "goals", "headline_table", "ratio_table", "jnd_table", "loop_table", "dataset_table",
           "trial_table", "trial_lines", "GOALS", "GOAL_RATE", "CONTACT", "TAPPING"]

_GROUPS = tuple(GROUPS)
_SHORT = {"position": "p", "velocity": "v", "force": "f"}
#: Issue 11's goals at 10 % Gilbert–Elliott loss, mean bursts 5 and 20: ratio to hold per group.
GOALS: dict[str, float] = {"position": 0.4, "velocity": 0.6, "force": 0.35}
GOAL_RATE, GOAL_BURSTS, BERNOULLI_GOAL, NEVER_WORSE = 0.10, (5.0, 20.0), 0.75, 1.05
#: The simulated datasets with contact, and those that tap (issue 11's force goal at burst 20).
TAPPING = ("tapping_max_stiffness_z", "tapping_max_stiffness_yz", "tap_and_hold_max_stiffness_z_fast",
           "tap_and_hold_max_stiffness_z_slow")
CONTACT = (*TAPPING, "drag_max_stiffness_y", "holding", "shearing")


#: id(rows) → (rows, row count, {selection keys: {their values: matching rows}}): the tables ask
#: thousands of selections of the same rows (a full sweep has ~10⁴ rows), each a dict look-up.
_INDEX: dict[int, tuple[list, int, dict]] = {}


def _select(rows: Iterable[dict[str, Any]], **where: Any) -> list[dict[str, Any]]:
    """The rows whose fields equal ``where``'s values, in order."""
    if not isinstance(rows, list) or not where:
        return [r for r in rows if all(r.get(k) == v for k, v in where.items())]
    entry = _INDEX.get(id(rows))
    if entry is None or entry[0] is not rows or entry[1] != len(rows):
        if len(_INDEX) >= 8:
            _INDEX.clear()
        entry = _INDEX[id(rows)] = (rows, len(rows), {})
    keys = tuple(sorted(where))
    by = entry[2].get(keys)
    if by is None:
        by = entry[2][keys] = {}
        for r in rows:
            by.setdefault(tuple(r.get(k) for k in keys), []).append(r)
    return by.get(tuple(where[k] for k in keys), [])


def _sources(rows: list[dict[str, Any]]) -> list[str]:
    """The sources of ``rows`` in first-seen order."""
    if not isinstance(rows, list):
        return list(dict.fromkeys(r["source"] for r in rows))
    _select(rows, source=None)  # indexes the rows by source (dicts keep first-seen order)
    return [key[0] for key in _INDEX[id(rows)][2][("source",)] if key[0] is not None]


def source_means(rows: list[dict[str, Any]], column: str, **where: Any) -> dict[str, float]:
    """source → mean over its seeds of ``column`` on the rows matching ``where`` (NaN dropped)."""
    out: dict[str, float] = {}
    for src in _sources(rows):
        vals = [float(r[column]) for r in _select(rows, source=src, **where)
                if r.get(column) is not None and not math.isnan(float(r[column]))]
        if vals:
            out[src] = float(np.mean(vals))
    return out


def mean_over_sources(rows: list[dict[str, Any]], column: str, **where: Any) -> tuple[float, int]:
    """(mean over sources of their seed means, restricted to finite values; how many sources)."""
    per = [v for v in source_means(rows, column, **where).values() if math.isfinite(v)]
    return (float(np.mean(per)) if per else math.nan), len(per)


@dataclass(frozen=True)
class Goal:
    """One checked goal: its text, the measured number and whether it passed."""

    text: str
    value: float
    passed: bool

    def line(self) -> str:
        return f"{'PASS' if self.passed else 'FAIL'}  {self.text}: {self.value:.3f}"


def best_method(result: SweepResult, side: str, transport: str) -> str | None:
    """The non-hold method of ``side`` closest to issue 11's goals at 10 % loss, bursts 5 and 20
    (smallest worst ratio / goal over the groups and both bursts); None if only hold ran."""
    best, score = None, math.inf
    for m in result.config.methods:
        if method_parts(m)[side] == BASELINE:  # hold itself, or a pair that holds on this side
            continue
        worst = -math.inf
        for burst in GOAL_BURSTS:
            for g, goal in GOALS.items():
                v, _ = mean_over_sources(result.rows, f"ratio_{g}", method=m, side=side, rate=GOAL_RATE,
                                         burst=burst, transport=transport)
                worst = max(worst, v / goal if math.isfinite(v) else math.inf)
        if worst < score or best is None:
            best, score = m, worst
    return best


def _where_varying(rows: list[dict[str, Any]], group: str, method: str, **where: Any) -> str:
    """", X over the K sources where it varies" when some sources' hold is exact on ``group``
    (RMSE 0 on every seed: the signal is constant there, e.g. the force in free air, and every
    ratio is 0 / 0, counted 1); else ""."""
    hold = source_means(rows, f"rmse_{group}", method=BASELINE, **where)
    varying = [src for src, v in hold.items() if v > 0.0]
    if len(varying) == len(hold) or not varying:
        return ""
    ratios = source_means(rows, f"ratio_{group}", method=method, **where)
    vals = [ratios[s] for s in varying if s in ratios and math.isfinite(ratios[s])]
    return f"; {np.mean(vals):.3f} over the {len(vals)} where it varies" if vals else ""


def _side_goals(result: SweepResult, side: str, m: str, transport: str) -> list[Goal]:
    rows, out = result.rows, []
    sel = dict(method=m, side=side, transport=transport)
    for burst in GOAL_BURSTS:
        for g, goal in GOALS.items():
            v, n = mean_over_sources(rows, f"ratio_{g}", rate=GOAL_RATE, burst=burst, **sel)
            also = _where_varying(rows, g, m, side=side, transport=transport, rate=GOAL_RATE, burst=burst)
            out.append(Goal(f"{side} side, {m}, {GOAL_RATE:.0%} loss, burst {burst:g}, {g} RMSE / hold "
                            f"(mean of {n}{also}) <= {goal:g}", v, v <= goal))
    for g in _GROUPS:
        v, n = mean_over_sources(rows, f"ratio_{g}", rate=GOAL_RATE, burst=1.0, **sel)
        if n:
            out.append(Goal(f"{side} side, {m}, {GOAL_RATE:.0%} Bernoulli loss, {g} RMSE / hold (mean of {n}) "
                            f"<= {BERNOULLI_GOAL:g}", v, v <= BERNOULLI_GOAL))
    never = _never_worse(result, sel)
    if never is not None:
        out.append(never)
    for burst in GOAL_BURSTS:
        acc, n = mean_over_sources(rows, "accuracy", rate=GOAL_RATE, burst=burst, **sel)
        hold, _ = mean_over_sources(rows, "accuracy_hold", rate=GOAL_RATE, burst=burst, **sel)
        if n:
            out.append(Goal(f"{side} side, {m}, burst {burst:g}, LeFo accuracy of the concealed rows above hold's "
                            f"({hold:.3f})", acc, acc > hold))
    return out


#: How the never-worse goal prints an RMSE of each group: unit and scale.
_UNITS = {"position": ("mm", 1e3), "velocity": ("mm/s", 1e3), "force": ("N", 1.0)}


def _never_worse(result: SweepResult, sel: dict[str, Any]) -> Goal | None:
    """Never above NEVER_WORSE × hold on any source × setting × group: the worst finite ratio, and
    the cells where hold was exact on a seed (RMSE 0) and the method was not (a ratio x / 0, which
    fails the goal whatever x is), with the method's largest RMSE on such seeds, per group."""
    rows = result.rows
    worst, where, exact = -math.inf, "", {}
    for rate in result.config.rates:
        for burst in result.config.bursts:
            for g in _GROUPS:
                for src, v in source_means(rows, f"ratio_{g}", rate=rate, burst=burst, **sel).items():
                    if math.isinf(v):
                        off = [float(r[f"rmse_{g}"]) for r in _select(rows, source=src, rate=rate, burst=burst, **sel)
                               if math.isinf(float(r[f"ratio_{g}"]))]
                        n, top = exact.get(g, (0, 0.0))
                        exact[g] = (n + 1, max(top, *off))
                    elif v > worst:
                        worst, where = v, f"{src}, {rate:.0%} loss, burst {burst:g}, {g}"
    if not where and not exact:
        return None
    text = f"{sel['side']} side, {sel['method']}, never above {NEVER_WORSE:g} × hold on any source × setting × group "
    text += f"(worst: {where}" if where else "(no finite ratio"
    if exact:
        cells = sum(n for n, _ in exact.values())
        off = ", ".join(f"{g} {top * _UNITS[g][1]:.3g} {_UNITS[g][0]}" for g, (_, top) in exact.items())
        text += (f"; and {cells} cell{'s' * (cells != 1)} where hold was exact on a seed and the method was not, "
                 f"its RMSE there at most: {off}")
    return Goal(text + ")", worst, worst <= NEVER_WORSE and not exact)


def _human_goals(result: SweepResult, m: str, transport: str) -> list[Goal]:
    rows, out = result.rows, []
    sel = dict(method=m, side="human", transport=transport, rate=GOAL_RATE)
    for ds in TAPPING:
        v = source_means(rows, "ratio_force", burst=20.0, **sel).get(ds)
        if v is not None:
            out.append(Goal(f"human side, {m}, {ds}, burst 20, force RMSE / hold <= 0.2", v, v <= 0.2))
    for burst in GOAL_BURSTS:
        for ds in CONTACT:
            v = source_means(rows, "jnd_force", burst=burst, **sel).get(ds)
            h = source_means(rows, "jnd_hold_force", burst=burst, **sel).get(ds)
            if v is not None and h is not None:
                out.append(Goal(f"human side, {m}, {ds}, burst {burst:g}, force JND fraction above hold's ({h:.3f})",
                                v, v > h))
    return out


def goals(result: SweepResult, transport: str | None = None) -> list[tuple[str, str | None, list[Goal]]]:
    """Issue 11's goals for the best method per side: (side, method or None if only hold ran, goals)."""
    transport = transport or result.config.transports[0]
    out = []
    for side in SIDES:
        m = best_method(result, side, transport)
        found = [] if m is None else _side_goals(result, side, m, transport) + (
            _human_goals(result, m, transport) if side == "human" else [])
        out.append((side, m, found))
    return out


def goal_lines(result: SweepResult, transport: str | None = None) -> list[str]:
    """:func:`goals` as PASS / FAIL lines with the numbers."""
    transport = transport or result.config.transports[0]
    lines = []
    for side, m, found in goals(result, transport):
        if m is None:
            lines.append(f"{side} side: only {BASELINE} ran; no goal to check")
            continue
        lines.append(f"{side} side (receives the {OTHER_SIDE[side]}'s rows): best method {m} (transport {transport})")
        lines += ["  " + g.line() for g in found]
    return lines


def _fmt(v: float) -> str:
    if v is None or (isinstance(v, float) and math.isnan(v)):
        return "–"
    return "∞" if math.isinf(v) else f"{v:.2f}"


Grid = tuple[list[str], list[list[str]]]  # (header, body rows) of a table


def md(grid: Grid) -> list[str]:
    """A grid as Markdown table lines."""
    header, body = grid
    return ["| " + " | ".join(header) + " |", "|" + "---|" * len(header), *("| " + " | ".join(r) + " |" for r in body)]


def _settings(result: SweepResult) -> list[tuple[float, float]]:
    return [(r, b) for r in result.config.rates for b in result.config.bursts]


def _group_cells(rows: list[dict[str, Any]], prefix: str, result: SweepResult, **sel: Any) -> list[str]:
    return [" / ".join(_fmt(mean_over_sources(rows, f"{prefix}_{g}", rate=r, burst=b, **sel)[0]) for g in _GROUPS)
            for r, b in _settings(result)]


def ratio_table(result: SweepResult, side: str, transport: str) -> Grid:
    """Rows: methods; columns: loss / burst; cells: RMSE concealed / hold's, p / v / f, mean over sources."""
    header = ["method", *(f"{r:.0%} / {b:g}" for r, b in _settings(result))]
    return header, [[m, *_group_cells(result.rows, "ratio", result, method=m, side=side, transport=transport)]
                    for m in result.config.methods]


def jnd_table(result: SweepResult, side: str, transport: str) -> Grid:
    """As :func:`ratio_table`, the fraction of concealed rows within the JND."""
    header = ["method", *(f"{r:.0%} / {b:g}" for r, b in _settings(result))]
    return header, [[m, *_group_cells(result.rows, "jnd", result, method=m, side=side, transport=transport)]
                    for m in result.config.methods]


def headline_table(result: SweepResult, transport: str, rate: float = GOAL_RATE) -> Grid:
    """Rows: side × method; at ``rate``, per mean burst: ratio to hold p / v / f; then the force JND
    fraction and (closed loop) the felt force over hold's at the longest burst."""
    bursts = result.config.bursts
    long = max(bursts)
    header = ["side", "method", *(f"burst {b:g}: p / v / f" for b in bursts), f"force JND, burst {long:g} (hold)",
              f"felt force / hold, burst {long:g}"]
    body = []
    for side in SIDES:
        for m in result.config.methods:
            sel = dict(method=m, side=side, transport=transport, rate=rate)
            cells = [" / ".join(_fmt(mean_over_sources(result.rows, f"ratio_{g}", burst=b, **sel)[0]) for g in _GROUPS)
                     for b in bursts]
            jnd = mean_over_sources(result.rows, "jnd_force", burst=long, **sel)[0]
            hold = mean_over_sources(result.rows, "jnd_hold_force", burst=long, **sel)[0]
            felt = mean_over_sources(result.loops, "felt_force_ratio", method=m, transport=transport, rate=rate,
                                     burst=long)[0]
            body.append([side, m, *cells, f"{_fmt(jnd)} ({_fmt(hold)})", _fmt(felt)])
    return header, body


_LOOP_COLUMNS = ("felt_force_rmse_n", "felt_force_ratio", "tracking_rmse_m", "reference_tracking_rmse_m",
                 "generated_human_j", "generated_robot_j", "reference_generated_human_j", "reference_generated_robot_j")


def loop_table(result: SweepResult, transport: str) -> Grid:
    """Closed loop, per (loss, burst, method): felt force, tracking, energy generated per port, active runs."""
    header = ["method", "loss / burst", "felt force RMSE (N)", "/ hold", "tracking RMSE (mm)", "loss-free (mm)",
              "generated, human port (mJ)", "robot port (mJ)", "loss-free human / robot (mJ)", "active runs"]
    body = []
    for r, b in _settings(result):
        for m in result.config.methods:
            sel = dict(method=m, rate=r, burst=b, transport=transport)
            loops = _select(result.loops, **sel)
            if not loops:
                continue
            v = {c: mean_over_sources(result.loops, c, **sel)[0] for c in _LOOP_COLUMNS}
            body.append([m, f"{r:.0%} / {b:g}", f"{v['felt_force_rmse_n']:.3f}", _fmt(v["felt_force_ratio"]),
                         f"{1e3 * v['tracking_rmse_m']:.2f}", f"{1e3 * v['reference_tracking_rmse_m']:.2f}",
                         f"{1e3 * v['generated_human_j']:.1f}", f"{1e3 * v['generated_robot_j']:.1f}",
                         f"{1e3 * v['reference_generated_human_j']:.1f} / {1e3 * v['reference_generated_robot_j']:.1f}",
                         f"{sum(bool(x['active']) for x in loops)} of {len(loops)}"])
    return header, body


def dataset_table(result: SweepResult, side: str, transport: str, rate: float, burst: float) -> Grid:
    """Rows: sources; columns: methods; cells: ratio to hold p / v / f at one setting (mean over seeds)."""
    body = []
    for src in dict.fromkeys(r["source"] for r in result.rows):
        cells = []
        for m in result.config.methods:
            vals = [source_means(result.rows, f"ratio_{g}", method=m, side=side, rate=rate, burst=burst,
                                 transport=transport).get(src, math.nan) for g in _GROUPS]
            cells.append(" / ".join(_fmt(v) for v in vals))
        body.append([src, *cells])
    return ["source", *result.config.methods], body


def _trial_ratios(result: SweepResult, group: str, **where: Any) -> dict[tuple[str, str], float]:
    """(source, trial) → the RMSE of the concealed rows of ``group`` pooled over the seeds, over
    hold's pooled the same way (:func:`ratio_to_hold`), on the trial rows matching ``where``.

    Pooled, not a mean of per-seed ratios: a trial of a few seconds holds only a few loss runs
    per seed, and a seed whose runs fall where the signal stands still has a hold error near 0,
    whose ratio says nothing (the same rows are concealed for every method of a cell)."""
    return {k: (ratio_to_hold(m, h) if not math.isnan(m) else math.nan)
            for k, (m, h) in _trial_rmse(result, group, **where).items()}


def _trial_rmse(result: SweepResult, group: str, **where: Any) -> dict[tuple[str, str], tuple[float, float]]:
    """(source, trial) → (the method's, hold's) RMSE of the concealed rows of ``group``, each
    pooled over the seeds (NaN where no row was concealed)."""
    sums: dict[tuple[str, str], list[float]] = {}
    hold = {(r["source"], r["trial"], r["seed"]): r for r in _select(result.trials, **{**where, "method": BASELINE})}
    for r in _select(result.trials, **where):
        h = hold.get((r["source"], r["trial"], r["seed"]))
        n = r.get("rows_concealed") or 0
        v, hv = r.get(f"rmse_{group}"), (h or {}).get(f"rmse_{group}")
        acc = sums.setdefault((r["source"], r["trial"]), [0.0, 0.0, 0])
        if h is None or not n or v is None or hv is None or math.isnan(float(v)) or math.isnan(float(hv)):
            continue
        acc[0] += float(v) ** 2 * n
        acc[1] += float(hv) ** 2 * n
        acc[2] += n
    return {k: ((math.sqrt(a / c), math.sqrt(b / c)) if c else (math.nan, math.nan)) for k, (a, b, c) in sums.items()}


def trial_table(result: SweepResult, side: str, transport: str, method: str, rate: float) -> Grid:
    """Rows: the trials of a recording; columns: mean bursts; cells: ``method``'s RMSE of the
    concealed rows / hold's on that trial, p / v / f, both pooled over the seeds."""
    bursts = result.config.bursts
    cells = {(b, g): _trial_ratios(result, g, method=method, side=side, rate=rate, burst=b,
                                   transport=transport) for b in bursts for g in _GROUPS}
    keys = list(dict.fromkeys(k for d in cells.values() for k in d))
    multi = len({src for src, _ in keys}) > 1
    body = [[(f"{src}: {trial}" if multi else trial),
             *(" / ".join(_fmt(cells[(b, g)].get((src, trial), math.nan)) for g in _GROUPS) for b in bursts)]
            for src, trial in keys]
    return ["trial", *(f"{rate:.0%} / {b:g}" for b in bursts)], body


def trial_lines(result: SweepResult, side: str, transport: str, method: str, rate: float) -> list[str]:
    """Per mean burst and group: on how many trials ``method`` is below hold, above 1.05 × hold,
    and its worst trial with both RMSEs in the group's unit (the real-recording goal: well below
    hold on most trials, never far above; where hold is nearly exact a large ratio can be a small
    error)."""
    lines = []
    for b in result.config.bursts:
        parts = []
        for g in _GROUPS:
            kw = {"method": method, "side": side, "rate": rate, "burst": b, "transport": transport}
            ratios = {k: v for k, v in _trial_ratios(result, g, **kw).items() if not math.isnan(v)}
            if not ratios:
                continue
            vals = list(ratios.values())
            key = max(ratios, key=ratios.__getitem__)
            m, h = _trial_rmse(result, g, **kw)[key]
            parts.append(f"{g} below hold on {sum(v < 1.0 for v in vals)} of {len(vals)} trials, above "
                         f"{NEVER_WORSE:g} × on {sum(v > NEVER_WORSE for v in vals)} (worst {_fmt(ratios[key])}: "
                         f"{m:.2g} against hold's {h:.2g} {UNITS[g]})")
        if parts:
            lines.append(f"{side} side, {method}, {rate:.0%} loss, burst {b:g}: " + "; ".join(parts))
    return lines


def csv_text(rows: list[dict[str, Any]]) -> str:
    """The rows as CSV (columns: the union of the rows' keys, in first-seen order)."""
    cols = list(dict.fromkeys(k for r in rows for k in r))
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: ("" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()})
    return buf.getvalue()


def _clean(v: Any) -> Any:
    if isinstance(v, float):
        return None if math.isnan(v) else ("inf" if v == math.inf else "-inf" if v == -math.inf else v)
    return v


def to_json(result: SweepResult) -> dict[str, Any]:
    """JSON-able: config, rows, loops, pooled horizon curves (RMSE per group, rows), wall time."""
    horizon = []
    for key in result.horizon_sq:
        side, method, rate, burst, tr = key
        rmse, count = result.horizon_rmse(side, method, rate, burst, tr)
        last = int(np.flatnonzero(count)[-1]) + 1 if count.any() else 0
        horizon.append({"side": side, "method": method, "rate": rate, "burst": burst, "transport": tr,
                        "count": count[:last].tolist(),
                        **{g: [_clean(float(x)) for x in rmse[:last, i]] for i, g in enumerate(_GROUPS)}})
    return {"mode": result.config.mode, "config": result.config.to_json(), "wall_s": result.wall_s, "jobs": result.jobs,
            "rows": [{k: _clean(v) for k, v in r.items()} for r in result.rows],
            "loops": [{k: _clean(v) for k, v in r.items()} for r in result.loops],
            "trials": [{k: _clean(v) for k, v in r.items()} for r in result.trials], "horizon": horizon}


def _unclean(v: Any) -> Any:
    if v is None:
        return math.nan
    return {"inf": math.inf, "-inf": -math.inf}.get(v, v) if isinstance(v, str) else v


def _jnd_from(d: dict[str, Any]) -> JndConfig:
    return JndConfig(position_m=d["position_m"], velocity=DeadbandConfig(d["velocity"]["k"], d["velocity"]["floor_m_s"]),
                     force=DeadbandConfig(d["force"]["k"], d["force"]["floor_n"]), active_margin_j=d["active_margin_j"])


def from_json(d: dict[str, Any]) -> SweepResult:
    """The inverse of :func:`to_json` (the horizon sums rebuilt from the pooled RMSE and counts)."""
    c = dict(d["config"])
    c["jnd"] = _jnd_from(c["jnd"])
    for name in ("sources", "methods", "rates", "bursts", "seeds", "transports"):
        c[name] = tuple(c[name])
    config = SweepConfig(**c)
    keep = {"source", "method", "side", "kernel", "transport", "constant_features"}
    rows = [{k: (v if k in keep else _unclean(v)) for k, v in r.items()} for r in d["rows"]]
    loops = [{k: (v if k in keep or k.endswith(".scheme") else _unclean(v)) for k, v in r.items()} for r in d["loops"]]
    trials = [{k: (v if k in keep or k == "trial" else _unclean(v)) for k, v in r.items()} for r in d.get("trials", [])]
    hsq, hcount = {}, {}
    for h in d["horizon"]:
        key = (h["side"], h["method"], float(h["rate"]), float(h["burst"]), h["transport"])
        count = np.zeros(MAX_K, dtype=np.int64)
        count[:len(h["count"])] = h["count"]
        sq = np.zeros((MAX_K, len(_GROUPS)))
        for i, g in enumerate(_GROUPS):
            vals = np.array([_unclean(v) for v in h[g]], dtype=float)
            sq[:len(vals), i] = np.where(count[:len(vals)] > 0, vals ** 2 * count[:len(vals)], 0.0)
        hsq[key], hcount[key] = sq, count
    return SweepResult(config=config, rows=rows, loops=loops, horizon_sq=hsq, horizon_count=hcount,
                       wall_s=float(d.get("wall_s", math.nan)), jobs=int(d.get("jobs", 1)), trials=trials)


def merge_json(results: list[dict[str, Any]]) -> dict[str, Any]:
    """:func:`lefo.conceal.sweep.merge` on JSON sweeps (e.g. one reproduce cell per dataset)."""
    return to_json(merge([from_json(r) for r in results]))
