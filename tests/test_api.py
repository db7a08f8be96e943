"""The Python API (lefo.api, lefo.results): estimators, evaluate, conceal, load.

Known answers: hold predicts the previous remote row; the API's scores equal the ones
``lefo evaluate`` and ``lefo conceal --json`` produce on the same rows (to 1e-12); an
estimator fitted through ``fit(trace)`` does not move when the trace's test part changes.
"""

from __future__ import annotations

import dataclasses
import inspect
import json

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest

import lefo
from lefo import api
from lefo.cli import main
from lefo.errors import CheckpointError, ConfigError
from lefo.evaluate import evaluate_runs
from lefo.io import write_trace
from lefo.predictors.var import VARPredictor
from lefo.trace import Trace

from conftest import smooth_trace


def _with_test_part_replaced(trace: Trace, seed: int = 5) -> Trace:
    _, b = trace.split_indices()
    rng = np.random.default_rng(seed)
    human, robot = trace.human.copy(), trace.robot.copy()
    human[b:] = rng.normal(size=human[b:].shape)
    robot[b:] = rng.normal(size=robot[b:].shape)
    return Trace(trace.time, human, robot, name=trace.name)


@pytest.fixture(scope="module")
def trace():
    return smooth_trace(n=2000)


@pytest.fixture(scope="module")
def runs(tmp_path_factory, trace):
    """A tiny LeFo runs folder (two seeds) trained by the real command on ``trace``."""
    root = tmp_path_factory.mktemp("api_runs")
    path = write_trace(trace, root / "smooth.parquet")
    assert main(["train", "--trace", str(path), "--tiny", "--iterations", "1", "--window", "3", "--runs", "2",
                 "--out", str(root / "lefo")]) == 0
    return root / "lefo"


def test_make_predictor_validates_and_round_trips_params():
    est = lefo.make_predictor("var", side="robot", window=5, order=2)
    assert est.get_params() == {"name": "var", "side": "robot", "window": 5, "leader_sees_next": True, "order": 2}
    assert lefo.make_predictor(**est.get_params()).get_params() == est.get_params()
    assert not est.fitted and "Estimator('var', side='robot', window=5, order=2)" == repr(est)
    with pytest.raises(ConfigError, match="unknown method 'nope'; registered methods: lefo, mse, hold"):
        lefo.make_predictor("nope")
    with pytest.raises(ConfigError, match="kalman takes no parameter bogus; its parameters: window"):
        lefo.make_predictor("kalman", bogus=1)
    with pytest.raises(ConfigError, match="side must be one of"):
        lefo.make_predictor("hold", side="left")
    with pytest.raises(ConfigError, match="order must be an integer from 1 to 4"):
        lefo.make_predictor("var", window=5, order=9)  # a bad value fails here, not at fit time
    with pytest.raises(ConfigError, match="not fitted: call .fit"):
        est.predict_series(smooth_trace(100))
    assert set(lefo.methods()) >= {"hold", "extrapolation", "kalman", "var", "lefo", "mse"}


def test_hold_predicts_the_previous_remote_row(trace):
    est = lefo.make_predictor("hold", side="human", window=4).fit(trace)
    assert est.fit(trace) is est and est.fitted
    pred = est.predict_series(trace)
    np.testing.assert_array_equal(pred[4:], trace.robot[3:-1])
    assert np.isnan(pred[:4]).all()
    win = est.spec.build(trace.human, trace.robot)
    np.testing.assert_array_equal(est.predict(win.human, win.robot), pred[4:])
    with pytest.raises(ConfigError, match=r"human_win must have shape \(m, 4, 9\)"):
        est.predict(win.human[:, :2], win.robot)


def test_fit_sees_only_the_training_and_validation_parts(trace):
    """Perturb what fit may not see (the test part): nothing it learned moves."""
    a = lefo.make_predictor("kalman", side="robot").fit(trace)
    b = lefo.make_predictor("kalman", side="robot").fit(_with_test_part_replaced(trace))
    np.testing.assert_array_equal(a.predict_series(trace), b.predict_series(trace))
    c = lefo.make_predictor("var", side="human", window=4).fit(trace)
    d = lefo.make_predictor("var", side="human", window=4).fit(_with_test_part_replaced(trace))
    np.testing.assert_array_equal(c.predict_series(trace), d.predict_series(trace))


