"""The concrete cells of the reproduce grid: data, training, evaluation, baselines, inference time.

Each is ``func(params, inputs, ctx) -> dict`` (see :mod:`lefo.reproduce.execute`) and calls
the parts' public library functions; nothing here re-implements them:

- ``dataset_cell``: :func:`lefo.simulate` or :func:`lefo.read_trace` → ``trace.parquet``;
- ``train_cell``: :func:`lefo.model.train_pair` → ``human/`` and ``robot/`` checkpoints;
- ``evaluate_cell`` / ``baseline_cell``: predictions at horizon H over the chronological
  test part, scored by :func:`lefo.evaluate.score_test_part` (what ``lefo evaluate`` runs:
  the metrics of :data:`lefo.metrics.REPORTED`, per feature);
- ``inference_cell``: per-prediction time, batch 1, one thread, through the lean streaming
  path and through PyTorch eager (:mod:`lefo.realtime`).
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from .. import registry
from ..evaluate import score_test_part as score_one
from ..features import FEATURES, OTHER_SIDE, SIDES
from ..trace import Trace
from ..windows import WindowSpec

__all__ = ["dataset_cell", "train_cell", "evaluate_cell", "baseline_cell", "inference_cell",
           "load_trace", "score_test_part", "constant_features", "absent_features"]

log = logging.getLogger(__name__)

TRACE_FILE = "trace.parquet"


def load_trace(inputs: dict[str, Any], name: str = "data") -> Trace:
    """The trace a ``dataset`` dependency wrote."""
    from ..io import read_trace

    return read_trace(inputs[name].file(TRACE_FILE))


def dataset_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """Simulate a dataset (``source: sim``) or read a file / archive recording; save it."""
    from ..io import read_trace, write_trace

    source = params["source"]
    if source == "sim":
        from ..sim import simulate

        trace = simulate(params["name"], seed=params["seed"], duration=params.get("duration_s"))
    elif source == "archive":
        trace = read_trace(params["client"])
    elif source == "file":
        trace = read_trace(params["path"])
    elif source == "mapped":  # the trials of one condition, through a mapping file
        from ..io.mapped import read_mapped

        trace = read_mapped(params["path"], params["mapping"], condition=params.get("condition"))
    else:
        raise ValueError(f"unknown dataset source {source!r}")
    trace = Trace(time=trace.time, human=trace.human, robot=trace.robot, name=params["name"],
                  sample_rate_hz=trace.sample_rate_hz, seed=trace.seed, params=trace.params)
    write_trace(trace, ctx.workdir / TRACE_FILE)
    a, b = trace.split_indices()
    return {"name": trace.name, "samples": len(trace), "duration_s": trace.duration,
            "sample_rate_hz": trace.sample_rate_hz, "split": [a, b], "source": source,
            "recording": params.get("recording") or params.get("path")}


def train_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """Train both players (``method`` lefo or mse, one seed) and save their checkpoints."""
    from ..model import TrainConfig, save_checkpoint, train_pair

    trace = load_trace(inputs)
    config = TrainConfig(**params["config"])
    total = config.max_iterations

    def progress(record: dict) -> None:
        ctx.progress(int(record.get("iteration", 0)) + 1, total, "game iteration")

    result = train_pair(trace, config, seed=params["seed"], method=params["method"], progress=progress)
    save_checkpoint(result.human, ctx.workdir / "human")
    save_checkpoint(result.robot, ctx.workdir / "robot")
    hist = result.history
    return {"method": params["method"], "seed": params["seed"],
            "best_iteration": hist.get("best_iteration"), "best_value": hist.get("best_value"),
            "iterations": len(hist.get("L", [])) if isinstance(hist.get("L"), list) else None}


def constant_features(trace: Trace) -> dict[str, list[str]]:
    """Per predicting side, the present target features that are constant over the test part.

    There every accuracy has zero scale (the fraction of exactly matched samples: hold scores
    1, any model off by a rounding error 0), so they are not scored and in no mean
    (:mod:`lefo.scored`); the report names them.
    """
    _, b = trace.split_indices()
    out = {}
    for side in SIDES:
        target = OTHER_SIDE[side]
        true = trace.side(target)[b:]
        out[side] = [FEATURES[j] for j in np.flatnonzero((np.ptp(true, axis=0) == 0) & trace.present_mask(target))]
    return out


def absent_features(trace: Trace) -> dict[str, list[str]]:
    """Per predicting side, the target features the recording does not have (declared absent)."""
    return {side: [f for f, p in zip(FEATURES, trace.present_mask(OTHER_SIDE[side])) if not p] for side in SIDES}


def score_test_part(predictors: dict[str, Any], trace: Trace, horizon: int = 1) -> dict[str, dict[str, list]]:
    """Per side, every reported metric (nine per-feature values) on the chronological test part,
    by :func:`lefo.evaluate.score_test_part` (the scoring of ``lefo evaluate``; NaN / null
    where a feature is not scored: absent, or constant over the test part)."""
    return {side: {k: np.asarray(v, dtype=float).tolist() for k, v in score_one(p, trace, horizon).items()}
            for side, p in predictors.items()}


def evaluate_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """A trained pair's metrics on the test part."""
    from ..model import load_checkpoint

    trace = load_trace(inputs)
    model = inputs["model"]
    predictors = {side: load_checkpoint(model.dir / side) for side in SIDES}
    return {"method": model.result["method"], "seed": model.result["seed"],
            "metrics": score_test_part(predictors, trace, params.get("horizon", 1)),
            "constant_features": constant_features(trace), "absent_features": absent_features(trace)}


def baseline_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """A registered method built with the run's window (``window``, ``leader_sees_next``), fitted
    on the training part (validation part where it uses one), scored on the test part."""
    trace = load_trace(inputs)
    train, val, _ = trace.split()
    spec = WindowSpec("human", int(params.get("window", 10)), bool(params.get("leader_sees_next", True)))
    predictors = {side: registry.fit(params["method"], side, train, val, spec) for side in SIDES}
    return {"method": params["method"], "metrics": score_test_part(predictors, trace, params.get("horizon", 1)),
            "window": spec.window, "constant_features": constant_features(trace),
            "absent_features": absent_features(trace)}


def inference_cell(params: dict[str, Any], inputs: dict[str, Any], ctx) -> dict[str, Any]:
    """Table 1: µs per prediction (all nine features at once), batch 1, one thread.

    Measured by :func:`lefo.realtime.bench.run_bench` on run 0's checkpoints: ``lean`` is its
    "stream tick" (a full concealing row of the streaming predictor), ``torch`` its PyTorch
    eager forward; every path it times is kept in ``paths``.
    """
    from ..realtime.bench import run_bench

    bench = run_bench(str(inputs["model"].dir), repeats=int(params["repeats"]))
    rows = bench.to_json()["rows"]
    out: dict[str, Any] = {}
    paths: dict[str, Any] = {}
    for r in rows:
        entry = {"median_us": r["median_us"], "p99_us": r["p99_us"], "n": bench.repeats}
        paths.setdefault(r["side"], {})[r["path"]] = entry
        if r["path"] == "stream tick":
            out.setdefault(r["side"], {})["lean"] = entry
        elif r["path"] == "torch eager":
            out.setdefault(r["side"], {})["torch"] = entry
    return {"sides": out, "paths": paths, "floors": bench.floors,
            "note": "per prediction of all nine features; batch 1; one thread"}
