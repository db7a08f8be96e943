"""Issue 9: every method of a concealment comparison is built with the run's window, and says so.

``lefo train --window 20`` then ``lefo conceal --checkpoint RUN``: the baselines beside the network
are built with the checkpoint's window (20), not the default (10), and the JSON reports each
method's window per side.
"""

from __future__ import annotations

import json

import pytest

import lefo
from lefo.cli import main
from lefo.io import write_trace

from conftest import smooth_trace

BASELINES = ("hold", "extrapolation", "kalman", "var")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    root = tmp_path_factory.mktemp("window20")
    path = write_trace(smooth_trace(n=3000, seed=2), root / "smooth.parquet")
    assert main(["train", "--trace", str(path), "--tiny", "--iterations", "1", "--window", "20", "--runs", "1",
                 "--out", str(root / "lefo")]) == 0
    return root / "lefo", path


def test_conceal_with_a_checkpoint_builds_every_baseline_with_its_window(trained, capsys):
    runs, path = trained
    assert main(["conceal", "--checkpoint", str(runs), "--trace", str(path), "--methods",
                 "lefo," + ",".join(BASELINES), "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert set(data["windows"]) == {"lefo", *BASELINES}
    assert all(w == {"human": 20, "robot": 20} for w in data["windows"].values()), data["windows"]
    assert {(r["receiver"], r["method"], r["window"]) for r in data["summary"]} == {
        (side, m, 20) for side in ("human", "robot") for m in ("lefo", *BASELINES)}


def test_without_a_checkpoint_each_method_reports_its_own_window():
    res = lefo.conceal(smooth_trace(n=3000, seed=2), ["kalman", "ridge-direct", "contact"], loss=0.1, burst=5)
    w = res.to_json()["windows"]
    assert w["hold"] == {"human": 10, "robot": 10} and w["kalman"] == {"human": 10, "robot": 10}
    assert w["ridge-direct"] == {"human": 20, "robot": 20}
    assert w["contact"] == {"human": 20, "robot": None}  # the robot receiver holds


def test_closed_loop_builds_with_the_window_asked_for():
    res = lefo.conceal("holding", ["kalman", "var"], loss=0.1, burst=5, duration=2.0, window=20)
    assert all(w == {"human": 20, "robot": 20} for w in res.to_json()["windows"].values())
    assert {r["window"] for r in res.to_json()["summary"]} == {20}