def test_evaluate_equals_lefo_evaluate_on_the_same_runs(runs):
    """The API and `lefo evaluate` score the same rows with the same function: equal to 1e-12."""
    reference = evaluate_runs(runs, siblings=False)
    trace = lefo.read_trace(runs / "trace.parquet")
    pairs = [lefo.load(runs, run=i) for i in range(2)]
    got = lefo.evaluate([*pairs, "extrapolation", "kalman", "var"], trace)
    assert set(got.methods) == set(reference.methods)
    for side in ("human", "robot"):
        for method in reference.methods:
            for metric, sc in reference.scores[side][method].items():
                mine = got.result.scores[side][method][metric]
                assert mine["runs"] == sc["runs"]
                np.testing.assert_allclose(mine["mean"], sc["mean"], rtol=1e-12, atol=1e-15)
                np.testing.assert_allclose(mine["std"], sc["std"], rtol=1e-12, atol=1e-15)
    assert got.result.scores["human"]["lefo"]["rmse"]["runs"] == 2


def test_evaluate_puts_hold_beside_every_method_and_reports_failures(trace, monkeypatch):
    def broken(self, train, val=None):
        raise ValueError("singular matrix")

    monkeypatch.setattr(VARPredictor, "fit", broken)
    ev = lefo.evaluate(["extrapolation", "var"], trace, horizon=3)
    assert ev.methods == ("hold", "extrapolation")
    assert ev.failed["human"]["var"] == "ValueError: singular matrix"
    text = repr(ev)
    assert "hold" in text and "left out (human side): var: ValueError: singular matrix" in text
    frame = ev.to_frame()
    assert list(frame.columns) == ["side", "method", "metric", "feature", "mean", "std", "runs"]
    assert len(frame) == 2 * 2 * 4 * 9
    row = frame.query("side == 'robot' and method == 'hold' and metric == 'rmse' and feature == 'force_z'")
    _, b = trace.split_indices()  # hold at horizon 3: human[t-3] for every test row t
    expected = np.sqrt(np.mean((trace.human[b - 3:-3, 8] - trace.human[b:, 8]) ** 2))
    np.testing.assert_allclose(row["mean"].item(), expected, rtol=1e-12)
    assert json.loads(json.dumps(ev.to_json()))["methods"] == ["hold", "extrapolation"]
    ax = ev.plot(side="robot")
    assert {t.get_text() for t in ax.get_legend().get_texts()} == {"hold", "extrapolation"}
    with pytest.raises(dataclasses.FrozenInstanceError):
        ev.result = None


def test_a_fitted_estimator_must_not_have_seen_the_test_rows(trace):
    other = smooth_trace(n=2000, seed=3)
    est = lefo.make_predictor("kalman", side="human").fit(other)
    with pytest.raises(ConfigError, match="fitted on other data than 'smooth'"):
        lefo.evaluate([est], trace)
    assert "kalman" in lefo.evaluate([est], trace, allow_fitted=True).methods
    mine = lefo.make_predictor("kalman", side="human").fit(trace)
    assert "kalman" in lefo.evaluate([mine], trace).methods  # fitted on this trace's training part
    with pytest.raises(ConfigError, match="two kalman estimators with different window"):
        lefo.evaluate([mine, lefo.make_predictor("kalman", side="human", window=4)], trace)


@pytest.fixture(scope="module")
def long_trace():
    """Long enough that the replay scores rows of its test part after the 0.5 s warm-up."""
    return smooth_trace(n=6000)


