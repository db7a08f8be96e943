"""Scoring trained runs on the test part against every baseline (``lefo evaluate``).

For one trace (the runs folders given, plus folders beside them trained on the same trace,
e.g. the mse ablation): per side, method and feature, mean ± std over the runs of the LeFo
accuracy, range accuracy, NRMSE accuracy and RMSE (physical units) on the test part (the
last 20 %, chronological). Baselines (hold, extrapolation, kalman, var from
``lefo.predictors.baselines.BASELINES``) are fitted on the training part with the
validation part given, like the networks; they are deterministic, so their std is 0.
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
    absent: dict[str, list[str]] = field(default_factory=dict)  # side -> target features the recording lacks
    constant: dict[str, list[str]] = field(default_factory=dict)  # side -> target features constant when scored
    groups: dict[str, Any] = field(default_factory=dict)  # side -> method -> "trial"|"condition" -> name -> scores

    def best(self, side: str, metric: str, feature: int) -> list[str]:
        """The methods with the best mean on one row (all of them on a tie), in table order; none if not scored."""
        vals = [self.scores[side][m][metric]["mean"][feature] for m in self.methods]
        if any(v is None for v in vals):
            return []
        top = max(vals) if HIGHER_IS_BETTER[metric] else min(vals)
        return [m for m, v in zip(self.methods, vals) if v == top]

    def to_json(self) -> dict[str, Any]:
        return {"dataset": self.dataset, "horizon": self.horizon, "test_samples": self.test_samples,
                "features": list(FEATURES), "methods": list(self.methods), "metrics": list(REPORTED),
                "higher_is_better": HIGHER_IS_BETTER, "scores": self.scores, "sources": self.sources,
                "failed": self.failed, "absent": self.absent, "constant": self.constant, "groups": self.groups,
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
            left = [f"{f} (absent)" for f in self.absent.get(side, [])] + \
                [f"{f} (constant over the scored rows)" for f in self.constant.get(side, [])]
            if left:
                lines += [f"- {side} side: not scored and in no mean: {', '.join(left)}", ""]
        for side in self.scores:
            for metric in REPORTED:
                pct = metric != "rmse"
                lines.append(f"## {side} side (predicts the {'robot' if side == 'human' else 'human'}): {LABELS[metric]}")
                lines.append("")
                lines.append("| feature | " + " | ".join(self.methods) + " |")
                lines.append("|---|" + "---|" * len(self.methods))
                for f, name in enumerate(FEATURES):
                    if name in self.absent.get(side, []):
                        continue
                    best = self.best(side, metric, f)
                    cells = []
                    for m in self.methods:
                        sc = self.scores[side][m][metric]
                        cell = _cell(sc["mean"][f], sc["std"][f], pct)
                        cells.append(f"**{cell}**" if m in best else cell)
                    lines.append(f"| {name} | " + " | ".join(cells) + " |")
                lines.append("")
        return "\n".join(lines + self._group_markdown())

    def _group_markdown(self) -> list[str]:
        """RMSE per condition and per trial (datasets joined from trials)."""
        lines: list[str] = []
        for side, by_method in self.groups.items():
            for kind in ("condition", "trial"):
                names = sorted({n for g in by_method.values() for n in g.get(kind, {})})
                if not names:
                    continue
                lines += [f"## {side} side: RMSE per {kind} (m, m/s, N; mean over runs)", "",
                          f"| {kind} | feature | " + " | ".join(self.methods) + " |",
                          "|---|---|" + "---|" * len(self.methods)]
                for n in names:
                    for f, feat in enumerate(FEATURES):
                        vals = [by_method.get(m, {}).get(kind, {}).get(n, {}).get("rmse", {}).get("mean", [None] * 9)[f]
                                for m in self.methods]
                        if all(v is None for v in vals):
                            continue
                        ok = [v for v in vals if v is not None]
                        cells = [("–" if v is None else f"**{v:.3g}**" if v == min(ok) else f"{v:.3g}") for v in vals]
                        lines.append(f"| {n} | {feat} | " + " | ".join(cells) + " |")
                lines.append("")
        return lines


def _cell(mean: float | None, std: float | None, pct: bool) -> str:
    if mean is None:
        return "constant (not scored)"
    return f"{100 * mean:.2f} ± {100 * std:.2f}" if pct else f"{mean:.3g} ± {std:.2g}"


def _over_runs(per_run: list[dict[str, list]]) -> dict[str, dict[str, Any]]:
    """Mean and std over runs of per-feature lists; ``None`` (not scored) stays ``None``."""
    out = {}
    for metric in per_run[0]:
        cols = list(zip(*(r[metric] for r in per_run)))
        out[metric] = {"mean": [None if None in c else float(np.mean(c)) for c in cols],
                       "std": [None if None in c else float(np.std(c)) for c in cols], "runs": len(per_run)}
    return out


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


def _score_runs(preds: list[np.ndarray], trace, target: str, b: int, lookback: int) -> tuple[dict, dict, Any]:
    """(scores over runs, groups over runs, the first run's PartScores) of test predictions (rows b:)."""
    from .scored import score_part

    names = {m: m for m in REPORTED}
    for pred in preds:
        if not np.isfinite(pred).all():
            raise DataError("a predictor produced non-finite test predictions; cannot score it")
    parts = [score_part(p, trace, target, b, lookback, names) for p in preds]
    groups = {kind: {n: _over_runs([p.groups[kind][n] for p in parts]) for n in by_name}
              for kind, by_name in parts[0].groups.items()}
    return _over_runs([p.metrics for p in parts]), groups, parts[0]


def _with_absent(trace, mapping: str | os.PathLike | None):
    """The trace, with the features a mapping file declares absent marked absent too."""
    if mapping is None:
        return trace
    from .io.mapping import read_mapping
    from .trace import Trace

    m = read_mapping(mapping)
    present = {side: [f for f, p in zip(FEATURES, trace.present_mask(side)) if p and f not in m.sides[side].absent]
               for side in SIDES}
    return Trace(time=trace.time, human=trace.human, robot=trace.robot, name=trace.name,
                 sample_rate_hz=trace.sample_rate_hz, seed=trace.seed, params={**trace.params, "present": present})


def evaluate_runs(dirs: str | os.PathLike | Iterable[str | os.PathLike], horizon: int = 1,
                  siblings: bool = True, mapping: str | os.PathLike | None = None) -> EvaluationResult:
    """Score the runs folder(s) ``dirs`` (one trace) and every baseline on the test part.

    Scored rows and features follow :mod:`lefo.scored` (absent and constant features are listed,
    never scored); ``mapping``: a mapping file whose absent features are left out as well.
    Datasets joined from trials are also scored per trial and per condition.
    """
    from .predictors.baselines import BASELINES
    from .windows import WindowSpec

    if not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ConfigError(f"horizon must be an integer >= 1; got {horizon!r}")
    sets = _collect(dirs, siblings)
    trace = _with_absent(sets[0].trace, mapping)
    train, val, test = trace.split()
    a, b = trace.split_indices()
    n_test = len(test)
    trained: dict[str, list[tuple[int, Any, Any]]] = {}
    for s in sets:
        trained.setdefault(s.method, []).extend(s.runs)
    window = max(int(r[1].spec.window) for runs in trained.values() for r in runs)
    start = b - (window + horizon - 1)
    if start < 0:
        raise DataError(f"trace {trace.name!r} is too short to evaluate windows of {window} at horizon {horizon}")
    context = trace.slice(start, len(trace), name=f"{trace.name}[test+history]")
    methods = tuple(trained) + tuple(BASELINES)
    scores: dict[str, dict[str, dict[str, dict[str, Any]]]] = {}
    groups: dict[str, dict[str, Any]] = {}
    failed: dict[str, dict[str, str]] = {}
    absent: dict[str, list[str]] = {}
    constant: dict[str, list[str]] = {}
    lookback = window + horizon - 1
    for side in SIDES:
        target = "robot" if side == "human" else "human"
        scores[side], groups[side] = {}, {}
        for method, runs in trained.items():
            preds = [(h if side == "human" else r).predict_series(context, horizon)[-n_test:] for _, h, r in runs]
            scores[side][method], groups[side][method], part = _score_runs(preds, trace, target, b, lookback)
            absent[side], constant[side] = part.absent, part.constant
        spec0 = next(iter(trained.values()))[0][1 if side == "human" else 2].spec
        for name, cls in BASELINES.items():
            spec = WindowSpec(side, spec0.window, spec0.leader_sees_next)
            try:
                pred = cls(spec).fit(train, val).predict_series(context, horizon)[-n_test:]
            except (LefoError, ValueError) as exc:  # numpy's LinAlgError is a ValueError
                # A baseline that cannot be fitted on this trace is reported as such, not dropped silently.
                failed.setdefault(side, {})[name] = f"{type(exc).__name__}: {exc}"
                log.warning("baseline %s (%s side) failed on %s: %s", name, side, trace.name, exc)
                continue
            scores[side][name], groups[side][name], _ = _score_runs([pred], trace, target, b, lookback)
        log.info("evaluated the %s side of %s on %d test samples", side, trace.name, n_test)
    sources = {s.method: {"folder": str(s.folder), "seeds": [r[0] for r in s.runs], "source": s.manifest["source"]}
               for s in sets}
    methods = tuple(m for m in methods if all(m in scores[side] for side in SIDES))
    groups = {side: g for side, g in groups.items() if any(v for v in g.values())}
    return EvaluationResult(trace.name, int(horizon), n_test, methods, scores, sources, failed, absent, constant,
                            groups)
