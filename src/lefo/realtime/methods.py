"""The concealment methods by name, as StreamingPredictors: LeFo (lean) and the baselines.

``lefo`` is the checkpoint's network on the lean kernel; ``hold``, ``extrapolation`` and
``kalman`` are :mod:`lefo.predictors.baselines` behind the same streaming interface (fitted
on the trace's training part where they learn anything).

A checkpoint argument may be a side-pair folder (``DIR/human``, ``DIR/robot``), a runs
folder written by ``lefo train`` (``DIR/manifest.json``; its first run is used), or one
side's folder / lean export.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

from ..conceal.guard import guard_bounds
from ..errors import CheckpointError, ConfigError
from ..features import OTHER_SIDE, SIDES
from ..runs import MANIFEST, read_manifest
from ..trace import Trace
from ..windows import WindowSpec
from .lean import LeanModel
from .streaming import StreamingPredictor

__all__ = ["METHODS", "BASELINES", "side_folders", "runs_trace", "baseline_predictor", "lean_models",
           "streaming_predictors", "envelope"]

log = logging.getLogger(__name__)

BASELINES: tuple[str, ...] = ("hold", "extrapolation", "kalman")
METHODS: tuple[str, ...] = ("lefo", *BASELINES)


def side_folders(checkpoint: str | os.PathLike) -> dict[str, Path]:
    """side → checkpoint folder of that side (see the module docstring for the layouts)."""
    root = Path(checkpoint)
    if not root.exists():
        raise CheckpointError(f"checkpoint {root} does not exist (give the folder lefo train wrote, or a run-XX folder)")
    if all((root / s).is_dir() for s in SIDES):
        return {s: root / s for s in SIDES}
    manifest = root / MANIFEST
    if manifest.is_file():
        runs = read_manifest(root)["runs"]
        try:
            first = root / runs[0]["name"]
        except (KeyError, IndexError, TypeError) as exc:
            raise CheckpointError(f"{manifest}: no readable list of runs ({exc})") from exc
        if len(runs) > 1:
            log.info("%s holds %d runs; using the first (%s)", root, len(runs), first.name)
        return side_folders(first)
    raise CheckpointError(f"{root} holds neither human/ and robot/ checkpoint folders nor a manifest.json of runs")


def runs_trace(checkpoint: str | os.PathLike) -> Trace | None:
    """The trace a runs folder was trained on (its kept copy), or None if it has none."""
    root = Path(checkpoint)
    for folder in (root, root.parent):
        manifest = folder / MANIFEST
        if manifest.is_file():
            from ..io import read_trace

            try:
                name = read_manifest(folder)["trace"]["file"]
            except (KeyError, TypeError) as exc:
                raise CheckpointError(f"{manifest}: no trace entry ({exc})") from exc
            return read_trace(folder / name)
    return None


def baseline_predictor(name: str, side: str, train: Trace | None, val: Trace | None = None) -> Any:
    """A fitted baseline :class:`~lefo.predictors.base.Predictor` of one side."""
    from ..predictors import baselines

    classes = {"hold": baselines.HoldLast, "extrapolation": baselines.LinearExtrapolation, "kalman": baselines.KalmanCV}
    if name not in classes:
        raise ConfigError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    predictor = classes[name](WindowSpec(side))
    if train is not None:
        predictor.fit(train, val)
    elif name == "kalman":
        raise ConfigError("the Kalman baseline must be fitted on a training part (its noise levels are learnt)")
    return predictor


def envelope(train: Trace, side: str, margin: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The guard of a receiver (``side``) of the other side's signal on a trace (replay: the view
    is the signal itself): (lo, hi) (18,) each, the changes that signal made in the training part
    within :data:`~lefo.conceal.kernel.MAX_HORIZON` rows, widened by ``margin`` × their width,
    then the range of its force values (:func:`lefo.conceal.guard.guard_bounds`; a feature
    constant in training stays held). A concealment that would move further from the newest real
    row — a rollout running away over a long burst — is clipped to them.
    """
    sig = train.side(OTHER_SIDE[side])
    return guard_bounds(sig, sig, margin)


def lean_models(checkpoint: str | os.PathLike) -> dict[str, LeanModel]:
    """side → LeanModel of a checkpoint (exported once; PyTorch is needed only here)."""
    return {side: LeanModel.from_checkpoint(folder) for side, folder in side_folders(checkpoint).items()}


def streaming_predictors(methods: tuple[str, ...] | list[str], trace: Trace, lean: dict[str, LeanModel] | None = None,
                         max_lag: int = 32, max_early: int = 32,
                         guard: float | None = 0.5) -> dict[str, dict[str, StreamingPredictor]]:
    """side → method → StreamingPredictor, baselines fitted on ``trace``'s training part.

    ``guard``: the :func:`envelope` margin every method's concealment is clipped to (the
    same for all methods); None: unguarded.
    """
    train, val, _ = trace.split()
    out: dict[str, dict[str, StreamingPredictor]] = {s: {} for s in SIDES}
    for method in methods:
        for side in SIDES:
            kw: dict[str, Any] = {"max_lag": max_lag, "max_early": max_early,
                                  "bounds": None if guard is None else envelope(train, side, guard)}
            if method == "lefo":
                if lean is None or side not in lean:
                    raise ConfigError("method 'lefo' needs a checkpoint (--checkpoint DIR)")
                sp = StreamingPredictor.from_lean(lean[side], name="lefo", **kw)
            else:  # the baseline's concealer kernel, guarded inside its roll-out by the same envelope
                pred = baseline_predictor(method, side, train, val)
                bounds = kw["bounds"] or (None, None)
                sp = StreamingPredictor.from_kernel(pred.kernel(*bounds), pred.spec, name=method, **kw)
            out[side][method] = sp
    return out
