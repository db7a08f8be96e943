"""Scoring on the test part (``lefo evaluate``, and the reproduce cells through the same functions).

For one trace (the runs folders given, plus folders beside them trained on the same trace,
e.g. the mse ablation): per side, method and feature, mean ± std over the runs (ddof
:data:`lefo.metrics.STD_DDOF`) of every metric in :data:`lefo.metrics.REPORTED` on the test part
(the last 20 %, chronological). Baselines (every method of :mod:`lefo.registry` that needs no
checkpoint: hold, extrapolation, kalman, var …) are built with the trained runs' window spec
and fitted on the training part with the validation part given, like the networks; they are
deterministic, so their std is 0. The JSON says which window spec each method used.
Every test row is predicted: the windows reach back into the validation part for history,
as a running system would (:func:`test_part_predictions`). At horizon H the predictors roll
forward on their own outputs (``Predictor.predict_series``).

What is scored follows :mod:`lefo.scored`: rows whose history lies in their own trial,
features present in the recording and not constant there (the others are listed, NaN, in no
mean). A dataset read through a mapping is also scored per trial and per condition.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable

import numpy as np

from . import _files, metrics, registry
from ._callable import make_callable
from .errors import ConfigError, DataError, LefoError
from .features import FEATURES, SIDES
from .io.mapping import read_mapping
from .predictors.base import Predictor
from .runs import RunSet, find_siblings, read_runs, trace_fingerprint
from .scored import PartScores, score_part
from .trace import Trace

__all__ = ["EvaluationResult", "evaluate_runs", "evaluate_predictions", "test_part_predictions",
           "score_test_part", "score_test_detail"]

log = logging.getLogger(__name__)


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
    absent: dict[str, list[str]] = field(default_factory=dict)  # side -> target features the recording lacks
    constant: dict[str, list[str]] = field(default_factory=dict)  # side -> target features constant when scored
    groups: dict[str, Any] = field(default_factory=dict)  # side -> method -> "trial"|"condition" -> name -> scores

    def best(self, side: str, metric: str, feature: int) -> list[str]:
        """The methods with the best mean on one row (all of them on a tie), in table order; none if not scored."""
        vals = [self.scores[side][m][metric]["mean"][feature] for m in self.methods]
        if not all(v is not None and np.isfinite(v) for v in vals):
            return []
        top = max(vals) if metrics.TABLE[metric].higher_is_better else min(vals)
        return [m for m, v in zip(self.methods, vals) if v == top]

    def to_json(self) -> dict[str, Any]:
        return {"dataset": self.dataset, "horizon": self.horizon, "test_samples": self.test_samples,
                "features": list(FEATURES), "methods": list(self.methods), "metrics": list(metrics.REPORTED),
                "higher_is_better": {m: metrics.TABLE[m].higher_is_better for m in metrics.REPORTED},
                "std_ddof": metrics.STD_DDOF, "scores": self.scores, "sources": self.sources,
                "failed": self.failed, "specs": self.specs, "absent": self.absent, "constant": self.constant,
                "groups": self.groups,
                "best": {s: {m: [self.best(s, m, f) for f in range(len(FEATURES))] for m in metrics.REPORTED}
                         for s in self.scores}}

    def write_json(self, path: str | os.PathLike) -> Path:
        return _files.write_json(path, self.to_json())

    def to_markdown(self) -> str:
        lines = [f"# {self.dataset}: test part ({self.test_samples} samples), horizon {self.horizon}", "",
                 f"mean ± std over runs (ddof {metrics.STD_DDOF}); **bold** = best in the row (all on a tie). "
                 "Accuracies in %, RMSE in m, m/s, N.", ""]
        for side, why in self.failed.items():
            for name, msg in why.items():
                lines += [f"- {name} could not be fitted for the {side} side and is left out: {msg}", ""]
        for side in self.scores:
            left = [f"{f} (absent)" for f in self.absent.get(side, [])] + \
                [f"{f} (constant over the scored rows)" for f in self.constant.get(side, [])]
            if left:
                lines += [f"- {side} side: not scored and in no mean: {', '.join(left)}", ""]
        for side in self.scores:
            for metric in metrics.REPORTED:
                lines += self._markdown_table(side, metrics.TABLE[metric])
        return "\n".join(lines + self._group_markdown())

    def _group_markdown(self) -> list[str]:
        """RMSE per condition and per trial (a dataset read through a mapping)."""
        lines: list[str] = []
        for side, by_method in self.groups.items():
            for kind in ("condition", "trial"):
                names = sorted({n for g in by_method.values() for n in g.get(kind, {})})
                if not names:
                    continue
                lines += [f"## {side} side: RMSE per {kind} (m, m/s, N; mean over runs; **bold** = best)", "",
                          f"| {kind} | feature | " + " | ".join(self.methods) + " |",
                          "|---|---|" + "---|" * len(self.methods)]
                for n in names:
                    for f, feat in enumerate(FEATURES):
                        vals = [_finite(by_method.get(m, {}).get(kind, {}).get(n, {}).get("rmse", {}).get("mean"), f)
                                for m in self.methods]
                        ok = [v for v in vals if v is not None]
                        if not ok:
                            continue
                        cells = ["–" if v is None else f"**{v:.3g}**" if v == min(ok) else f"{v:.3g}" for v in vals]
                        lines.append(f"| {n} | {feat} | " + " | ".join(cells) + " |")
                lines.append("")
        return lines

    def _markdown_table(self, side: str, metric: metrics.Metric) -> list[str]:
        lines = [f"## {side} side (predicts the {'robot' if side == 'human' else 'human'}): {metric.label}", "",
                 "| feature | " + " | ".join(self.methods) + " |", "|---|" + "---|" * len(self.methods)]
        for f, name in enumerate(FEATURES):
            if name in self.absent.get(side, []):
                continue
            best = self.best(side, metric.name, f)
            cells = []
            for m in self.methods:
                sc = self.scores[side][m][metric.name]
                mean, std = sc["mean"][f], sc["std"][f]
                if mean is None or not np.isfinite(mean):
                    cells.append("constant (not scored)")
                    continue
                cell = f"{100 * mean:.2f} ± {100 * std:.2f}" if metric.percent else f"{mean:.3g} ± {std:.2g}"
                cells.append(f"**{cell}**" if m in best else cell)
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
        return lines + [""]


def test_part_predictions(predictor: Predictor, trace: Trace, horizon: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """(n_test, 9) predictions of ``trace``'s test part and the true rows they predict.

    The predictor runs over the test part plus the rows of history its window and horizon
    need before it (from the validation part), so every test row is predicted.
    """
    if not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ConfigError(f"horizon must be an integer >= 1; got {horizon!r}")
    _, b = trace.split_indices()
    start = b - (predictor.spec.window + horizon - 1)
    if start < 0:
        raise DataError(f"trace {trace.name!r} is too short to evaluate windows of {predictor.spec.window} "
                        f"at horizon {horizon}")
    context = trace.slice(start, len(trace), name=f"{trace.name}[test+history]")
    pred = predictor.predict_series(context, int(horizon))[b - start:]
    return pred, trace.side(predictor.spec.target_side)[b:]


def _finite(values: Any, f: int) -> float | None:
    if values is None or values[f] is None or not np.isfinite(values[f]):
        return None
    return float(values[f])


def score_test_detail(predictor: Predictor, trace: Trace, horizon: int = 1) -> PartScores:
    """One predictor on ``trace``'s test part by :func:`lefo.scored.score_part`: the reported
    metrics per feature (NaN where not scored), the features left out, per trial / condition."""
    pred, _ = test_part_predictions(predictor, trace, horizon)
    if not np.isfinite(pred).all():
        raise DataError(f"{predictor.name} ({predictor.side} side) produced non-finite test predictions; cannot score it")
    _, b = trace.split_indices()
    return score_part(pred, trace, predictor.spec.target_side, b, predictor.spec.window + int(horizon) - 1)


def score_test_part(predictor: Predictor, trace: Trace, horizon: int = 1) -> dict[str, np.ndarray]:
    """Every reported metric (per feature; NaN where not scored, :mod:`lefo.scored`) of one
    predictor on ``trace``'s test part."""
    return score_test_detail(predictor, trace, horizon).metrics


