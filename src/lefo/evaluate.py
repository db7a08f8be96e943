"""Scoring trained runs on the test part against every baseline (``lefo evaluate``).

For one trace (the runs folders given, plus folders beside them trained on the same trace,
e.g. the mse ablation): per side, method and feature, mean ± std over the runs of the LeFo
accuracy, range accuracy, NRMSE accuracy and RMSE (physical units) on the test part (the
last 20 %, chronological). Baselines (every method of :mod:`lefo.registry` that needs no
checkpoint: hold, extrapolation, kalman, var …) are built with the trained runs' window spec
and fitted on the training part with the validation part given, like the networks; they are
deterministic, so their std is 0. The JSON says which window spec each method used.
Every test row is predicted: the windows reach back into the validation part for history,
as a running system would. At horizon H the predictors roll forward on their own outputs
(``Predictor.predict_series``).
"""

from __future__ import annotations

import json
import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from . import registry
from .errors import ConfigError, DataError, LefoError
from .features import FEATURES, SIDES
from .runs import RunSet, find_siblings, read_runs, trace_fingerprint

__all__ = ["EvaluationResult", "evaluate_runs", "evaluate_predictions", "REPORTED", "HIGHER_IS_BETTER"]

log = logging.getLogger(__name__)

#: Metrics reported, in order (names of lefo.metrics functions).
REPORTED: tuple[str, ...] = ("accuracy", "range_accuracy", "nrmse_accuracy", "rmse")
HIGHER_IS_BETTER: dict[str, bool] = {"accuracy": True, "range_accuracy": True, "nrmse_accuracy": True,
                                     "rmse": False}


@dataclass(frozen=True)
class EvaluationResult:
    """Scores on the test part.

    ``scores[side][method][metric]`` = {"mean": (9,) list, "std": (9,) list, "runs": int}.
    ``methods`` lists the methods in table order (trained ones first, then the baselines).
    """

    dataset: str
    horizon: int
    test_samples: int
    methods: tuple[str, ...]
    scores: dict[str, dict[str, dict[str, dict[str, Any]]]]
    sources: dict[str, Any] = field(default_factory=dict)
    failed: dict[str, dict[str, str]] = field(default_factory=dict)  # side -> {baseline: why it failed}
    specs: dict[str, dict[str, dict[str, Any]]] = field(default_factory=dict)  # side -> method -> its window spec

    def best(self, side: str, metric: str, feature: int) -> list[str]:
        """The methods with the best mean on one row (all of them on a tie), in table order."""
        vals = [self.scores[side][m][metric]["mean"][feature] for m in self.methods]
        top = max(vals) if HIGHER_IS_BETTER[metric] else min(vals)
        return [m for m, v in zip(self.methods, vals) if v == top]

    def to_json(self) -> dict[str, Any]:
        return {"dataset": self.dataset, "horizon": self.horizon, "test_samples": self.test_samples,
                "features": list(FEATURES), "methods": list(self.methods), "metrics": list(REPORTED),
                "higher_is_better": HIGHER_IS_BETTER, "scores": self.scores, "sources": self.sources,
                "failed": self.failed, "specs": self.specs,
                "best": {s: {m: [self.best(s, m, f) for f in range(len(FEATURES))] for m in REPORTED}
                         for s in self.scores}}

    def write_json(self, path: str | os.PathLike) -> Path:
        from .model.checkpoint import _jsonable, atomic_write_bytes

        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        atomic_write_bytes(path, json.dumps(_jsonable(self.to_json()), indent=1, allow_nan=False).encode())
        return path

    def to_markdown(self) -> str:
        from .metrics import LABELS

        lines = [f"# {self.dataset}: test part ({self.test_samples} samples), horizon {self.horizon}", "",
                 "mean ± std over runs; **bold** = best in the row (all on a tie). Accuracies in %, RMSE in m, m/s, N.", ""]
        for side, why in self.failed.items():
            for name, msg in why.items():
                lines += [f"- {name} could not be fitted for the {side} side and is left out: {msg}", ""]
        for side in self.scores:
            for metric in REPORTED:
                pct = metric != "rmse"
                lines.append(f"## {side} side (predicts the {'robot' if side == 'human' else 'human'}): {LABELS[metric]}")
                lines.append("")
                lines.append("| feature | " + " | ".join(self.methods) + " |")
                lines.append("|---|" + "---|" * len(self.methods))
                for f, name in enumerate(FEATURES):
                    best = self.best(side, metric, f)
                    cells = []
                    for m in self.methods:
                        sc = self.scores[side][m][metric]
                        mean, std = sc["mean"][f], sc["std"][f]
                        cell = f"{100 * mean:.2f} ± {100 * std:.2f}" if pct else f"{mean:.3g} ± {std:.2g}"
                        cells.append(f"**{cell}**" if m in best else cell)
                    lines.append(f"| {name} | " + " | ".join(cells) + " |")
                lines.append("")
        return "\n".join(lines)


def _metric_arrays(pred: np.ndarray, true: np.ndarray) -> dict[str, np.ndarray]:
    from . import metrics

    return {m: getattr(metrics, m)(pred, true) for m in REPORTED}


