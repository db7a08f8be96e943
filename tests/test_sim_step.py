"""The closed loop's two halves (lefo.sim.step), run tick by tick as two endpoints run them,
reproduce the simulator's run bit for bit: with loss, the default transport and a concealer."""

from __future__ import annotations

import numpy as np
import pytest

from lefo.conceal.fitting import fit_on_loop
from lefo.conceal.loop import DEFAULT_TRANSPORT, closed_loop_run, lossy_link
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
    (x, v, grip, op, dev, win, planes, boxes, contact, fwd) = inputs.dynamics()
    for t in range(n):
        operator_tick(t, x, v, grip, op, dev, win, fwd, 1e-3, tp, slack_b, hk.kind, hk.ip, hk.fp, hk.wp, *hb_,
                      *inputs.schedules.backward_table, kb, ub, ab, robot,
                      h["f"], h["sf"], h["rb"], h["hold"], h["own"], h["rem"], h["out"], h["ib"],
                      human, hand, used_h, sb_, hb, heard_b, kf, uf, af)
        remote_tick(t, init, planes, boxes, contact, dev, win, inputs.backward_deadband, 1e-3, tp, slack_f,
                    rk.kind, rk.ip, rk.fp, rk.wp, *rb_, *inputs.schedules.forward_table, kf, uf, af, human,
                    r["f"], r["sb"], r["rf"], r["hold"], r["own"], r["rem"], r["out"], r["ib"],
                    robot, goal, cons, slip, used_r, sf_, hf, heard_f, kb, ub, ab)
    return human, robot, used_h, used_r, kf, kb


@pytest.mark.parametrize("dataset", ["tapping_max_stiffness_z", "drag_max_stiffness_y"])
def test_the_two_halves_are_the_simulator_bit_for_bit(dataset):
    link = lossy_link("gilbert_elliott", 0.1, 5.0)
    ref = closed_loop_run(dataset, None, seed=1001, duration=1.5, loss="none")
    kernels = {"human": fit_on_loop("ridge-direct", "human", ref), "robot": fit_on_loop("ridge-direct", "robot", ref)}
    sim = run(get_scenario(dataset), 2, 1.5, link=link, transport=DEFAULT_TRANSPORT, kernels=kernels)
    inputs = loop_inputs(get_scenario(dataset), 2, 1.5, link=link)
    human, robot, used_h, used_r, kf, kb = halves(inputs, DEFAULT_TRANSPORT, kernels, sim.trace.human[0])
    assert (sim.state_backward != 0).any() and (sim.state_forward != 0).any()  # it concealed
    np.testing.assert_array_equal(human, sim.trace.human)
    np.testing.assert_array_equal(robot, sim.trace.robot)
    np.testing.assert_array_equal(used_h, sim.used_human)
    np.testing.assert_array_equal(used_r, sim.used_robot)
    np.testing.assert_array_equal(kf, sim.kind_forward)
    np.testing.assert_array_equal(kb, sim.kind_backward)
