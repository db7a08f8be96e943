"""The concealment yardsticks against hand-computed answers on small synthetic runs."""

from __future__ import annotations

import math

import numpy as np
import pytest

from lefo.conceal.yardsticks import MAX_K, JndConfig, port_energy, ratio_to_hold, receiver_yardsticks, yardsticks
from lefo.errors import ConfigError
from lefo.trace import Trace

from _loopruns import loop_run, receiver

N = 1000


def _signals(n: int = N) -> tuple[np.ndarray, np.ndarray]:
    t = np.arange(n) / 1000.0
    human = np.zeros((n, 9))
    human[:, 0] = 0.01 * np.sin(2 * np.pi * t)          # position_x varies
    human[:, 3] = 0.02 * np.pi * np.cos(2 * np.pi * t)  # velocity_x
    robot = human.copy()
    robot[:, 8] = 1.0 + 0.5 * np.sin(2 * np.pi * t)      # force_z varies, in [0.5, 1.5] N
    return human, robot


def test_rmse_on_concealed_and_all_rows_is_the_offset():
    human, robot = _signals()
    concealed = np.zeros(N, dtype=bool)
    concealed[100:110] = concealed[500:540] = True        # 50 concealed rows of 1000
    err = np.zeros(9)
    err[[0, 1, 2]] = 0.003                               # 3 mm on every position axis
    err[8] = 0.6                                         # 0.6 N on force_z only
    rr = receiver("human", "m", robot, np.broadcast_to(err, (N, 9)), concealed)
    y = receiver_yardsticks(rr)
    assert y.rows_concealed == 50 and y.rows_scored == N
    assert y.rmse_concealed["position"] == pytest.approx(0.003)
    assert y.rmse_concealed["velocity"] == 0.0
    assert y.rmse_concealed["force"] == pytest.approx(0.6 / math.sqrt(3))  # one of three features
    assert y.rmse_all["position"] == pytest.approx(0.003 * math.sqrt(50 / N))


def test_warmup_rows_do_not_count():
    human, robot = _signals()
    concealed = np.zeros(N, dtype=bool)
    concealed[10:20] = concealed[600:610] = True
    err = np.zeros((N, 9))
    err[:300, 0] = 1.0                                   # a huge error only in the warm-up
    rr = receiver("robot", "m", human, err, concealed, warmup=300)
    y = receiver_yardsticks(rr)
    assert y.rows_scored == 700 and y.rows_concealed == 10
    assert y.rmse_concealed["position"] == 0.0 and y.horizon_count[:10].tolist() == [1] * 10


def test_horizon_curve_is_the_error_at_each_k():
    human, robot = _signals()
    concealed = np.zeros(N, dtype=bool)
    concealed[100:105] = concealed[300:320] = True       # runs of 5 and 20
    k = np.zeros(N)
    k[100:105] = np.arange(1, 6)
    k[300:320] = np.arange(1, 21)
    err = np.zeros((N, 9))
    err[:, 6:9] = 0.01 * k[:, None]                      # force error 0.01·k N on all three axes
    y = receiver_yardsticks(receiver("human", "m", robot, err, concealed))
    assert y.horizon_rmse.shape == (MAX_K, 3)
    assert y.horizon_count[:5].tolist() == [2] * 5 and y.horizon_count[5:20].tolist() == [1] * 15
    assert y.horizon_count[20:].sum() == 0 and np.isnan(y.horizon_rmse[20:]).all()
    np.testing.assert_allclose(y.horizon_rmse[:20, 2], 0.01 * np.arange(1, 21))
    np.testing.assert_allclose(y.horizon_rmse[:20, 0], 0.0)


def test_jnd_fraction_weber_with_floor_and_position_threshold():
    n = 8
    true = np.zeros((n, 9))
    true[:4, 8] = 2.0                                    # 2 N: Weber threshold 0.2 N
    err = np.zeros((n, 9))
    err[:, 8] = [0.19, 0.21, -0.19, 0.5, 0.04, 0.06, -0.049, 0.0]  # rows 4..7 near 0 N: floor 0.05 N
    err[:, 0] = [0.0009, 0.0011, 0.0, 0.0, 0.0, 0.0, 0.0, 0.002]    # position: 1 mm threshold
    concealed = np.ones(n, dtype=bool)
    y = receiver_yardsticks(receiver("human", "m", true, err, concealed))
    assert y.jnd_fraction["force"] == pytest.approx(5 / 8)       # within: rows 0, 2, 4, 6, 7
    assert y.jnd_fraction["position"] == pytest.approx(6 / 8)    # out: rows 1, 7
    assert y.jnd_fraction["velocity"] == 1.0
    strict = receiver_yardsticks(receiver("human", "m", true, err, concealed), JndConfig(position_m=0.0))
    assert strict.jnd_fraction["position"] == pytest.approx(5 / 8)  # only exact rows


