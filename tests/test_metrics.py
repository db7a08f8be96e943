"""Accuracy metrics: hand-computed answers, NaN rows, degenerate scales."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

import lefo
from lefo.errors import DataError
from lefo.metrics import (
    LABELS, METRICS, accuracy, evaluate_all, mae, nrmse_accuracy, psnr_db, range_accuracy, rmse,
)

# One feature, four samples: s = [1, -2, 4, 3], ŝ = [1.5, -2, 2, 3.5]; |e| = [0.5, 0, 2, 0.5]
S = np.array([1.0, -2.0, 4.0, 3.0])
P = np.array([1.5, -2.0, 2.0, 3.5])


def test_hand_computed_values() -> None:
    # LeFo accuracy: max|s| = 4 -> 1 - |e|/4 = [0.875, 1, 0.5, 0.875], mean 0.8125
    assert accuracy(P, S) == pytest.approx([0.8125])
    # range accuracy: MAE = 3/4, range = 6 -> 1 - 0.125
    assert range_accuracy(P, S) == pytest.approx([0.875])
    # NRMSE accuracy: ‖e‖ = sqrt(0.25 + 4 + 0.25) = sqrt(4.5), ‖s‖ = sqrt(30)
    assert nrmse_accuracy(P, S) == pytest.approx([1 - np.sqrt(4.5 / 30)])
    # PSNR: MSE = 4.5/4, range² = 36 -> 10 log10(32)
    assert psnr_db(P, S) == pytest.approx([10 * np.log10(32.0)])
    assert rmse(P, S) == pytest.approx([np.sqrt(4.5 / 4)])
    assert mae(P, S) == pytest.approx([0.75])


def test_lefo_accuracy_is_clamped_per_sample() -> None:
    # max|s| = 1; errors 3 and 0 -> per-sample scores clamp(-2) = 0 and 1 -> mean 0.5
    assert accuracy([4.0, 1.0], [1.0, 1.0]) == pytest.approx([0.5])
    # the range accuracy is not clamped: errors [3, 1], MAE 2 over a range of 1 -> -1
    assert range_accuracy([4.0, 1.0], [1.0, 0.0]) == pytest.approx([-1.0])


def test_per_feature_columns_are_independent() -> None:
    rng = np.random.default_rng(0)
    true = rng.standard_normal((50, 9))
    pred = true + 0.1 * rng.standard_normal((50, 9))
    acc = accuracy(pred, true)
    assert acc.shape == (9,)
    for j in range(9):
        assert acc[j] == pytest.approx(accuracy(pred[:, j], true[:, j])[0])
    assert lefo.accuracy is accuracy


def test_perfect_prediction() -> None:
    rng = np.random.default_rng(1)
    true = rng.standard_normal((30, 9))
    out = evaluate_all(true.copy(), true)
    assert set(out) == set(METRICS) == set(LABELS)
    for name in ("accuracy", "range_accuracy", "nrmse_accuracy"):
        assert np.array_equal(out[name], np.ones(9))
    assert np.all(np.isposinf(out["psnr_db"]))
    assert np.array_equal(out["rmse"], np.zeros(9)) and np.array_equal(out["mae"], np.zeros(9))


def test_zero_scale_feature_never_nan() -> None:
    # force in free air: s = 0 throughout; a prediction exactly 0 in 3 of 4 samples
    true = np.zeros((4, 1))
    pred = np.array([[0.0], [0.0], [1e-3], [0.0]])
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        out = evaluate_all(pred, true)
    assert out["accuracy"] == pytest.approx([0.75])
    assert out["range_accuracy"] == pytest.approx([0.75])
    assert out["nrmse_accuracy"] == pytest.approx([0.75])
    assert np.isneginf(out["psnr_db"][0])
    assert out["rmse"] == pytest.approx([np.sqrt(1e-6 / 4)])
    exact = evaluate_all(true.copy(), true)
    assert exact["accuracy"][0] == 1.0 and np.isposinf(exact["psnr_db"][0])


def test_constant_nonzero_feature() -> None:
    # range 0 but max|s| = 2: LeFo accuracy is regular, range accuracy uses the exact-fraction rule
    true = np.full((4, 1), 2.0)
    pred = np.array([[2.0], [2.5], [2.0], [1.0]])
    assert accuracy(pred, true) == pytest.approx([(1 + 0.75 + 1 + 0.5) / 4])
    assert range_accuracy(pred, true) == pytest.approx([0.5])


def test_nan_rows_dropped_from_both() -> None:
    true = np.column_stack([S, 2 * S])
    pred = np.column_stack([P, 2 * P])
    pred_nan = np.vstack([np.full((2, 2), np.nan), pred])
    true_nan = np.vstack([[[5.0, 5.0], [np.nan, 1.0]], true])
    out = evaluate_all(pred_nan, true_nan)
    ref = evaluate_all(pred, true)
    for name in METRICS:
        assert np.array_equal(out[name], ref[name])
    # a NaN in one column drops the whole row (the same rows for every feature)
    true_nan[2, 1] = np.nan
    assert accuracy(pred_nan, true_nan)[0] == pytest.approx(accuracy(P[1:], S[1:])[0])


def test_errors() -> None:
    with pytest.raises(DataError, match="same shape"):
        accuracy(np.zeros((5, 9)), np.zeros((5, 8)))
    with pytest.raises(DataError, match="no row"):
        accuracy(np.full((5, 9), np.nan), np.zeros((5, 9)))
    with pytest.raises(DataError, match=r"pred\[1, 0\] is inf"):
        rmse([0.0, np.inf], [0.0, 1.0])
