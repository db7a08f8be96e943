"""`lefo train` / `lefo evaluate` on a tiny trace, and the evaluation against known answers."""

import json
import subprocess
import sys

import numpy as np
import pytest

from lefo.cli import main
from lefo.evaluate import evaluate_predictions, evaluate_runs
from lefo.io import write_trace
from lefo.trace import Trace


def tiny_trace(n=900, seed=0):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    human = np.zeros((n, 9))
    for d in range(6):
        human[:, d] = np.sin(2 * np.pi * rng.uniform(1, 3) * t + rng.uniform(0, 6)) * 0.01
    human[:, 6:] = rng.standard_normal((n, 3)) * 0.1
    human[:, 8] = np.maximum(0, human[:, 2]) * 100.0  # a force that is zero half of the time
    robot = np.vstack([human[:1], human[:-1]]) + rng.standard_normal((n, 9)) * 1e-3
    return Trace(t, human, robot, name="tiny", seed=seed)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    root = tmp_path_factory.mktemp("runs")
    path = write_trace(tiny_trace(), root / "tiny.parquet")
    common = ["--trace", str(path), "--tiny", "--iterations", "1", "--window", "3"]
    # one real subprocess run of the command line, the ablation in-process
    proc = subprocess.run([sys.executable, "-m", "lefo", "train", *common, "--runs", "2", "--seed", "7",
                           "--out", str(root / "lefo")], capture_output=True, text=True, timeout=240)
    assert proc.returncode == 0, proc.stderr
    assert "run 2/2 seed 8" in proc.stderr  # tqdm progress on stderr
    assert main(["train", *common, "--method", "mse", "--out", str(root / "mse")]) == 0
    return root


def test_train_writes_checkpoints_and_manifest(runs):
    manifest = json.loads((runs / "lefo" / "manifest.json").read_text())
    assert [r["seed"] for r in manifest["runs"]] == [7, 8] and manifest["method"] == "lefo"
    assert manifest["source"]["kind"] == "file" and manifest["config"]["window"] == 3
    for r in ("run-00", "run-01"):
        for side in ("human", "robot"):
            assert (runs / "lefo" / r / side / "weights.safetensors").is_file()


