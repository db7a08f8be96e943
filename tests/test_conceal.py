"""Offline concealment: channel schedules, the used signal against brute-force references,
scoring subsets, the sweep and the ``lefo conceal`` command."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from lefo.cli import main
from lefo.io import write_trace
from lefo.model.checkpoint import save_checkpoint
from lefo.model.nets import build_network
from lefo.model.normalise import Normaliser
from lefo.model.predictor import LefoPredictor
from lefo.network import receive_zoh
from lefo.predictors.baselines import HoldLast
from lefo.realtime.conceal import (BURST_CLASSES, ConcealConfig, conceal_stream, conceal_trace, receiver_schedule,
                                   run_lengths)
from lefo.realtime.lean import LeanModel
from lefo.realtime.methods import streaming_predictors
from lefo.realtime.streaming import StreamingPredictor
from lefo.errors import ConfigError
from lefo.trace import Trace
from lefo.windows import WindowSpec

from conftest import smooth_trace

torch.set_num_threads(1)


def lean_pair(trace: Trace) -> dict[str, LeanModel]:
    out = {}
    for side, depth in (("human", 3), ("robot", 2)):
        torch.manual_seed(1)
        spec = WindowSpec(side)
        train = trace.split()[0]
        norm = Normaliser.fit(spec.build(train.human, train.robot), spec)
        net = build_network(spec.input_dim, 9 if side == "human" else 18, depth).eval()
        out[side] = LeanModel.from_predictor(LefoPredictor(spec, net, norm))
    return out


def hold(side: str) -> StreamingPredictor:
    return StreamingPredictor.from_predictor(HoldLast(WindowSpec(side)))


def test_no_loss_uses_the_true_signal():
    tr = smooth_trace(400)
    arrival = np.arange(len(tr))
    used, arrived = conceal_stream(hold("human"), tr.human, tr.robot, arrival)
    assert arrived.all() and np.array_equal(used, tr.robot)


def test_hold_equals_the_channels_zero_order_hold_under_bernoulli_loss():
    tr = smooth_trace(2000)
    config = ConcealConfig(loss_rate=0.2, burst_mean=1.0, seed=3)
    sent, arrival = receiver_schedule(tr.robot, config, 0)
    assert (arrival[:config.warmup] == np.arange(config.warmup)).all()
    used, arrived = conceal_stream(hold("human"), tr.human, tr.robot, arrival)
    held, fresh, _ = receive_zoh(tr.robot, sent, arrival)  # the network module's own receiver
    assert np.array_equal(arrived, fresh)
    assert np.array_equal(used, held)
    assert abs((~arrived[config.warmup:]).mean() - 0.2) < 0.03


def test_delay_jitter_playout_and_late_resync_match_a_brute_force_reference():
    """Hold with a playout deadline: row r uses the newest row i ≤ r whose packet arrived by
    tick r + lag (late packets resynchronise the window, so they count once they are in)."""
    tr = smooth_trace(1500, seed=4)
    config = ConcealConfig(loss_rate=0.1, burst_mean=4.0, delay_ms=3.0, jitter_ms=2.0, seed=9)
    _, arrival = receiver_schedule(tr.human, config, 1)
    lag = config.lag
    used, arrived = conceal_stream(hold("robot"), tr.robot, tr.human, arrival, lag)
    n = len(tr)
    for r in range(config.warmup, n):
        ok = [i for i in range(max(0, r - 31), r + 1) if 0 <= arrival[i] <= r + lag]
        assert arrived[r] == (0 <= arrival[r] <= r + lag)
        assert np.array_equal(used[r], tr.human[max(ok)])
    assert 0 < (~arrived).sum() < n


def test_run_lengths_and_burst_classes():
    missing = np.array([0, 1, 0, 1, 1, 1, 0, 0] + [1] * 25 + [0], bool)
    runs = run_lengths(missing)
    assert runs.tolist()[:8] == [0, 1, 0, 3, 3, 3, 0, 0] and set(runs[8:33]) == {25} and runs[-1] == 0
    counts = [((runs >= lo) & (runs <= hi)).sum() for _, lo, hi in BURST_CLASSES]
    assert counts == [1, 3, 0, 25] and sum(counts) == missing.sum()


def test_conceal_trace_scores_every_method_on_one_schedule():
    tr = smooth_trace()
    preds = streaming_predictors(("lefo", "hold", "extrapolation", "kalman"), tr, lean_pair(tr))
    test = tr.split()[2]
    result = conceal_trace(test, preds, ConcealConfig(loss_rate=0.2, burst_mean=5.0, seed=1))
    for side in ("human", "robot"):
        scores = result.scores[side]
        assert set(scores) == {"lefo", "hold", "extrapolation", "kalman"}
        for method, s in scores.items():
            assert s["arrived"]["rows"] + s["concealed"]["rows"] == s["all"]["rows"] == len(test) - 32
            assert sum(s[f"burst {label}"]["rows"] for label, _, _ in BURST_CLASSES) == s["concealed"]["rows"]
            assert s["arrived"]["metrics"]["rmse"] == [0.0] * 9  # arrived rows are the truth
        assert result.channel[side]["concealed"] == scores["hold"]["concealed"]["rows"]
    # the same schedule for every method; on this smooth signal extrapolation beats hold
    h = result.scores["human"]
    assert h["extrapolation"]["concealed"]["metrics"]["rmse"][0] < h["hold"]["concealed"]["metrics"]["rmse"][0]
    json.dumps(result.to_json(), allow_nan=False)
    assert "| human | lefo | concealed |" in result.to_markdown()


def test_bad_settings_are_refused():
    with pytest.raises(Exception, match="loss rate"):
        ConcealConfig(loss_rate=5.0)
    with pytest.raises(Exception, match="burst"):
        ConcealConfig(burst_mean=0.5)


def test_conceal_command(tmp_path, capsys):
    tr = smooth_trace(2500)
    path = tmp_path / "trace.csv"
    write_trace(tr, path)
    lean_dir = tmp_path / "ckpt"
    for side, depth in (("human", 2), ("robot", 2)):
        torch.manual_seed(0)
        spec = WindowSpec(side)
        train = tr.split()[0]
        norm = Normaliser.fit(spec.build(train.human, train.robot), spec)
        net = build_network(spec.input_dim, 9 if side == "human" else 18, depth).eval()
        save_checkpoint(LefoPredictor(spec, net, norm), lean_dir / side)
    rc = main(["conceal", "--trace", str(path), "--checkpoint", str(lean_dir), "--loss", "0.1", "--burst", "5",
               "--methods", "lefo,hold,extrapolation", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mode"] == "replay" and out["boundary"]["human"]["hidden_own_features"] == ["force_x", "force_y", "force_z"]
    assert {r["method"] for r in out["summary"] if r["receiver"] == "human"} == {"lefo", "hold", "extrapolation"}
    assert out["config"]["loss"] == "gilbert_elliott"
    assert main(["conceal", "--trace", str(path), "--loss", "2"]) == 2  # a LefoError: message, exit 2


def test_deadband_sends_fewer_packets_and_hold_is_its_zero_order_hold():
    tr = smooth_trace(1500)
    config = ConcealConfig(loss_rate=0.0, deadband_k=0.1, seed=0)
    sent, arrival = receiver_schedule(tr.robot, config, 0)
    assert sent[:config.warmup].all() and 0.0 < sent.mean() < 1.0
    assert (arrival[~sent] == -1).all()
    used, arrived = conceal_stream(hold("human"), tr.human, tr.robot, arrival)
    held, fresh, _ = receive_zoh(tr.robot, sent, arrival)
    assert np.array_equal(arrived, sent) and np.array_equal(used, held)


def test_the_guard_is_the_range_of_changes_met_in_training_widened():
    """guard_bounds against a brute-force loop over every row and horizon (an independent count)."""
    from lefo.conceal.guard import guard_bounds
    from lefo.realtime.methods import envelope

    tr = smooth_trace(300)
    robot = tr.robot.copy()
    robot[:, 8] = 0.25  # constant in training: the guard holds it
    tr = Trace(tr.time, tr.human, robot)
    view = np.repeat(robot[::4], 4, axis=0)[: len(robot)]  # a held staircase, as a receiver has it
    for h in (1, 7, 40):
        lo, hi = guard_bounds(view, robot, 0.5, horizon=h)
        d = np.array([robot[t + k] - view[t] for t in range(len(robot) - h) for k in range(1, h + 1)])
        width = d.max(axis=0) - d.min(axis=0)
        np.testing.assert_allclose(lo[:9], np.minimum(d.min(axis=0) - 0.5 * width, 0.0))
        np.testing.assert_allclose(hi[:9], np.maximum(d.max(axis=0) + 0.5 * width, 0.0))
        # the values: the force features' own range (not widened), the others unbounded
        assert np.array_equal(lo[15:], robot[:, 6:9].min(axis=0)) and np.array_equal(hi[15:], robot[:, 6:9].max(axis=0))
        assert np.isneginf(lo[9:15]).all() and np.isposinf(hi[9:15]).all()
    lo, hi = envelope(tr, "human", margin=0.5)  # replay: the view is the robot's signal itself
    assert lo[8] == hi[8] == 0.0 and (lo[:9] <= 0).all() and (hi[:9] >= 0).all()
    assert lo[17] == hi[17] == 0.25
    assert guard_bounds(view, robot, None) == (None, None)
    with pytest.raises(ConfigError, match="guard"):
        guard_bounds(view, robot, -0.1)