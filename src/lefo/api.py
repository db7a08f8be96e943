"""The Python API: fit, predict, score and conceal in a notebook (scikit-learn's contract).

    trace = lefo.simulate("holding", duration=6)
    kalman = lefo.make_predictor("kalman", side="human").fit(trace)
    scores = lefo.evaluate(["extrapolation", kalman], trace)     # hold is always beside them
    run = lefo.conceal(trace, ["kalman", "var"], loss=0.1, burst=5)
    run.plot(); run.to_frame()

- :func:`make_predictor` gives an :class:`Estimator` of one registered method for one side:
  ``__init__`` only stores its keyword arguments, :meth:`Estimator.fit` learns from a trace's
  training part (the chronological 70 %, the next 10 % as validation, the split every lefo
  command uses) and returns the estimator, learned state ends in ``_``.
- :func:`evaluate` scores methods one step (or ``horizon`` steps) ahead on the test part, the
  same rows and metrics as ``lefo evaluate``; :func:`conceal` runs both receivers of a lossy
  link with every method, exactly what ``lefo conceal`` runs. Both return frozen results
  (:mod:`lefo.results`) with ``to_frame()``, ``to_json()`` and ``plot()``.
- :func:`load` reads the checkpoints ``lefo train`` saved as fitted estimators.

A method is named by a string (fitted here on the trace's training part for each side), an
:class:`Estimator`, or a side → Estimator mapping (what :func:`load` returns). A fitted
estimator must have been fitted on the same trace's training part (``fit(trace)``, or a runs
folder of that trace), so that no test row was seen in training; pass ``allow_fitted=True``
to score one fitted on other data on a trace it has not seen.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from . import metrics, registry
from . import runs as runs_mod
from .errors import CheckpointError, ConfigError, LefoError
from .evaluate import EvaluationResult, score_test_part
from .features import OTHER_SIDE, SIDES
from .realtime.conceal import ConcealConfig, conceal_trace
from .realtime.methods import envelope, side_folders
from .estimator import Estimator, make_predictor, methods
from .realtime.streaming import StreamingPredictor
from .results import Concealment, Evaluation
from .trace import Trace

__all__ = ["Estimator", "make_predictor", "methods", "evaluate", "conceal", "load", "MODES"]  # the API in one place

log = logging.getLogger(__name__)

#: How :func:`conceal` runs the link: "replay" passes the trace's recorded streams through the
#: seeded channels (the receivers conceal; the trace itself does not react to the losses).
MODES: tuple[str, ...] = ("replay",)


# --- collecting the methods of a comparison ------------------------------------------------------
def _items(spec_methods: Any) -> list[Any]:
    if isinstance(spec_methods, (str, Estimator, Mapping)):
        return [spec_methods]
    return list(spec_methods)


def _spec_of(items: list[Any], window: int | None) -> tuple[int, bool]:
    """(window, leader_sees_next) of the methods given by name: the run's, as ``lefo evaluate`` does.

    ``window`` if given, else the widest estimator's (default 10); leader_sees_next from that
    estimator (default True).
    """
    given = [e for it in items for e in (it.values() if isinstance(it, Mapping) else [it]) if isinstance(e, Estimator)]
    widest = max(given, key=lambda e: e.window) if given else None
    leader = widest.leader_sees_next if widest else True
    return (window if window is not None else widest.window if widest else 10), leader


def _check_fitted(est: Estimator, trace: Trace, allow_fitted: bool) -> Estimator:
    if not est.fitted:
        return est.clone().fit(trace)
    if not allow_fitted and est.split_of_ != runs_mod.trace_fingerprint(trace):
        raise ConfigError(
            f"the {est.name} estimator ({est.side} side) was fitted on other data than {trace.name!r}'s "
            "training part, so the test rows scored here may be rows it learned from. Pass it unfitted "
            "(lefo.make_predictor) to fit it here, or allow_fitted=True if this trace is new to it")
    return est


def _differing(a: Estimator, b: Estimator) -> list[str]:
    pa, pb = a.get_params(), b.get_params()
    return sorted(k for k in set(pa) | set(pb) if pa.get(k) != pb.get(k))


def _fit_by_name(name: str, side: str, spec: tuple[int, bool], trace: Trace, failed: dict[str, dict[str, str]]
                 ) -> list[Estimator]:
    try:
        return [make_predictor(name, side, window=spec[0], leader_sees_next=spec[1]).fit(trace)]
    except (LefoError, ValueError) as exc:  # numpy's LinAlgError is a ValueError
        # reported in the result, never dropped silently
        failed.setdefault(side, {})[name] = f"{type(exc).__name__}: {exc}"
        log.warning("%s (%s side) could not be fitted on %s: %s", name, side, trace.name, exc)
        return []


def _add(out: dict[str, dict[str, list[Estimator]]], est: Estimator, trace: Trace, allow_fitted: bool) -> None:
    same = out[est.side].setdefault(est.name, [])
    diff = [k for k in _differing(same[0], est) if k != "seed"] if same else []
    if diff:  # runs of one method (differing in seed only) are pooled; anything else is not
        raise ConfigError(f"two {est.name} estimators with different {', '.join(diff)} on the {est.side} "
                          "side; compare them in separate calls")
    same.append(_check_fitted(est, trace, allow_fitted))


def _collect(spec_methods: Any, trace: Trace, window: int | None, allow_fitted: bool
             ) -> tuple[dict[str, dict[str, list[Estimator]]], dict[str, dict[str, str]]]:
    """side → method name → fitted estimators (several: runs), hold first, and side → {name: why it failed}.

    A name is fitted here for both sides; an estimator given for one side only gets its twin
    (same parameters) fitted here for the other side, so both sides compare the same methods.
    """
    items = _items(spec_methods)
    spec = _spec_of(items, window)
    out: dict[str, dict[str, list[Estimator]]] = {s: {} for s in SIDES}
    failed: dict[str, dict[str, str]] = {}
    for it in ["hold", *items]:  # hold: the yardstick beside every method
        if isinstance(it, str):
            for side in SIDES:
                if it not in out[side] and it not in failed.get(side, {}):
                    out[side][it] = _fit_by_name(it, side, spec, trace, failed)
        elif isinstance(it, (Estimator, Mapping)):
            for est in [it] if isinstance(it, Estimator) else it.values():
                if not isinstance(est, Estimator):
                    raise ConfigError(f"a side → method mapping must hold lefo.Estimator values; got {type(est).__name__}")
                _add(out, est, trace, allow_fitted)
        else:
            raise ConfigError(f"a method must be a name, a lefo.Estimator or a side → Estimator mapping; "
                              f"got {type(it).__name__}")
    for side in SIDES:
        for name, ests in out[OTHER_SIDE[side]].items():
            if name in out[side] or not ests:
                continue
            if registry.get(name).needs_checkpoint:
                raise ConfigError(f"{name} is given for the {OTHER_SIDE[side]} side only; give both sides "
                                  "(lefo.load(folder) returns both) or its name to train both here")
            out[side][name] = [Estimator(**{**ests[0].get_params(), "side": side}).fit(trace)]
    order = list(out[SIDES[0]])
    return {s: {n: out[s][n] for n in order + list(out[s]) if out[s].get(n)} for s in SIDES}, failed


# --- scoring -----------------------------------------------------------------------------------
def evaluate(predictors: Any, trace: Trace, horizon: int = 1, *, window: int | None = None,
             allow_fitted: bool = False) -> Evaluation:
    """Score methods on ``trace``'s test part (the last 20 %), beside hold, like ``lefo evaluate``.

    Every test row is predicted ``horizon`` rows ahead (windows reach back into the validation
    part, as a running system would); several estimators of one method and side (runs) give
    mean ± std. ``window``: the window of methods given by name (default: the largest window
    of the estimators given, else 10).
    """
    if not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ConfigError(f"horizon must be an integer >= 1; got {horizon!r}")
    fitted, failed = _collect(predictors, trace, window, allow_fitted)
    scores: dict[str, dict[str, Any]] = {}
    specs: dict[str, dict[str, Any]] = {}
    for side in SIDES:  # the scoring lefo evaluate runs: score_test_part, mean ± std over runs
        scores[side] = {name: _over_runs([score_test_part(e.predictor_, trace, horizon) for e in ests])
                        for name, ests in fitted[side].items()}
        specs[side] = {name: {"window": ests[0].window, "leader_sees_next": ests[0].leader_sees_next}
                       for name, ests in fitted[side].items()}
    names = tuple(n for n in dict.fromkeys(n for s in SIDES for n in fitted[s]) if all(n in scores[s] for s in SIDES))
    n_test = len(trace) - trace.split_indices()[1]
    return Evaluation(EvaluationResult(trace.name, int(horizon), n_test, names, scores, {}, failed, specs))


def _over_runs(per_run: list[dict[str, np.ndarray]]) -> dict[str, dict[str, Any]]:
    return {m: metrics.summarise([r[m] for r in per_run]) for m in metrics.REPORTED}


def conceal(trace: Trace, methods: Any = ("extrapolation", "kalman"), *, loss: float = 0.1, burst: float = 1.0,
            mode: str = "replay", delay_ms: float = 0.0, jitter_ms: float = 0.0, playout_ms: float | None = None,
            deadband: float | None = None, seed: int = 0, guard: float | None = 0.5, window: int | None = None,
            allow_fitted: bool = False) -> Concealment:
    """Conceal both receivers of a lossy link on ``trace``'s test part with every method (and hold).

    Exactly what ``lefo conceal`` runs: ``loss`` is the long-run fraction of packets lost,
    ``burst`` the mean loss-run length (1: Bernoulli, > 1: Gilbert–Elliott), one seeded channel
    per direction shared by all methods; ``guard`` clips every method's concealment to the
    training range widened by that fraction of its width (None: unguarded).
    """
    if mode not in MODES:
        raise ConfigError(f"mode must be one of {MODES}; got {mode!r}")
    config = ConcealConfig(loss_rate=loss, burst_mean=burst, delay_ms=delay_ms, jitter_ms=jitter_ms,
                           playout_ms=playout_ms, deadband_k=deadband, seed=seed)
    fitted, failed = _collect(methods, trace, window, allow_fitted)
    train = trace.split()[0]
    receivers: dict[str, dict[str, StreamingPredictor]] = {}
    for side, per in fitted.items():
        bounds = None if guard is None else envelope(train, side, guard)
        receivers[side] = {}
        for name, ests in per.items():
            if len(ests) > 1:
                log.info("%s (%s side): %d estimators given; concealing with the first", name, side, len(ests))
            receivers[side][name] = ests[0].streaming(max_lag=config.max_lag, bounds=bounds)
    result = conceal_trace(trace.split()[2], receivers, config, keep_signals=True)
    return Concealment(result, mode=mode, guard=guard, failed=failed)


# --- checkpoints -------------------------------------------------------------------------------
def load(folder: str | os.PathLike, run: int = 0) -> dict[str, Estimator]:
    """side → fitted Estimator from what ``lefo train`` saved.

    ``folder``: a runs folder (``manifest.json``; ``run`` picks run-XX), a run's folder with
    ``human/`` and ``robot/``, or one side's checkpoint folder (then one side is returned).
    """
    # PyTorch loads with the checkpoints (see _train_config)
    from .model.checkpoint import META, load_checkpoint
    from .model.predictor import LefoPredictor

    root = Path(folder)
    split_of = None
    if (root / runs_mod.MANIFEST).is_file():
        runset = runs_mod.read_runs(root)
        if not 0 <= run < len(runset.runs):
            raise ConfigError(f"run must be 0 … {len(runset.runs) - 1} for {root}; got {run}")
        split_of = runset.manifest["trace"]["sha256"]
        predictors = dict(zip(SIDES, runset.runs[run][1:]))
    elif (root / META).is_file():
        p = load_checkpoint(root)
        predictors = {p.side: p}
    else:
        predictors = {side: load_checkpoint(path) for side, path in side_folders(root).items()}
    out = {}
    for side, p in predictors.items():
        if not isinstance(p, LefoPredictor):
            raise CheckpointError(f"{root}: the {side} checkpoint is not a LeFo network")
        est = Estimator(p.method, side, window=p.spec.window, leader_sees_next=p.spec.leader_sees_next, seed=p.seed or 0)
        est.predictor_, est.split_of_ = p, split_of
        out[side] = est
    return out