def test_conceal_replay_equals_lefo_conceal(long_trace, tmp_path, capsys):
    path = write_trace(long_trace, tmp_path / "smooth.parquet")
    assert main(["conceal", "--trace", str(path), "--methods", "hold,kalman", "--loss", "0.2", "--burst", "5",
                 "--seed", "3", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    got = lefo.conceal(lefo.read_trace(path), ["kalman"], loss=0.2, burst=5, seed=3)
    assert json.loads(json.dumps(got.to_json(), allow_nan=False)) == cli
    assert got.methods == ("hold", "kalman") and got.mode == "replay"
    assert all(r["concealed_rows"] > 20 for r in cli["summary"])  # rows were scored: not an empty comparison


def test_conceal_closed_loop_equals_lefo_conceal(capsys):
    assert main(["conceal", "--dataset", "holding", "--sim-duration", "2", "--methods", "extrapolation",
                 "--burst", "5", "--json"]) == 0
    cli = json.loads(capsys.readouterr().out)
    got = lefo.conceal("holding", "extrapolation", duration=2, burst=5)
    assert json.loads(json.dumps(got.to_json(), allow_nan=False)) == cli
    assert all(r["concealed_rows"] > 20 for r in cli["summary"])
    assert got.mode == "closed-loop" and got.methods == ("hold", "extrapolation")
    ax = got.plot(side="robot")
    labels = {t.get_text() for t in ax.get_legend().get_texts()}
    assert {"hold", "extrapolation"} <= labels and "concealed rows (hold)" in labels


def test_conceal_result_frame_plot_and_repr(long_trace):
    trace = long_trace
    got = lefo.conceal(trace, ["extrapolation", lefo.make_predictor("var", side="robot", window=4)],
                       loss=0.1, burst=5)
    assert got.methods == ("hold", "extrapolation", "var")
    frame = got.to_frame()
    assert isinstance(frame, pd.DataFrame) and set(frame["method"]) == {"hold", "extrapolation", "var"}
    assert len(frame) == 2 * 3 and (frame.query("method == 'hold'")["force_over_hold"] == 1.0).all()
    table = {(r["receiver"], r["method"]): r for r in got.session.table}
    assert frame.iloc[1]["rmse_force"] == table[("human", "extrapolation")]["rmse"]["force"]
    ax = got.plot(side="robot", feature="position_x")
    labels = {t.get_text() for t in ax.get_legend().get_texts()}
    assert labels == {"true", "hold", "extrapolation", "var", "concealed rows (hold)"}  # replay: one true signal
    assert "human position_x (m)" == ax.get_ylabel()
    text = repr(got)
    assert text.startswith("Concealment('smooth', replay") and "x)" in text and "hold" in text
    with pytest.raises(ConfigError, match="mode must be one of"):
        lefo.conceal(trace, ["hold"], mode="teleport")
    with pytest.raises(ConfigError, match="the closed loop runs the simulator"):
        lefo.conceal(trace, ["hold"], mode="closed-loop")
    with pytest.raises(ConfigError, match="give a lefo.Trace"):
        lefo.conceal("holding", ["hold"], mode="replay")
    other = smooth_trace(n=6000, seed=3)
    pair = {side: lefo.make_predictor("kalman", side=side).fit(other) for side in ("human", "robot")}
    with pytest.raises(ConfigError, match="fitted on other data"):
        lefo.conceal(trace, [pair])
    with pytest.raises(ConfigError, match="cover the human side only; give the robot side too"):
        lefo.conceal(trace, [pair["human"]], allow_fitted=True)
    assert lefo.conceal(trace, [pair], allow_fitted=True).methods == ("hold", "kalman")


def test_streaming_form_matches_the_series(trace):
    est = lefo.make_predictor("extrapolation", side="robot").fit(trace)
    sp = est.streaming()
    assert sp.side == "robot" and sp.name == "extrapolation"
    arrived = np.ones(len(trace), dtype=bool)
    arrived[500:503] = False  # a 3-row loss: the streaming receiver predicts rows 500 (one step ahead)
    used = sp.run(trace.robot, trace.human, arrived)
    np.testing.assert_allclose(used[500], est.predict_series(trace)[500], rtol=1e-12)
    np.testing.assert_array_equal(used[:500], trace.human[:500])
    kernel = est.kernel()
    assert kernel.side == "robot" and kernel.name == "extrapolation"


def test_load_every_layout(runs):
    pair = lefo.load(runs)
    assert set(pair) == {"human", "robot"} and pair["human"].name == "lefo" and pair["human"].window == 3
    assert pair["robot"].split_of_ is not None and pair["human"].fitted
    assert set(lefo.load(runs / "run-01")) == {"human", "robot"}
    one = lefo.load(runs / "run-00" / "robot")
    assert list(one) == ["robot"] and one["robot"].split_of_ is None
    with pytest.raises(ConfigError, match="run must be 0 … 1"):
        lefo.load(runs, run=2)
    with pytest.raises(CheckpointError):
        lefo.load(runs.parent / "nothing-here")


def test_public_api_listed_one_line_each():
    doc = lefo.__doc__
    listed = {line.split()[0] for line in doc.splitlines() if " -- " in line}
    assert listed == set(lefo.__all__) - {"__version__"}
    for name in listed:
        assert getattr(lefo, name) is not None
    # lefo.evaluate / lefo.conceal are modules and the API's functions at once
    assert callable(lefo.evaluate) and callable(lefo.conceal)
    assert inspect.signature(lefo.conceal) == inspect.signature(api.conceal)
    from lefo.conceal import kernel  # the package still works as a package

    assert kernel.RING > 0
