"""What a table scores: the rows with full history and the features that exist and move.

One owner for the rule every scoring path follows (``lefo evaluate`` and the reproduce cells,
both through :func:`lefo.evaluate.score_test_part`):

- rows: the test rows whose window of history lies in their own trial
  (:meth:`lefo.trace.Trace.continuous_rows`; every test row for a trace of one piece);
- features: present in the recording (not declared absent in its mapping) and not constant
  over the scored rows (:func:`lefo.metrics.scored_features`); the others are listed as
  ``absent`` or ``constant`` and their values are NaN (null in JSON): never in a mean;
- groups: the same scores per trial and per condition when the trace was read through a
  mapping (:func:`lefo.trials.group_rows`).
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from . import metrics
from .features import FEATURES
from .trace import Trace
from .trials import group_rows

__all__ = ["PartScores", "score_part"]


@dataclass(frozen=True, eq=False)
class PartScores:
    """Scores of one predicting side on the scored rows.

    ``metrics``: name -> (9,) values (NaN where not scored); ``absent`` / ``constant``: the
    target features left out; ``groups``: ``{"trial"|"condition": {name: {metric: (9,)}}}``;
    ``rows``: how many rows were scored.
    """

    metrics: dict[str, np.ndarray]
    absent: list[str]
    constant: list[str]
    rows: int
    groups: dict[str, dict[str, dict[str, np.ndarray]]] = field(default_factory=dict)


def _scores(pred: np.ndarray, true: np.ndarray, present: np.ndarray, names: tuple[str, ...]) -> dict[str, np.ndarray]:
    keep = metrics.scored_features(true, present)
    return {k: metrics.masked(v, keep) for k, v in metrics.score(pred, true, names).items()}


def score_part(pred: np.ndarray, trace: Trace, target_side: str, start: int, lookback: int,
               names: Iterable[str] = metrics.REPORTED) -> PartScores:
    """Score ``pred`` (rows ``start:`` of ``trace``, predicting ``target_side``) by the module's rule.

    ``lookback``: rows of history a prediction needs (window + horizon − 1).
    """
    names = tuple(names)
    true = trace.side(target_side)[start:]
    rows = trace.continuous_rows(lookback)[start:]
    present = trace.present_mask(target_side)
    keep = metrics.scored_features(true[rows], present)
    groups: dict[str, dict[str, dict[str, np.ndarray]]] = {}
    for kind, by_name in group_rows(trace, start).items():
        groups[kind] = {}
        for name, idx in by_name.items():
            idx = idx[rows[idx]]
            if idx.size:
                groups[kind][name] = _scores(pred[idx], true[idx], present, names)
    return PartScores(
        metrics=_scores(pred[rows], true[rows], present, names),
        absent=[f for f, p in zip(FEATURES, present) if not p],
        constant=[f for f, p, k in zip(FEATURES, present, keep) if p and not k],
        rows=int(rows.sum()), groups=groups)
