"""The report's tables, built from the assembled results; rendered to HTML and Markdown by the report.

A :class:`Table` is plain text cells plus which cells are bold (the best per row, where a
row compares methods). Accuracies are shown in percent, times in µs (ours) and ms (paper).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .. import registry
from ..features import FEATURES
from ..metrics import TABLE
from .figures import title
from .published import FIG2_RANGE_PERCENT, LATER_WORK, TABLE1_MS

__all__ = ["Table", "fig2_tables", "table1", "inference_detail", "comparison_table",
           "bound_table", "sweep_table", "conceal_table", "conceal_dataset_table", "published_table",
           "later_work_table", "ordered_methods"]



@dataclass
class Table:
    """A titled table of text cells; ``bold`` holds (row, column) indices of marked cells."""

    title: str
    header: list[str]
    rows: list[list[str]]
    bold: set[tuple[int, int]] = field(default_factory=set)
    note: str = ""


def _pct(v: float | None, std: float | None = None, digits: int = 2) -> str:
    if v is None or not np.isfinite(v):
        return "–"
    s = f"{100 * v:.{digits}f}"
    if std is not None and np.isfinite(std):
        s += f" ± {100 * std:.{digits}f}"
    return s


def best_of(vals, higher: bool = True) -> list[int]:
    """Indices of the best finite values (all of them when tied); none when every value ties."""
    a = np.asarray([np.nan if v is None else v for v in vals], dtype=float)
    ok = np.isfinite(a)
    if not ok.any():
        return []
    best = np.nanmax(a) if higher else np.nanmin(a)
    tied = np.flatnonzero(ok & (np.abs(a - best) <= 1e-12 * max(1.0, abs(best))))
    return [] if tied.size == ok.sum() and ok.sum() > 1 else tied.tolist()


def ordered_methods(names) -> list[str]:
    names = set(names)
    order = registry.names()
    return [m for m in order if m in names] + sorted(names - set(order))


def _index(rows: list[dict[str, Any]], metric: str) -> dict[tuple, dict[str, Any]]:
    return {(r["dataset"], r["side"], r["method"], r["feature"]): r for r in rows if r["metric"] == metric}


def fig2_tables(rows: list[dict[str, Any]], datasets: list[str]) -> list[Table]:
    """Fig. 2 as numbers: LeFo accuracy mean ± std (%) per dataset and feature, one table per side."""
    idx = _index(rows, "accuracy")
    out = []
    for side, what in (("human", "robot's"), ("robot", "human's")):
        body = []
        for ds in datasets:
            cells = [idx.get((ds, side, "lefo", f)) for f in FEATURES]
            means = [c["mean"] for c in cells if c and c["mean"] is not None]
            body.append([title(ds)] + [_pct(c["mean"], c["std"], 1) if c else "–" for c in cells]
                        + [_pct(float(np.mean(means)), None, 1) if means else "–"])
        lo, hi = FIG2_RANGE_PERCENT[side]
        out.append(Table(f"{side} side: accuracy of its prediction of the {what} next sample (%)",
                         ["dataset", *FEATURES, "mean"], body,
                         note=f"mean ± std over runs, chronological test part. Paper (recorded data): {lo}–{hi} %."))
    return out


def table1(inference: list[dict[str, Any]], datasets: list[str]) -> Table:
    """Table 1: the paper's ms per feature beside our µs per prediction (all nine features at once)."""
    idx = {(r["dataset"], r["side"], r.get("path", "lean")): r for r in inference}
    body = []
    for ds in datasets:
        paper = TABLE1_MS.get(ds)
        body.append([title(ds), "paper, ms (RTX A6000)"] + ([f"{v:.1f}" for v in paper] if paper else ["–"] * 9))
        for side in ("human", "robot"):
            r = idx.get((ds, side, "lean"))
            cell = f"{r['median_us']:.1f}" if r else "–"
            body.append(["", f"ours, {side} side, µs"] + [cell] * len(FEATURES))
    note = ("Paper: ms per prediction of one feature on an RTX A6000 GPU. Ours: µs per prediction, median, "
            "batch 1, one CPU thread: one full row of the streaming predictor (window, normalisation, the lean "
            "compiled forward pass; lefo bench's 'stream tick'). Our networks predict all nine features in one "
            "pass, so the same figure stands in every feature column (per feature it is at most that).")
    return Table("Table 1: inference time per dataset and feature", ["dataset", "source", *FEATURES], body, note=note)


