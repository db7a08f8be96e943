"""The field's accuracy metrics, per feature, named as in ``notes/data-and-metrics.md``.

Every function takes ``pred`` and ``true`` of shape (n, d) (d = 9: position xyz in m,
velocity xyz in m/s, force xyz in N; a 1-D array is one feature) and returns a (d,) array,
one value per feature. Rows where either array has a NaN (e.g. the first rows of
:meth:`~lefo.predictors.base.Predictor.predict_series`, which have no history) are dropped
from both; infinities and an all-NaN result are errors.

| function | name in the notes | definition, per feature, over the evaluated rows |
| --- | --- | --- |
| :func:`accuracy` | LeFo accuracy | mean of clamp(1 − abs(ŝ − s) / max abs(s), 0, 1) |
| :func:`range_accuracy` | range accuracy | 1 − MAE / (max(s) − min(s)) |
| :func:`nrmse_accuracy` | NRMSE accuracy | 1 − ‖ŝ − s‖₂ / ‖s‖₂ |
| :func:`psnr_db` | PSNR | 10·log10(range² / MSE) dB |
| :func:`rmse` | RMSE | sqrt(mean((ŝ − s)²)), physical units |
| :func:`mae` | MAE | mean(abs(ŝ − s)), physical units |

Accuracies are fractions (1.0 = 100 %). Only the LeFo accuracy is clamped per sample; the
range and NRMSE accuracies can be negative when the error exceeds the scale.

Degenerate scale (a feature whose normaliser is 0, e.g. force in free air where s is 0
throughout): the ratio error / scale is 0/0 for an exact prediction and x/0 = +inf
otherwise. We take that limit sample by sample: the score of a sample is 1 where ŝ = s
exactly and 0 elsewhere, so the three accuracies become the fraction of exactly predicted
samples (a value in [0, 1], never NaN). PSNR is +inf when MSE = 0 (perfect prediction,
whatever the range) and −inf when the range is 0 but MSE > 0; no warning is raised.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Iterable

import numpy as np

from .errors import DataError

__all__ = [
    "Metric", "TABLE", "METRICS", "REPORTED", "LABELS", "STD_DDOF", "accuracy", "range_accuracy",
    "nrmse_accuracy", "psnr_db", "rmse", "mae", "evaluate_all", "score", "summarise", "valid_rows",
    "scored_features", "masked",
]


def valid_rows(pred: object, true: object) -> tuple[np.ndarray, np.ndarray]:
    """(m, d) copies of ``pred`` and ``true`` without the rows where either has a NaN.

    Raises:
        DataError: shapes differ, an infinity appears, or no row is left.
    """
    p = np.asarray(pred, dtype=np.float64)
    t = np.asarray(true, dtype=np.float64)
    if p.ndim == 1:
        p = p[:, None]
    if t.ndim == 1:
        t = t[:, None]
    if p.shape != t.shape or p.ndim != 2:
        raise DataError(
            f"pred and true must have the same shape (n, d); got {np.shape(pred)} and {np.shape(true)}"
        )
    for name, a in (("pred", p), ("true", t)):
        inf = np.isinf(a)
        if inf.any():
            row, col = np.argwhere(inf)[0]
            raise DataError(f"{name}[{row}, {col}] is {float(a[row, col])!r}; metrics need finite values or NaN")
    keep = ~(np.isnan(p).any(axis=1) | np.isnan(t).any(axis=1))
    if not keep.any():
        raise DataError(
            f"no row of the {p.shape[0]} given has both a prediction and a true value (all rows hold a NaN); "
            "the series is too short for the predictor's window, or the predictor produced NaN"
        )
    return p[keep], t[keep]


def _ratio_score(err: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Per-sample 1 − err / scale, with the scale = 0 limit (1 where err = 0, else 0 … see module)."""
    zero = scale == 0
    safe = np.where(zero, 1.0, scale)
    score = 1.0 - err / safe
    return np.where(zero, (err == 0).astype(np.float64), score)


