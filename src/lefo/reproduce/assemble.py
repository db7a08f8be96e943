"""From the finished cells of a grid run to the report data (the layout in :mod:`lefo.reproduce.report`).

Accuracy rows are aggregated over runs here by :func:`lefo.metrics.summarise` (mean and std
with :data:`lefo.metrics.STD_DDOF`; 0 for a single run, e.g. the deterministic baselines) per
dataset, side, method, feature and metric. Cells that failed or were skipped simply leave their rows out; the summary counts them.
"""

from __future__ import annotations

import os
import platform
import time
from typing import Any

import numpy as np

from .. import metrics
from ..features import FEATURES
from .plan import Plan
from .runner import GridRun

__all__ = ["assemble", "machine_info", "accuracy_rows"]


def machine_info(jobs: int, backend: str) -> dict[str, Any]:
    """What ran it: CPU, cores, Python, PyTorch, lefo, backend and jobs."""
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for line in fh:
                if line.startswith("model name"):
                    cpu = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    from .. import __version__

    info = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(), "lefo": __version__,
            "backend": backend, "jobs": jobs}
    try:
        import torch

        info["torch"] = torch.__version__
    except ImportError:
        pass
    return info


def accuracy_rows(items: list[tuple[dict[str, Any], dict[str, Any]]]) -> list[dict[str, Any]]:
    """Rows ``{dataset, side, method, feature, metric, mean, std, n}`` from ``(meta, result)`` pairs.

    Each result holds ``metrics[side][metric]`` = nine per-feature values; pairs with equal
    ``(dataset, method)`` are runs of one configuration, summarised by
    :func:`lefo.metrics.summarise` (what ``lefo evaluate`` reports).
    """
    groups: dict[tuple, list[list[float]]] = {}
    for meta, result in items:
        for side, values in result.get("metrics", {}).items():
            for metric, per_feature in values.items():
                groups.setdefault((meta["dataset"], side, meta["method"], metric), []).append(
                    [np.nan if v is None else float(v) for v in per_feature])
    rows = []
    for (ds, side, method, metric), runs in groups.items():
        summary = metrics.summarise(runs)
        for j, feature in enumerate(FEATURES):
            a = np.asarray([r[j] for r in runs], dtype=float)
            n = int(np.isfinite(a).sum())
            rows.append({"dataset": ds, "side": side, "method": method, "feature": feature, "metric": metric,
                         "mean": summary["mean"][j] if n else None, "std": summary["std"][j] if n else None,
                         "n": n})
    return rows


def _done(run: GridRun, pairs):
    for meta, cell in pairs:
        res = run.results.get(cell.key)
        if res is not None:
            yield meta, res


def assemble(plan: Plan, run: GridRun, *, command: str, wall_s: float, machine: dict[str, Any],
             notes: list[str] | None = None) -> dict[str, Any]:
    """The report data of ``plan`` from ``run``'s results."""
    s = plan.settings
    evals = [(m, r.result) for m, r in _done(run, plan.evals)]
    base = [(m, r.result) for m, r in _done(run, plan.baselines)]
    inference = []
    for meta, res in _done(run, plan.inference):
        for side, paths in res.result.get("sides", {}).items():
            for path, t in paths.items():
                inference.append({"dataset": meta["dataset"], "side": side, "path": path, **t})
    verification = {meta["dataset"]: res.result for meta, res in _done(run, plan.bound)}
    sweep = [{**res.result, "setting": meta["setting"]} for meta, res in _done(run, plan.sweep)]
    conceal, stretch = [], {}
    for meta, res in _done(run, plan.conceal):
        for row in res.result.get("rows", []):
            conceal.append({"dataset": meta["dataset"], **row})
        if res.result.get("stretch"):
            stretch = {"dataset": meta["dataset"], **res.result["stretch"]}
    trains = [r for _, r in _done(run, plan.trains)]
    train_s = [r.meta.get("wall_s", 0.0) for r in trains]
    all_notes = list(notes or [])
    constant = sorted({(m["dataset"], side, f) for m, r in evals + base
                       for side, feats in r.get("constant_features", {}).items() for f in feats})
    if constant:
        groups: dict[tuple[str, str], list[str]] = {}
        for d, side, f in constant:
            groups.setdefault((d, side), []).append(f)
        listed = "; ".join(f"{d} ({side} side's target): {', '.join(fs)}" for (d, side), fs in groups.items())
        all_notes.append(f"Features constant over the test part: {listed}. Their scale is zero, so every accuracy "
                         "there would be the fraction of exactly matched samples (lefo.metrics' zero-scale limit): "
                         "holding the last sample 100 %, a prediction off by any rounding error 0 %. They are not "
                         "scored (–) and left out of every mean.")
    absent = sorted({(m["dataset"], side, tuple(feats)) for m, r in evals + base
                     for side, feats in r.get("absent_features", {}).items() if feats})
    if absent:
        listed = "; ".join(f"{d} ({side} side's target): {', '.join(fs)}" for d, side, fs in absent)
        all_notes.append(f"Features the recordings do not have (declared absent in the mapping file): {listed}. "
                         "They are kept out of the networks' targets, never scored (–) and left out of every mean.")
    if train_s:
        all_notes.append(f"training: {len(train_s)} pairs, {np.mean(train_s):.1f} s each on average "
                         f"(one thread), {sum(train_s) / 60:.1f} min of compute in all (cached ones included).")
    if run.failed:
        all_notes.append(f"{len(run.failed)} cell(s) failed and {len(run.skipped)} were skipped; see reproduce.log: "
                         + "; ".join(run.cells[k].label for k in list(run.failed)[:5]))
    source = (f"recorded/user traces from {s.data}" if s.data else
              f"simulated by lefo's closed-loop simulator (seed {s.seed}, each scenario's default length)")
    sweep_ds = plan.sweep[0][0]["dataset"] if plan.sweep else ""
    return {
        "summary": {
            "command": command, "wall_s": wall_s, "machine": machine, "data_source": source,
            "datasets": list(s.datasets), "runs": s.runs, "quick": s.quick,
            "cells": {"total": len(run.cells), "computed": len(run.computed), "cached": len(run.cached),
                      "failed": len(run.failed), "skipped": len(run.skipped),
                      "compute_s": float(sum(r.meta.get("wall_s", 0.0) for r in run.results.values()))},
            "created": time.strftime("%Y-%m-%d %H:%M:%S %Z"), "notes": all_notes,
            "constant_features": [list(c) for c in constant],
            "settings": {"train": s.train, "bound": s.bound, "sweep_segment": s.sweep_segment,
                         "conceal_losses": list(s.conceal_losses), "conceal_bursts": list(s.conceal_bursts)},
        },
        "accuracy": accuracy_rows(evals + base),
        "inference": inference,
        "bound": {"dataset": sweep_ds, "verification": verification, "sweep": sweep},
        "conceal": conceal,
        "stretch": stretch,
    }