def inference_detail(inference: list[dict[str, Any]], datasets: list[str]) -> Table:
    idx = {(r["dataset"], r["side"], r.get("path", "lean")): r for r in inference}
    body, bold = [], set()
    paths = sorted({r.get("path", "lean") for r in inference})
    for ds in datasets:
        for side in ("human", "robot"):
            row = [title(ds), side]
            vals = []
            for p in paths:
                r = idx.get((ds, side, p))
                row.append(f"{r['median_us']:.1f} / {r['p99_us']:.1f}" if r else "–")
                vals.append(r["median_us"] if r else np.inf)
            bold.update((len(body), 2 + j) for j in best_of([v if np.isfinite(v) else None for v in vals], False))
            body.append(row)
    return Table("inference per prediction: median / p99 (µs), batch 1, one thread",
                 ["dataset", "side", *paths], body, bold)


def comparison_table(rows: list[dict[str, Any]], datasets: list[str], metric: str,
                     feature_group: slice | None = None) -> Table | None:
    """LeFo against every baseline and the MSE ablation, per dataset and side; best per row in bold.

    The value is the mean over features (of ``feature_group`` if given) of the mean over runs.
    """
    idx = _index(rows, metric)
    methods = ordered_methods({r["method"] for r in rows if r["metric"] == metric})
    if not methods:
        return None
    feats = FEATURES[feature_group] if feature_group is not None else FEATURES
    higher = TABLE[metric].higher_is_better
    name = TABLE[metric].label + (" (%)" if TABLE[metric].percent else "")
    body, bold = [], set()
    wins = ties = 0
    for ds in datasets:
        for side in ("human", "robot"):
            vals = []
            for m in methods:
                cells = [idx.get((ds, side, m, f)) for f in feats]
                # not scored (absent, or constant over the test part: None for every method) stays out of the mean
                ok = [c for c in cells if c and c["mean"] is not None]
                if not ok or any(c is None for c in cells):
                    vals.append((None, None))
                    continue
                stds = [c["std"] or 0.0 for c in ok]
                vals.append((float(np.mean([c["mean"] for c in ok])), float(np.mean(stds))))
            best = best_of([v[0] for v in vals], higher)
            bold.update((len(body), 2 + j) for j in best)
            wins += [methods[j] for j in best] == ["lefo"]
            ties += not best
            fmt = (lambda v, s: _pct(v, s)) if higher else (lambda v, s: "–" if v is None else f"{v:.4f} ± {s:.4f}")
            body.append([title(ds), side] + [fmt(v, s) for v, s in vals])
    group = feats[0].split("_")[0]
    units = {"position": "m", "velocity": "m/s", "force": "N"}
    scope = "" if feature_group is None else f" of the {group} features ({units.get(group, '')})"
    note = (f"mean over {'features' if feature_group is None else 'the ' + feats[0].split('_')[0] + ' features'}"
            " that are scored (present and not constant over the test part) of mean ± std over runs; "
            f"best in each row in bold (ties all bold); LeFo alone is best in {wins} of "
            f"{len(body)} rows" + (f"; every method ties in {ties}." if ties else "."))
    return Table(f"{name}{scope}: LeFo against the baselines", ["dataset", "side"] +
                 [registry.title(m) for m in methods], body, bold, note)


def bound_table(verification: dict[str, Any], datasets: list[str]) -> Table | None:
    if not verification:
        return None
    body = []
    for ds in datasets:
        v = verification.get(ds)
        if not v:
            continue
        steps = v.get("steps", [])
        ratio = [abs(s["first_order"]) / max(abs(s["L"]), 1e-30) for s in steps
                 if s.get("first_order") is not None and s.get("L") is not None]
        body.append([title(ds), v.get("side", ""), str(len(steps)), _pct(v.get("fraction_held"), None, 0),
                     f"{np.median([s['L'] for s in steps]):.3g}" if steps else "–",
                     f"{np.median([s['bound'] for s in steps]):.3g}" if steps else "–",
                     f"{np.median(ratio):.2g}" if ratio else "–",
                     v.get("why", "")])
    return Table("Eq. 23 along each trace: where the bound holds", ["dataset", "side", "steps", "bound held (%)",
                 "median L", "median bound", "median |Δθᵀ∇L| / |L|", "where it fails"], body,
                 note="L = L_{n−1}(θ_n) − L_{n−1}(θ_{n−1}) after each online update; bound ½ λ_max ‖Δθ‖² (Eq. 23).")


def sweep_table(points: list[dict[str, Any]]) -> Table | None:
    if not points:
        return None
    body = [[p.get("setting", ""), f"{p['lambda_max']:.4g}", f"{p['dtheta_sq']:.4g}",
             "–" if p.get("L") is None else f"{p['L']:.4g}", "–" if p.get("bound") is None else f"{p['bound']:.4g}",
             "yes" if p.get("held") else "no"] for p in points]
    return Table("Fig. 4 as numbers: one training setting per row", ["setting", "λ_max", "‖Δθ‖²", "L",
                 "½ λ_max ‖Δθ‖²", "L ≤ bound"], body)


