"""Closed-loop concealment: the losses inside the loop, the concealers in it, the reference beside."""

from __future__ import annotations

import numpy as np

from lefo.conceal.loop import closed_loop_run, reference_run
from lefo.network.transport import TransportConfig
from lefo.predictors.baselines import HoldLast, LinearExtrapolation
from lefo.sim import get_scenario
from lefo.sim.runner import run
from lefo.windows import WindowSpec

DS = "tapping_max_stiffness_z"


def _extrap():
    return {s: LinearExtrapolation(WindowSpec(s), fit_window=2).kernel() for s in ("human", "robot")}


def test_without_loss_a_concealer_changes_nothing():
    ref = reference_run(DS, seed=1, duration=3.0)
    r = closed_loop_run(DS, _extrap(), seed=1, duration=3.0, loss="none", reference=ref)
    np.testing.assert_array_equal(r.trace.human, r.reference.human)
    np.testing.assert_array_equal(r.trace.robot, r.reference.robot)
    assert not any(rec.concealed.any() for rec in r.receivers.values())


def test_losses_in_the_loop_change_what_happens_next():
    hold = closed_loop_run(DS, None, seed=1, duration=4.0, burst_mean=20.0)
    ext = closed_loop_run(DS, _extrap(), seed=1, duration=4.0, burst_mean=20.0)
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


def test_the_loop_receiver_runs_the_kernel_it_was_given():
    """The robot receiver's concealment equals the kernel's prediction from the rows it had."""
    k = LinearExtrapolation(WindowSpec("robot"), fit_window=2).kernel()
    res = run(get_scenario(DS), 2, 3.0, link=__import__("lefo.conceal.loop", fromlist=["x"]).lossy_link(
        "gilbert_elliott", 0.1, 20.0), transport=TransportConfig(scheme="plain", keepalive_ms=1),
        kernels={"robot": k})
    known = np.flatnonzero(res.state_forward != 0)
    assert known.size > 50
    t = known[np.flatnonzero(np.diff(known) == 1)[0] + 1]  # a tick inside a run, after its first
    real = t - 1
    while res.state_forward[real] != 0:
        real -= 1
    # two-point extrapolation of the held row, rolled on: used[real] + h·(used[real] − used[real−1])
    h = t - real
    expect = res.used_robot[real] + h * (res.used_robot[real] - res.used_robot[real - 1])
    np.testing.assert_allclose(res.used_robot[t], expect, rtol=1e-12, atol=1e-15)
