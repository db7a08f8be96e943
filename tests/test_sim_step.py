"""The closed loop's two halves (lefo.sim.step), run tick by tick as two endpoints run them,
reproduce the simulator's run bit for bit: with loss, the default transport and a concealer."""

from __future__ import annotations

import numpy as np
import pytest

from lefo.conceal import k_mirror
from lefo.conceal.fitting import fit_on_loop
from lefo.conceal.kernel import MIRROR, k_reset
from lefo.conceal.loop import DEFAULT_TRANSPORT, closed_loop_run, lossy_link
from lefo.network.transport import DATA, RESEND
from lefo.sim import get_scenario
from lefo.sim.runner import loop_inputs, receiver_slacks, run
from lefo.sim.step import operator_state, operator_tick, remote_state, remote_tick


def halves(inputs, transport, kernels, init):
    """Both halves, alternating per tick, each reading only the other's header arrays and rows."""
    n, link = inputs.n, inputs.link
    h, r = operator_state(), remote_state()
    human, robot = np.zeros((n, 9)), np.zeros((n, 9))
    used_h, used_r = np.zeros((n, 9)), np.zeros((n, 9))
    hand, goal = np.zeros((n, 3)), np.zeros((n, 3))
    cons, slip = np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.bool_)
    kf, kb = np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.int8)
    uf, ub, af, ab = (np.zeros(n, dtype=np.int64) for _ in range(4))
    sf_, sb_ = np.zeros(n, dtype=np.int8), np.zeros(n, dtype=np.int8)
    hf, hb = np.zeros(n, dtype=np.int64), np.zeros(n, dtype=np.int64)
    heard_f, heard_b = np.zeros(n, dtype=np.bool_), np.zeros(n, dtype=np.bool_)
    tp = transport.vector()
    slack_f, slack_b = receiver_slacks(link)
    hk, rk = kernels["human"], kernels["robot"]
    hb_ = hk.buffers()
    rb_ = rk.buffers()
    k_reset(hk.kind, hk.ip, hk.fp, hk.wp, *hb_)  # as the loop and a live endpoint do (lefo.realtime.sides)
    k_reset(rk.kind, rk.ip, rk.fp, rk.wp, *rb_)
    behind = np.zeros(n, dtype=bool)  # what the human concealer was told at each tick (mirror's state)
    (x, v, grip, op, dev, win, planes, boxes, contact, fwd) = inputs.dynamics()
    for t in range(n):
        operator_tick(t, x, v, grip, op, dev, win, fwd, 1e-3, tp, slack_b, slack_f + 1, hk.kind, hk.ip, hk.fp, hk.wp, *hb_,
                      *inputs.schedules.backward_table, kb, ub, ab, robot,
                      h["f"], h["sf"], h["rb"], h["hold"], h["own"], h["rem"], h["out"], h["ib"],
                      human, hand, used_h, sb_, hb, heard_b, kf, uf, af)
        behind[t] = hk.kind == MIRROR and hb_[0][k_mirror._BEHIND] != 0.0
        remote_tick(t, init, planes, boxes, contact, dev, win, inputs.backward_deadband, 1e-3, tp, slack_f, slack_b + 1,
                    rk.kind, rk.ip, rk.fp, rk.wp, *rb_, *inputs.schedules.forward_table, kf, uf, af, human,
                    r["f"], r["sb"], r["rf"], r["hold"], r["own"], r["rem"], r["out"], r["ib"],
                    robot, goal, cons, slip, used_r, sf_, hf, heard_f, kb, ub, ab)
    return human, robot, used_h, used_r, kf, kb, behind


@pytest.mark.parametrize("dataset", ["tapping_max_stiffness_z", "drag_max_stiffness_y"])
def test_the_two_halves_are_the_simulator_bit_for_bit(dataset):
    link = lossy_link("gilbert_elliott", 0.1, 5.0)
    ref = closed_loop_run(dataset, None, seed=1001, duration=1.5, loss="none")
    kernels = {"human": fit_on_loop("ridge-direct", "human", ref), "robot": fit_on_loop("ridge-direct", "robot", ref)}
    sim = run(get_scenario(dataset), 2, 1.5, link=link, transport=DEFAULT_TRANSPORT, kernels=kernels)
    inputs = loop_inputs(get_scenario(dataset), 2, 1.5, link=link)
    human, robot, used_h, used_r, kf, kb, _ = halves(inputs, DEFAULT_TRANSPORT, kernels, sim.trace.human[0])
    assert (sim.state_backward != 0).any() and (sim.state_forward != 0).any()  # it concealed
    np.testing.assert_array_equal(human, sim.trace.human)
    np.testing.assert_array_equal(robot, sim.trace.robot)
    np.testing.assert_array_equal(used_h, sim.used_human)
    np.testing.assert_array_equal(used_r, sim.used_robot)
    np.testing.assert_array_equal(kf, sim.kind_forward)
    np.testing.assert_array_equal(kb, sim.kind_backward)


def test_the_operator_side_learns_from_the_acknowledgements_when_the_robot_is_behind():
    """The halves tell the operator side's concealer (mirror) at each tick whether the robot's
    receiver is behind on the forward stream; checked against an independent count from the run's
    arrays: the newest backward slot heard, the update the robot held then, the newest one sent
    the forward link's largest delay before it."""
    dataset, dur = "tapping_max_stiffness_z", 3.0
    link = lossy_link("gilbert_elliott", 0.1, 20.0)
    ref = closed_loop_run(dataset, None, seed=1001, duration=dur, loss="none")
    kernels = {"human": fit_on_loop("mirror", "human", ref), "robot": fit_on_loop("ridge-direct", "robot", ref)}
    sim = run(get_scenario(dataset), 2, dur, link=link, transport=DEFAULT_TRANSPORT, kernels=kernels)
    inputs = loop_inputs(get_scenario(dataset), 2, dur, link=link)
    human, _, used_h, _, _, _, behind = halves(inputs, DEFAULT_TRANSPORT, kernels, sim.trace.human[0])
    np.testing.assert_array_equal(human, sim.trace.human)  # the loop tells it the same
    np.testing.assert_array_equal(used_h, sim.used_human)
    n = len(human)
    arrival, kinds = sim.schedules.backward_arrival, sim.kind_backward
    heard = np.full(n, -1)
    for slot in np.flatnonzero((kinds != 0) & (arrival >= 0) & (arrival < n)):
        heard[arrival[slot]] = max(heard[arrival[slot]], slot)
    heard = np.maximum.accumulate(heard)
    newest = np.maximum.accumulate(np.where(np.isin(sim.kind_forward, (DATA, RESEND)), np.arange(n), -1))
    q = heard - (receiver_slacks(link)[0] + 1)
    expect = (q >= 0) & (sim.held_forward[np.maximum(heard, 0)] < newest[np.maximum(q, 0)])
    np.testing.assert_array_equal(behind, expect)
    assert 20 < expect.sum() < n // 2  # it was behind at times, not always
