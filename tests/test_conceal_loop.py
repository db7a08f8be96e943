"""Closed-loop concealment: the losses inside the loop, the concealers in it, the reference beside."""

from __future__ import annotations

import numpy as np

from lefo.conceal.kernel import MAX_HORIZON
from lefo.conceal.k_linear import linear_kernel_from_weights
from lefo.conceal.loop import closed_loop_run, lossy_link, reference_run
from lefo.network.transport import TransportConfig
from lefo.predictors.baselines import LinearExtrapolation
from lefo.sim import get_scenario
from lefo.sim.runner import run
from lefo.windows import WindowSpec

DS = "tapping_max_stiffness_z"


def _extrap():
    # a line through the last 10 rows: the received streams are deadband-held staircases, on which
    # the two-point rule mostly equals hold
    return {s: LinearExtrapolation(WindowSpec(s), fit_window=10).kernel() for s in ("human", "robot")}


def _drift(side, c):
    """A kernel that holds the newest row and adds c (9,) per rolled step: used = held + h·c."""
    w_rem = np.zeros((2, 9, 9))
    w_rem[1] = np.eye(9)
    return linear_kernel_from_weights("drift", side, np.asarray(c, float), np.zeros((2, 9, 9)), w_rem, 0)


def test_without_loss_a_concealer_changes_nothing():
    ref = reference_run(DS, seed=1, duration=3.0)
    r = closed_loop_run(DS, _extrap(), seed=1, duration=3.0, loss="none", reference=ref)
    np.testing.assert_array_equal(r.trace.human, r.reference.human)
    np.testing.assert_array_equal(r.trace.robot, r.reference.robot)
    assert not any(rec.concealed.any() for rec in r.receivers.values())


def test_losses_in_the_loop_change_what_happens_next():
    tp = TransportConfig(scheme="ack", keepalive_ms=5)  # keep-alives: the receivers know, and conceal
    hold = closed_loop_run(DS, None, seed=1, duration=4.0, burst_mean=20.0, transport=tp)
    ext = closed_loop_run(DS, _extrap(), seed=1, duration=4.0, burst_mean=20.0, transport=tp)
    assert hold.mode == "closed-loop" and hold.config["methods"] == {"human": "hold", "robot": "hold"}
    for run_ in (hold, ext):
        np.testing.assert_array_equal(run_.reference.human, hold.reference.human)  # same intent, seeds
        assert all(rec.concealed[rec.scored].any() for rec in run_.receivers.values())
    # the concealer acted, and what it did was displayed / followed: the runs diverge
    assert not np.array_equal(hold.trace.human, ext.trace.human)
    rec = hold.receivers["human"]
    # the human displays the force of the row it used; true is the robot's row of this run
    np.testing.assert_array_equal(hold.trace.human[:, 6:9], np.clip(rec.used[:, 6:9], -8.0, 8.0))
    np.testing.assert_array_equal(rec.true, hold.trace.robot)
    # hold conceals with the newest real row: constant along each loss run
    runs = np.flatnonzero(rec.horizon == 1)
    for start in runs[:20]:
        end = start
        while end + 1 < len(rec) and rec.horizon[end + 1] == rec.horizon[end] + 1:
            end += 1
        assert (rec.used[start:end + 1] == rec.used[start]).all()


def test_the_loop_receivers_run_the_kernels_they_were_given():
    """Each receiver's concealment is its kernel's prediction from the rows it had (held + h·c)."""
    c = np.full(9, 1e-4)
    res = run(get_scenario(DS), 2, 3.0, link=lossy_link("gilbert_elliott", 0.1, 20.0),
              transport=TransportConfig(scheme="plain", keepalive_ms=1),
              kernels={"robot": _drift("robot", c), "human": _drift("human", -c)})
    for state, used, sign in ((res.state_forward, res.used_robot, 1.0), (res.state_backward, res.used_human, -1.0)):
        known = np.flatnonzero(state != 0)
        assert known.size > 50
        for t in known[::7]:
            real = t - 1
            while state[real] != 0:
                real -= 1
            h = min(t - real, MAX_HORIZON - 1)  # beyond the longest horizon: the last concealment held
            np.testing.assert_allclose(used[t], used[real] + sign * h * c, rtol=0, atol=1e-12)


def test_conceal_command_runs_a_simulated_dataset_in_closed_loop(capsys):
    import json

    from lefo.cli import main

    rc = main(["conceal", "--dataset", DS, "--sim-duration", "3", "--burst", "20", "--methods", "hold,extrapolation",
               "--transport", "ack:keepalive_ms=5", "--json"])
    assert rc == 0
    out = json.loads(capsys.readouterr().out)
    assert out["mode"] == "closed-loop" and out["config"]["transport"]["keepalive_ms"] == 5
    hold = [r for r in out["summary"] if r["method"] == "hold"]
    assert all(r["ratio_to_hold"]["force"] in (1.0, None) for r in hold)
    assert main(["conceal", "--dataset", DS, "--transport", "tcp"]) == 2
