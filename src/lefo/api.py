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
from .conceal.kernel import ConcealKernel
from .conceal.replay import DEFAULT_BOUNDARY, Boundary
from .conceal.session import Builder, baseline_builder, conceal_session
from .network.transport import TransportConfig
from .realtime.methods import envelope, side_folders
from .estimator import Estimator, make_predictor, methods
from .results import Concealment, Evaluation
from .trace import Trace

__all__ = ["Estimator", "make_predictor", "methods", "evaluate", "conceal", "load", "MODES"]  # the API in one place

log = logging.getLogger(__name__)

#: How :func:`conceal` runs the link: "closed-loop" (a simulated dataset: the losses inside the
#: simulator's loop, which reacts to the concealment) or "replay" (a trace behind the boundary).
MODES: tuple[str, ...] = ("closed-loop", "replay")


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


def _envelope(train: Trace, side: str, guard: float | None) -> tuple[Any, Any]:
    return (None, None) if guard is None else envelope(train, side, guard)


def _unfitted_builder(template: Estimator, guard: float | None) -> Builder:
    def build(side: str, train: Trace, val: Trace | None) -> ConcealKernel:  # fitted here, per side
        est = Estimator(**{**template.get_params(), "side": side}).fit(train, val)
        return est.kernel(*_envelope(train, side, guard))

    build.window = template.window  # type: ignore[attr-defined]
    return build


def _fitted_builder(pair: dict[str, Estimator], guard: float | None) -> Builder:
    def use(side: str, train: Trace, val: Trace | None) -> ConcealKernel:  # fitted: used as it is
        return pair[side].kernel(*_envelope(train, side, guard))

    use.window = lambda side: pair[side].window  # type: ignore[attr-defined]
    return use


def _builders(items: list[Any], guard: float | None, window: int | None = None) -> dict[str, Builder]:
    """name → builder of one side's kernel from (train, val), hold first: the methods of :func:`conceal`.

    A name of a baseline gets exactly the builder ``lefo conceal`` uses, built with ``window``
    rows (None: the method's own); a network's name or an unfitted estimator is fitted on each
    run's training data; fitted estimators (one per side, e.g. from :func:`load`) are used as they are.
    """
    out: dict[str, Builder] = {}
    pairs: dict[str, dict[str, Estimator]] = {}
    for item in ["hold", *items]:  # hold beside every method
        if isinstance(item, str):
            known = registry.get(item)
            out[item] = (_unfitted_builder(make_predictor(item, **({} if window is None else {"window": window})), guard)
                         if known.needs_checkpoint else baseline_builder(item, guard, window))
        elif isinstance(item, Estimator) and not item.fitted:
            out[item.name] = _unfitted_builder(item, guard)
        elif isinstance(item, (Estimator, Mapping)):
            for est in [item] if isinstance(item, Estimator) else item.values():
                if not isinstance(est, Estimator) or not est.fitted:
                    raise ConfigError(f"a side → method mapping must hold fitted lefo.Estimator values; got {est!r}")
                if est.side in pairs.setdefault(est.name, {}):
                    raise ConfigError(f"two fitted {est.name} estimators for the {est.side} side; give one per side")
                pairs[est.name][est.side] = est
                out[est.name] = _fitted_builder(pairs[est.name], guard)
        else:
            raise ConfigError(f"a method must be a name, a lefo.Estimator or a side → Estimator mapping; got {item!r}")
    for name, pair in pairs.items():
        missing = [s for s in SIDES if s not in pair]
        if missing:
            raise ConfigError(f"the fitted {name} estimators cover the {', '.join(sorted(pair))} side only; give "
                              f"the {', '.join(missing)} side too (lefo.load(folder) gives both) or an unfitted one")
    return out


def _mode(source: Trace | str, mode: str | None) -> str:
    natural = "closed-loop" if isinstance(source, str) else "replay"
    if not isinstance(source, (str, Trace)):
        raise ConfigError(f"conceal needs a dataset name (closed loop) or a lefo.Trace (replay); got "
                          f"{type(source).__name__}")
    if mode is not None and mode not in MODES:
        raise ConfigError(f"mode must be one of {MODES}; got {mode!r}")
    if mode is not None and mode != natural:
        how = ("give the dataset's name (e.g. lefo.conceal('holding', ...)): the closed loop runs the simulator"
               if mode == "closed-loop" else "give a lefo.Trace (lefo.simulate or lefo.read_trace makes one)")
        raise ConfigError(f"mode {mode!r} cannot run on {source!r}: {how}")
    return natural


def conceal(source: Trace | str, methods: Any = ("extrapolation", "kalman"), *, loss: float = 0.1,
            burst: float = 1.0, mode: str | None = None, seed: int = 0, duration: float | None = None,
            transport: str | None = None, boundary: Boundary = DEFAULT_BOUNDARY,
            guard: float | None = 0.5, allow_fitted: bool = False, window: int | None = None) -> Concealment:
    """Conceal both receivers of a lossy link with every method and hold: what ``lefo conceal`` runs.

    ``source``: a simulated dataset's name runs in **closed loop** (``mode="closed-loop"``, as
    ``lefo conceal --dataset``: the losses inside the simulator's 1 kHz loop, learned methods
    fitted on what a receiver holds in a loss-free run of seed + 1000); a :class:`Trace` is
    **replayed** behind the information ``boundary`` (``mode="replay"``, as ``lefo conceal
    --trace``: fitted on its training part, concealed on its test part). ``loss``: fraction of
    packets lost; ``burst``: mean loss-run length (1: Bernoulli, > 1: Gilbert–Elliott);
    ``transport``: closed loop's deadband transport (``"ack"``, ``"refresh:refresh_ms=10"`` …);
    ``guard``: each concealment's change from the newest real row clipped to the changes met in
    training, widened by that fraction of their range (:mod:`lefo.conceal.guard`).
    A fitted estimator is used as it is (replay: it must have been fitted on ``source``'s
    training part unless ``allow_fitted``); names and unfitted estimators are fitted here, every
    named method with ``window`` rows of history (None: the window of the estimators given — e.g. a
    checkpoint's, as ``lefo evaluate`` does — else each method's own); the JSON reports each
    method's window per side.
    """
    mode = _mode(source, mode)
    if mode == "replay":  # a fitted estimator must not have learnt from the test part it conceals
        for item in _items(methods):
            for est in [item] if isinstance(item, Estimator) else item.values() if isinstance(item, Mapping) else []:
                if isinstance(est, Estimator) and est.fitted:
                    _check_fitted(est, source, allow_fitted)
    given = [e for it in _items(methods) for e in (it.values() if isinstance(it, Mapping) else [it])
             if isinstance(e, Estimator)]
    if window is None and given:
        window = _spec_of(_items(methods), None)[0]
    builders = _builders(_items(methods), guard, window)
    if not (0.0 <= loss < 1.0):
        raise ConfigError(f"loss must be a fraction in [0, 1); got {loss!r} (e.g. 0.1 for 10 %)")
    kind = "none" if loss == 0 else ("bernoulli" if burst == 1 else "gilbert_elliott")
    common = dict(seed=seed, loss=kind, loss_rate=loss, burst_mean=burst)
    if mode == "closed-loop":
        tx = TransportConfig.parse(transport) if transport else None
        session = conceal_session(builders, dataset=source, duration=duration, transport=tx, **common)
    else:
        if transport is not None or duration is not None:
            raise ConfigError("transport and duration belong to the closed loop; a replay runs the trace's test part")
        session = conceal_session(builders, trace=source, boundary=boundary, **common)
    return Concealment(session, guard=guard)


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