def evaluate_predictions(per_run: Iterable[np.ndarray], true: np.ndarray) -> dict[str, dict[str, Any]]:
    """Mean and std over runs of every reported metric: {metric: {"mean", "std", "runs"}}."""
    values: dict[str, list[np.ndarray]] = {m: [] for m in REPORTED}
    for pred in per_run:
        if not np.isfinite(pred).all():
            raise DataError("a predictor produced non-finite test predictions; cannot score it")
        for m, v in _metric_arrays(pred, true).items():
            values[m].append(v)
    if not values[REPORTED[0]]:
        raise DataError("no predictions to score")
    return {m: {"mean": np.mean(v, axis=0).tolist(), "std": np.std(v, axis=0).tolist(), "runs": len(v)}
            for m, v in values.items()}


def _collect(dirs: str | os.PathLike | Iterable[str | os.PathLike], siblings: bool) -> list[RunSet]:
    if isinstance(dirs, (str, os.PathLike)):
        dirs = [dirs]
    paths = [Path(d).resolve() for d in dirs]
    if not paths:
        raise ConfigError("give at least one runs folder")
    if siblings:
        for p in list(paths):
            paths += [s for s in find_siblings(p) if s not in paths]
    sets = [read_runs(p) for p in paths]
    sha = trace_fingerprint(sets[0].trace)
    for s in sets[1:]:
        if trace_fingerprint(s.trace) != sha:
            raise DataError(f"{s.folder} was trained on another trace than {sets[0].folder}; evaluate them separately")
    return sets


def _pick(trained: dict[str, list], sets: list[RunSet], methods: Iterable[str] | str | None) -> tuple[dict, tuple[str, ...]]:
    """The trained methods and baselines to score: ``methods`` (registry names) or all of them."""
    if methods is None:
        return trained, registry.baseline_names()
    methods = registry.parse_methods(methods)
    kept = {}
    for s in sets:
        if s.manifest["method"] in methods:
            kept.setdefault(s.method, trained[s.method])
    for name in methods:
        if registry.get(name).needs_checkpoint and not any(s.manifest["method"] == name for s in sets):
            raise ConfigError(f"--methods {name}: no runs folder of {name!r} among {[str(s.folder) for s in sets]} "
                              f"(train one with `lefo train --method {name}` beside them)")
    if not kept:
        raise ConfigError(f"--methods {' '.join(methods)} names no trained method; give at least one of "
                          f"{', '.join(registry.checkpoint_names())}")
    return kept, tuple(m for m in methods if not registry.get(m).needs_checkpoint)


def evaluate_runs(dirs: str | os.PathLike | Iterable[str | os.PathLike], horizon: int = 1,
                  siblings: bool = True, methods: Iterable[str] | str | None = None) -> EvaluationResult:
    """Score the runs folder(s) ``dirs`` (one trace) and the baselines on the test part.

    ``methods``: registry names to score (default: every trained method found and every
    baseline). Every baseline is built with the trained runs' window spec.
    """
    if not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ConfigError(f"horizon must be an integer >= 1; got {horizon!r}")
    sets = _collect(dirs, siblings)
    trace = sets[0].trace
    train, val, test = trace.split()
    a, b = trace.split_indices()
    n_test = len(test)
    trained: dict[str, list[tuple[int, Any, Any]]] = {}
    for s in sets:
        trained.setdefault(s.method, []).extend(s.runs)
    trained, baselines = _pick(trained, sets, methods)
    window = max(int(r[1].spec.window) for runs in trained.values() for r in runs)
    start = b - (window + horizon - 1)
    if start < 0:
        raise DataError(f"trace {trace.name!r} is too short to evaluate windows of {window} at horizon {horizon}")
    context = trace.slice(start, len(trace), name=f"{trace.name}[test+history]")
    order = tuple(trained) + baselines
    scores: dict[str, dict[str, dict[str, dict[str, Any]]]] = {}
    specs: dict[str, dict[str, dict[str, Any]]] = {}
    failed: dict[str, dict[str, str]] = {}
    for side in SIDES:
        true = test.side("robot" if side == "human" else "human")
        scores[side], specs[side] = {}, {}
        for method, runs in trained.items():
            players = [h if side == "human" else r for _, h, r in runs]
            preds = [p.predict_series(context, horizon)[-n_test:] for p in players]
            scores[side][method] = evaluate_predictions(preds, true)
            specs[side][method] = _spec_json(players[0].spec)
        spec = next(iter(trained.values()))[0][1 if side == "human" else 2].spec  # the run's window spec
        for name in baselines:
            try:
                pred = registry.fit(name, side, train, val, spec).predict_series(context, horizon)[-n_test:]
            except (LefoError, ValueError) as exc:  # numpy's LinAlgError is a ValueError
                # A baseline that cannot be fitted on this trace is reported as such, not dropped silently.
                failed.setdefault(side, {})[name] = f"{type(exc).__name__}: {exc}"
                log.warning("baseline %s (%s side) failed on %s: %s", name, side, trace.name, exc)
                continue
            scores[side][name] = evaluate_predictions([pred], true)
            specs[side][name] = _spec_json(registry.run_spec(side, spec))
        log.info("evaluated the %s side of %s on %d test samples", side, trace.name, n_test)
    sources = {s.method: {"folder": str(s.folder), "seeds": [r[0] for r in s.runs], "source": s.manifest["source"]}
               for s in sets if s.method in trained}
    order = tuple(m for m in order if all(m in scores[side] for side in SIDES))
    return EvaluationResult(trace.name, int(horizon), n_test, order, scores, sources, failed, specs)


def _spec_json(spec: Any) -> dict[str, Any]:
    return {"window": int(spec.window), "leader_sees_next": bool(spec.leader_sees_next)}