def conceal_table(rows: list[dict[str, Any]], metric: str = "accuracy_concealed") -> Table | None:
    """Concealment sweep: per (loss, burst), each method's accuracy on the lost samples (mean over datasets, sides)."""
    rows = [r for r in rows if r.get(metric) is not None]
    if not rows:
        return None
    methods = ordered_methods({r["method"] for r in rows})
    settings = sorted({(r["loss"], r["burst"]) for r in rows})
    body, bold = [], set()
    for loss, burst in settings:
        vals = [np.mean([r[metric] for r in rows if (r["loss"], r["burst"], r["method"]) == (loss, burst, m)] or [np.nan])
                for m in methods]
        bold.update((len(body), 2 + j) for j in best_of(vals))
        body.append([f"{100 * loss:g} %", f"{burst:g}"] + [_pct(v) for v in vals])
    return Table("loss concealment: LeFo accuracy on the lost samples (%), mean over datasets and sides",
                 ["loss", "mean burst", *[registry.title(m) for m in methods]], body, bold,
                 note="each side's received stream on the chronological test part through a lossy channel (Bernoulli "
                      "loss at mean burst 1, Gilbert–Elliott above, same seeded losses for every method); every "
                      "method conceals through the same streaming interface; best per row in bold.")


def conceal_dataset_table(rows: list[dict[str, Any]], datasets: list[str], loss: float, burst: float,
                          metric: str = "accuracy_concealed") -> Table | None:
    sel = [r for r in rows if r["loss"] == loss and r["burst"] == burst and r.get(metric) is not None]
    if not sel:
        return None
    methods = ordered_methods({r["method"] for r in sel})
    idx = {(r["dataset"], r["side"], r["method"]): r[metric] for r in sel}
    body, bold = [], set()
    for ds in datasets:
        for side in ("human", "robot"):
            vals = [idx.get((ds, side, m), np.nan) for m in methods]
            if not np.isfinite(vals).any():
                continue
            bold.update((len(body), 2 + j) for j in best_of(vals))
            body.append([title(ds), side] + [_pct(v) for v in vals])
    return Table(f"loss concealment per dataset at {100 * loss:g} % loss, mean burst {burst:g}: accuracy on the "
                 "lost samples (%)", ["dataset", "side", *[registry.title(m) for m in methods]], body, bold)


def published_table(rows: list[dict[str, Any]], inference: list[dict[str, Any]],
                    constant: list | None = None, simulated: bool = True) -> Table:
    """The paper's published figures beside ours (different data: recorded vs simulated).

    ``constant``: ``(dataset, side, feature)`` whose test signal is constant; our range is
    given with and without them (their accuracy is an exact-match fraction).
    """
    skip = {tuple(c) for c in constant or []}
    body = []
    for side in ("human", "robot"):
        sel = [r for r in rows if r["metric"] == "accuracy" and r["method"] == "lefo"
               and r["side"] == side and r["mean"] is not None]
        vals = [r["mean"] for r in sel]
        kept = [r["mean"] for r in sel if (r["dataset"], side, r["feature"]) not in skip]
        lo, hi = FIG2_RANGE_PERCENT[side]
        ours = f"{100 * min(vals):.2f}–{100 * max(vals):.2f} %" if vals else "–"
        if kept and len(kept) < len(vals):
            ours += f" ({100 * min(kept):.2f}–{100 * max(kept):.2f} % without constant features)"
        body.append([f"LeFo accuracy, {side} side (Fig. 2, all datasets and features)", f"{lo}–{hi} %", ours])
    allms = [v for row in TABLE1_MS.values() for v in row]
    lean = [r["median_us"] for r in inference if r.get("path", "lean") == "lean"]
    body.append(["inference time per prediction (Table 1)",
                 f"{min(allms)}–{max(allms)} ms per feature (GPU; the text says 6.5–22.1, Table 1's smallest "
                 f"entry is {min(allms)})",
                 f"{min(lean):.1f}–{max(lean):.1f} µs for all 9 features (CPU, 1 thread)" if lean else "–"])
    if simulated:
        note = ("Measured on different data: the paper on the authors' recorded Falcon/Chai3D traces, ours on "
                "lefo's physics simulation of the same scenarios. Not a like-for-like comparison.")
    else:
        note = ("Ours on the traces given with --data; the paper's on the authors' recordings, on a GPU, with its "
                "own (unpublished) split and training.")
    return Table("the paper's published numbers beside ours", ["quantity", "paper (recorded traces)",
                 "ours (simulated traces)" if simulated else "ours (--data traces)"], body, note=note)


def later_work_table() -> Table:
    body = [[w["method"], w["accuracy"], w["accuracy_100"], w["latency"]] for w in LATER_WORK]
    return Table("published figures of LeFo and later work (recorded data, their metrics)",
                 ["method", "1-sample accuracy", "100-sample accuracy", "latency per prediction"], body)