def accuracy(pred: object, true: object) -> np.ndarray:
    """The LeFo paper's accuracy per feature: mean over samples of clamp(1 − |ŝ − s| / max|s|, 0, 1).

    max|s| is taken over the evaluated (non-NaN) rows of ``true``. Returns a (d,) array of
    fractions in [0, 1]; a feature with max|s| = 0 scores the fraction of samples with ŝ = 0.
    """
    p, t = valid_rows(pred, true)
    scale = np.abs(t).max(axis=0)  # (d,)
    score = _ratio_score(np.abs(p - t), scale[None, :])  # (m, d)
    return np.clip(score, 0.0, 1.0).mean(axis=0)


def range_accuracy(pred: object, true: object) -> np.ndarray:
    """Range accuracy per feature: 1 − MAE / (max(s) − min(s)); zero range as in the module note."""
    p, t = valid_rows(pred, true)
    err = np.abs(p - t)
    scale = t.max(axis=0) - t.min(axis=0)
    out = 1.0 - err.mean(axis=0) / np.where(scale == 0, 1.0, scale)
    return np.where(scale == 0, (err == 0).mean(axis=0), out)


def nrmse_accuracy(pred: object, true: object) -> np.ndarray:
    """NRMSE accuracy per feature: 1 − ‖ŝ − s‖₂ / ‖s‖₂; ‖s‖₂ = 0 as in the module note."""
    p, t = valid_rows(pred, true)
    diff = p - t
    num = np.sqrt((diff**2).sum(axis=0))
    den = np.sqrt((t**2).sum(axis=0))
    out = 1.0 - num / np.where(den == 0, 1.0, den)
    return np.where(den == 0, (diff == 0).mean(axis=0), out)


def psnr_db(pred: object, true: object) -> np.ndarray:
    """PSNR per feature in dB: 10·log10((max(s) − min(s))² / MSE); +inf if MSE = 0, −inf if only the range is 0."""
    p, t = valid_rows(pred, true)
    mse = ((p - t) ** 2).mean(axis=0)
    rng = t.max(axis=0) - t.min(axis=0)
    ok = (mse > 0) & (rng > 0)
    ratio = np.where(ok, rng**2 / np.where(mse > 0, mse, 1.0), 1.0)
    out = 10.0 * np.log10(ratio)
    out = np.where(mse == 0, np.inf, out)
    return np.where((mse > 0) & (rng == 0), -np.inf, out)


def rmse(pred: object, true: object) -> np.ndarray:
    """Root-mean-square error per feature, in the feature's unit (m, m/s, N)."""
    p, t = valid_rows(pred, true)
    return np.sqrt(((p - t) ** 2).mean(axis=0))


def mae(pred: object, true: object) -> np.ndarray:
    """Mean absolute error per feature, in the feature's unit (m, m/s, N)."""
    p, t = valid_rows(pred, true)
    return np.abs(p - t).mean(axis=0)


@dataclass(frozen=True)
class Metric:
    """One metric: its name in every JSON, CSV and table, how it is shown, and which way is better.

    Attributes:
        name: the key (``accuracy``, ``rmse`` …), the same in ``lefo evaluate --json``,
            reproduce's results.json / results.csv and the report's tables.
        label: the display name, exactly as in data-and-metrics.md.
        unit: ``"fraction"`` (shown in %), ``"dB"``, or ``"feature"`` (the feature's own unit:
            m, m/s, N).
        higher_is_better: the best value in a row is the largest (else the smallest).
        func: ``func(pred, true) -> (d,)`` per-feature values.
    """

    name: str
    label: str
    unit: str
    higher_is_better: bool
    func: Callable[[object, object], np.ndarray]

    @property
    def percent(self) -> bool:
        return self.unit == "fraction"