def test_evaluate_cli_and_json(runs, capsys):
    out = runs / "scores.json"
    assert main(["evaluate", str(runs / "lefo"), "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "human side" in text and "**" in text and "hold" in text
    data = json.loads(out.read_text())
    assert data["methods"][:2] == ["lefo", "mse"]  # the sibling ablation is found
    assert {"hold", "extrapolation", "kalman", "var"} <= set(data["methods"])
    # every method of the comparison, baselines included, used the trained runs' window (3, not the default 10)
    assert {side: set(v["window"] for v in data["specs"][side].values()) for side in data["specs"]} == \
        {"human": {3}, "robot": {3}}
    assert set(data["specs"]["human"]) == set(data["methods"])
    lefo = data["scores"]["human"]["lefo"]["accuracy"]
    assert lefo["runs"] == 2 and len(lefo["mean"]) == 9 and all(0 <= v <= 1 for v in lefo["mean"])
    assert data["scores"]["robot"]["hold"]["rmse"]["std"] == [0.0] * 9
    rmse = {m: data["scores"]["human"][m]["rmse"]["mean"] for m in data["methods"]}
    for f, best in enumerate(data["best"]["human"]["rmse"]):
        top = min(v[f] for v in rmse.values())
        assert best == [m for m in data["methods"] if rmse[m][f] == top]


def test_evaluate_library_matches_hold_by_hand(runs):
    res = evaluate_runs(runs / "lefo", horizon=2, siblings=False)
    trace = tiny_trace()
    _, _, test = trace.split()
    a, b = trace.split_indices()
    # hold at horizon 2: robot[t-2] for every test row t
    hold = trace.robot[b - 2:len(trace) - 2]
    expected = np.sqrt(np.mean((hold - test.robot) ** 2, axis=0))
    np.testing.assert_allclose(res.scores["human"]["hold"]["rmse"]["mean"], expected, rtol=1e-12)
    assert res.test_samples == len(test) and res.methods[0] == "lefo" and "mse" not in res.methods


def test_mean_and_std_over_runs():
    true = np.ones((50, 9))
    preds = [true + 0.1, true + 0.3]
    sc = evaluate_predictions(preds, true)
    np.testing.assert_allclose(sc["rmse"]["mean"], 0.2)
    # the sample std over runs (ddof 1): sqrt((0.1² + 0.1²) / (2 − 1))
    np.testing.assert_allclose(sc["rmse"]["std"], np.sqrt(0.02))
    np.testing.assert_allclose(sc["accuracy"]["mean"], 0.8)
    assert evaluate_predictions([true + 0.1], true)["rmse"]["std"] == [0.0] * 9  # one run: 0


def test_bad_folder(tmp_path, capsys):
    assert main(["evaluate", str(tmp_path)]) == 2
    assert "manifest.json is missing" in capsys.readouterr().err


def test_a_failing_baseline_is_reported_not_dropped(runs, monkeypatch):
    from lefo import registry
    from lefo.predictors.baselines import HoldLast

    class Broken(HoldLast):
        name = "broken"

        def fit(self, train, val=None):
            raise ValueError("singular matrix")

    monkeypatch.setitem(registry._METHODS, "broken", registry.Method("broken", "always fails", Broken))
    res = evaluate_runs(runs / "lefo", siblings=False)
    assert "broken" not in res.methods and "hold" in res.methods
    assert res.failed["human"]["broken"] == "ValueError: singular matrix"
    assert "broken could not be fitted for the human side" in res.to_markdown()


def test_methods_come_from_the_registry(runs, capsys):
    res = evaluate_runs(runs / "lefo", methods=["lefo", "var", "hold"])
    assert res.methods == ("lefo", "var", "hold")
    with pytest.raises(Exception, match="unknown method 'arima'"):
        evaluate_runs(runs / "lefo", methods=["lefo", "arima"])
    with pytest.raises(Exception, match="no runs folder of 'mse'"):
        evaluate_runs(runs / "lefo", siblings=False, methods=["mse", "hold"])
    assert main(["evaluate", str(runs / "lefo"), "--methods", "lefo", "nope"]) == 2  # a usage error's status
    assert "invalid choice: 'nope'" in capsys.readouterr().err


def test_evaluate_and_reproduce_give_the_same_numbers(runs, tmp_path):
    # The reproduce cells and assemble() on the same runs: same methods, same metric names,
    # the same mean and std to 1e-12 (one scoring function, one aggregation, one ddof).
    from types import SimpleNamespace

    from lefo.reproduce.assemble import accuracy_rows
    from lefo.reproduce.cells import TRACE_FILE, baseline_cell, evaluate_cell
    from lefo.runs import read_runs

    res = evaluate_runs(runs / "lefo")
    data = SimpleNamespace(file=lambda name: runs / "lefo" / TRACE_FILE)
    window = {"window": 3, "leader_sees_next": True}
    items = []
    for method in ("lefo", "mse"):
        rs = read_runs(runs / method)
        for r, (seed, _, _) in zip(rs.manifest["runs"], rs.runs):
            model = SimpleNamespace(dir=runs / method / r["name"], result={"method": method, "seed": seed})
            items.append(({"dataset": "tiny", "method": method},
                          evaluate_cell({"horizon": 1}, {"data": data, "model": model}, None)))
    for name in ("hold", "extrapolation", "kalman", "var"):
        out = baseline_cell({"method": name, "horizon": 1, **window}, {"data": data}, None)
        assert out["window"] == 3
        items.append(({"dataset": "tiny", "method": name}, out))
    rows = accuracy_rows(items)
    assert {r["method"] for r in rows} == set(res.methods)
    assert {r["metric"] for r in rows} == set(res.to_json()["metrics"])
    for r in rows:
        sc = res.scores[r["side"]][r["method"]][r["metric"]]
        j = list(res.to_json()["features"]).index(r["feature"])
        assert r["n"] == sc["runs"]
        assert abs(r["mean"] - sc["mean"][j]) <= 1e-12 * max(1.0, abs(sc["mean"][j]))
        assert abs(r["std"] - sc["std"][j]) <= 1e-12 * max(1.0, abs(sc["std"][j]))