def evaluate_predictions(per_run: Iterable[np.ndarray], true: np.ndarray) -> dict[str, dict[str, Any]]:
    """Mean and std over runs of every reported metric: {metric: {"mean", "std", "runs"}}."""
    values: dict[str, list[np.ndarray]] = {m: [] for m in metrics.REPORTED}
    for pred in per_run:
        if not np.isfinite(pred).all():
            raise DataError("a predictor produced non-finite test predictions; cannot score it")
        for m, v in metrics.score(pred, true).items():
            values[m].append(v)
    if not values[metrics.REPORTED[0]]:
        raise DataError("no predictions to score")
    return {m: metrics.summarise(v) for m, v in values.items()}


def _summarise_runs(per_run: list[dict[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    return {m: metrics.summarise([r[m] for r in per_run]) for m in metrics.REPORTED}


def _summarise_details(parts: list[PartScores]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(scores over runs, per trial / condition scores over runs) of one method's runs."""
    groups = {kind: {n: _summarise_runs([p.groups[kind][n] for p in parts]) for n in by_name}
              for kind, by_name in parts[0].groups.items()}
    return _summarise_runs([p.metrics for p in parts]), groups


def _with_absent(trace: Trace, mapping: str | os.PathLike | None) -> Trace:
    """The trace, with the features a mapping file declares absent marked absent too."""
    if mapping is None:
        return trace
    m = read_mapping(mapping)
    present = {side: [f for f, p in zip(FEATURES, trace.present_mask(side)) if p and f not in m.sides[side].absent]
               for side in SIDES}
    return Trace(time=trace.time, human=trace.human, robot=trace.robot, name=trace.name,
                 sample_rate_hz=trace.sample_rate_hz, seed=trace.seed, params={**trace.params, "present": present})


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
    methods = registry.parse_methods(methods, default=registry.one_step_names())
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
                  siblings: bool = True, methods: Iterable[str] | str | None = None,
                  mapping: str | os.PathLike | None = None) -> EvaluationResult:
    """Score the runs folder(s) ``dirs`` (one trace) and the baselines on the test part.

    ``methods``: registry names to score (default: every trained method found and every
    baseline). Every baseline is built with the trained runs' window spec. ``mapping``: a
    mapping file whose absent features are left out too (besides those the trace records).
    """
    if not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ConfigError(f"horizon must be an integer >= 1; got {horizon!r}")
    sets = _collect(dirs, siblings)
    trace = _with_absent(sets[0].trace, mapping)
    train, val, test = trace.split()
    trained: dict[str, list[tuple[int, Any, Any]]] = {}
    for s in sets:
        trained.setdefault(s.method, []).extend(s.runs)
    trained, baselines = _pick(trained, sets, methods)
    order = tuple(trained) + baselines
    scores: dict[str, dict[str, dict[str, dict[str, Any]]]] = {}
    specs: dict[str, dict[str, dict[str, Any]]] = {}
    failed: dict[str, dict[str, str]] = {}
    groups: dict[str, dict[str, Any]] = {}
    absent: dict[str, list[str]] = {}
    constant: dict[str, list[str]] = {}
    for side in SIDES:
        scores[side], specs[side], groups[side] = {}, {}, {}
        for method, runs in trained.items():
            players = [h if side == "human" else r for _, h, r in runs]
            parts = [score_test_detail(p, trace, horizon) for p in players]
            scores[side][method], groups[side][method] = _summarise_details(parts)
            absent[side], constant[side] = parts[0].absent, parts[0].constant
            specs[side][method] = _spec_json(players[0].spec)
        spec = next(iter(trained.values()))[0][1 if side == "human" else 2].spec  # the run's window spec
        for name in baselines:
            try:
                fitted = registry.fit(name, side, train, val, spec)
                scores[side][name], groups[side][name] = _summarise_details([score_test_detail(fitted, trace, horizon)])
            except (LefoError, ValueError) as exc:  # numpy's LinAlgError is a ValueError
                # A baseline that cannot be fitted on this trace is reported as such, not dropped silently.
                failed.setdefault(side, {})[name] = f"{type(exc).__name__}: {exc}"
                log.warning("baseline %s (%s side) failed on %s: %s", name, side, trace.name, exc)
                continue
            specs[side][name] = _spec_json(fitted.spec)
        log.info("evaluated the %s side of %s on %d test samples", side, trace.name, len(test))
    sources = {s.method: {"folder": str(s.folder), "seeds": [r[0] for r in s.runs], "source": s.manifest["source"]}
               for s in sets if s.method in trained}
    order = tuple(m for m in order if all(m in scores[side] for side in SIDES))
    groups = {side: g for side, g in groups.items() if any(v for v in g.values())}
    return EvaluationResult(trace.name, int(horizon), len(test), order, scores, sources, failed, specs, absent,
                            constant, groups)


def _spec_json(spec: Any) -> dict[str, Any]:
    return {"window": int(spec.window), "leader_sees_next": bool(spec.leader_sees_next)}


make_callable(__name__)  # lefo.evaluate(...) is lefo.api.evaluate (see lefo._callable)