#: Every metric, in report order.
TABLE: dict[str, Metric] = {m.name: m for m in (
    Metric("accuracy", "LeFo accuracy", "fraction", True, accuracy),
    Metric("range_accuracy", "range accuracy", "fraction", True, range_accuracy),
    Metric("nrmse_accuracy", "NRMSE accuracy", "fraction", True, nrmse_accuracy),
    Metric("psnr_db", "PSNR (dB)", "dB", True, psnr_db),
    Metric("rmse", "RMSE", "feature", False, rmse),
    Metric("mae", "MAE", "feature", False, mae),
)}
#: Metric names in report order (keys of :func:`evaluate_all`).
METRICS: tuple[str, ...] = tuple(TABLE)
#: Display names, exactly as in data-and-metrics.md.
LABELS: dict[str, str] = {name: m.label for name, m in TABLE.items()}
#: The metrics ``lefo evaluate`` and ``lefo reproduce`` report (one-step prediction on the test part).
REPORTED: tuple[str, ...] = ("accuracy", "range_accuracy", "nrmse_accuracy", "rmse")
#: The std over runs is the sample standard deviation (ddof = 1: the runs are independent
#: trainings, seeds seed … seed+N−1); one run has std 0.
STD_DDOF = 1


def evaluate_all(pred: object, true: object) -> dict[str, np.ndarray]:
    """Every metric of :data:`METRICS`: name -> (d,) array, on the same rows."""
    return score(pred, true, METRICS)


def score(pred: object, true: object, names: Iterable[str] = REPORTED) -> dict[str, np.ndarray]:
    """The one scoring function: metric name -> (d,) per-feature values of one prediction."""
    p, t = valid_rows(pred, true)
    return {name: TABLE[name].func(p, t) for name in names}


def summarise(values: Iterable[object]) -> dict[str, Any]:
    """Mean and std over runs of one metric's (d,) values: {"mean": [d], "std": [d], "runs": n}.

    The std has ``STD_DDOF`` (0 for a single run). A non-finite value (a null read back from
    JSON) is left out of its feature's mean and std; ``runs`` counts the runs given.
    """
    a = np.asarray([np.asarray(v, dtype=np.float64) for v in values], dtype=np.float64)
    if a.ndim != 2 or a.shape[0] == 0:
        raise DataError(f"summarise needs one (d,) array per run and at least one run; got shape {a.shape}")
    mean = np.full(a.shape[1], np.nan)
    std = np.full(a.shape[1], np.nan)
    for f in range(a.shape[1]):
        col = a[np.isfinite(a[:, f]), f]
        if col.size:
            mean[f] = col.mean()
            std[f] = col.std(ddof=STD_DDOF) if col.size > STD_DDOF else 0.0
    return {"mean": mean.tolist(), "std": std.tolist(), "runs": int(a.shape[0])}


def scored_features(true: object, present: object = None) -> np.ndarray:
    """(d,) bool: the features a table scores and averages.

    A feature is scored when it is present in the recording (``present``, (d,) bool; all by
    default; see :meth:`lefo.trace.Trace.present_mask`) and not constant over the evaluated
    (non-NaN) rows of ``true``: over a constant signal every accuracy is the zero-scale limit
    above (the fraction of exact matches), which says nothing about a predictor, so such
    features are listed, never averaged.
    """
    t = np.asarray(true, dtype=np.float64)
    t = t[:, None] if t.ndim == 1 else t
    rows = t[~np.isnan(t).any(axis=1)]
    varies = np.ptp(rows, axis=0) > 0 if len(rows) else np.zeros(t.shape[1], dtype=bool)
    return varies if present is None else varies & np.asarray(present, dtype=bool)


def masked(values: object, keep: np.ndarray) -> np.ndarray:
    """Per-feature values with NaN where a feature is not scored (:func:`scored_features`);
    :func:`summarise` leaves NaN out of every mean and JSON stores it as null."""
    return np.where(np.asarray(keep, dtype=bool), np.asarray(values, dtype=np.float64), np.nan)