def test_accuracy_leaves_constant_features_out():
    n = 4
    true = np.zeros((n, 9))
    true[:, 8] = [1.0, 2.0, 4.0, 2.0]                    # the only varying feature; max|s| = 4
    true[:, 2] = 0.5                                     # constant: left out, however wrong
    err = np.zeros((n, 9))
    err[:, 8] = [1.0, 0.0, 2.0, 8.0]                     # scores 0.75, 1, 0.5, 0 (clamped)
    err[:, 2] = 10.0
    concealed = np.array([True, False, True, True])
    y = receiver_yardsticks(receiver("robot", "m", true, err, concealed))
    assert set(y.constant_features) == set(f for i, f in enumerate(
        ["position_x", "position_y", "position_z", "velocity_x", "velocity_y", "velocity_z", "force_x", "force_y"]))
    assert list(y.accuracy_features) == ["force_z"]
    # concealed rows 0, 2, 3: true (1, 4, 2), max 4; scores 0.75, 0.5, 0 → 0.4167
    assert y.accuracy_concealed == pytest.approx((0.75 + 0.5 + 0.0) / 3)
    assert y.accuracy_all == pytest.approx((0.75 + 1.0 + 0.5 + 0.0) / 4)


def test_passivity_observer_closed_form_and_flag():
    human, robot = _signals()
    ref_h = human.copy()
    ran = human.copy()
    ran[:, 8] = 2.0          # the device pushes 2 N up ...
    ran[:, 5] = 0.01         # ... while the hand moves up at 0.01 m/s: the loop hands out energy
    ref_h[:, 5] = 0.01
    reference = Trace(np.arange(N) / 1000.0, ref_h, robot)
    concealed = np.zeros(N, dtype=bool)
    recs = {s: receiver(s, "m", robot if s == "human" else ran, np.zeros((N, 9)), concealed) for s in ("human", "robot")}
    run = loop_run(ran, robot, recs, reference=reference)
    y = yardsticks(run)
    port = y.closed_loop.ports["human"]
    assert port.final_j == pytest.approx(-2.0 * 0.01 * 1.0)  # −F·v·t = −0.02 J over 1 s
    assert port.generated_j == pytest.approx(0.02)
    assert port.reference_generated_j == 0.0 and port.active and y.closed_loop.active
    assert y.closed_loop.felt_force_rmse_n == pytest.approx(2.0) and y.closed_loop.felt_force_max_n == pytest.approx(2.0)
    e = port_energy(np.array([[0, 0, 1.0], [0, 0, -1.0]]), np.array([[0, 0, -1.0], [0, 0, -1.0]]), 0.5)
    np.testing.assert_allclose(e, [0.5, 0.0])               # a spring: energy in, then back out


def test_tracking_error_and_reference():
    human, robot = _signals()
    robot_run = robot.copy()
    robot_run[:, 0] += 0.002                             # the robot lags 2 mm in x
    concealed = np.zeros(N, dtype=bool)
    recs = {"human": receiver("human", "hold", robot_run, np.zeros((N, 9)), concealed),
            "robot": receiver("robot", "hold", human, np.zeros((N, 9)), concealed)}
    reference = Trace(np.arange(N) / 1000.0, human, robot)
    y = yardsticks(loop_run(human, robot_run, recs, reference=reference))
    assert y.closed_loop.tracking_rmse_m == pytest.approx(0.002)
    assert y.closed_loop.reference_tracking_rmse_m == pytest.approx(0.0)
    assert not y.closed_loop.ports["human"].active


def test_replay_has_no_loop_yardsticks_and_json_is_finite():
    human, robot = _signals()
    concealed = np.zeros(N, dtype=bool)
    concealed[10:12] = True
    recs = {"human": receiver("human", "hold", robot, np.ones((N, 9)), concealed)}
    y = yardsticks(loop_run(human, robot, recs, mode="replay"))
    assert y.closed_loop is None and y.mode == "replay"
    j = y.to_json()
    assert j["receivers"][0]["horizon"]["count"] == [1, 1]
    assert j["receivers"][0]["rmse_concealed"]["force"] == pytest.approx(1.0)


def test_ratio_to_hold_edge_cases():
    assert ratio_to_hold(0.5, 2.0) == 0.25
    assert ratio_to_hold(0.0, 0.0) == 1.0
    assert math.isinf(ratio_to_hold(1.0, 0.0))
    assert math.isnan(ratio_to_hold(math.nan, 1.0))
    assert math.isnan(ratio_to_hold(1e-6, 1e-20))  # hold exact up to round-off: no ratio
    assert ratio_to_hold(1e-19, 1e-20) == 1.0      # both exact up to round-off


def test_bad_config_and_values_are_named():
    with pytest.raises(ConfigError, match="position_m"):
        JndConfig(position_m=-1.0)
    human, robot = _signals(10)
    bad = robot.copy()
    bad[3, 8] = np.nan
    with pytest.raises(Exception, match="row 3"):
        receiver_yardsticks(receiver("human", "m", bad, np.zeros((10, 9)), np.zeros(10, dtype=bool)))
