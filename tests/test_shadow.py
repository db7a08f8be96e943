"""The operator side's shadow of the robot's concealer (mirror with a copy of the robot's kernel):
the copy computes what the robot's kernel computes, and during an announced episode the
replica's goal is the robot's concealment mixed with the sent row by the chance the robot is
still behind (a closed form with a holding robot, in free air where the replica is exact)."""

import numpy as np
import pytest

from lefo.conceal import k_behind, k_mirror, k_shadow
from lefo.conceal.kernel import (DIRECT, MIRROR, REACH, RING, ConcealKernel, hold_kernel, k_link, k_observe, k_predict,
                                 k_reset, k_sent)
from lefo.conceal.loop import DEFAULT_TRANSPORT, closed_loop_run
from lefo.conceal.shadow import has_shadow, pair_kernels, with_shadow
from lefo.errors import ConfigError
from lefo.network.channel import ChannelConfig
from lefo.predictors.direct import DirectRidge
from lefo.predictors.mirror import MirrorModel
from lefo.predictors.reach import ReachModel
from lefo.predictors.receiver import loop_parts
from lefo.realtime.kernel_file import load_kernel, save_kernel
from lefo.sim import LinkParams, get_scenario
from lefo.sim.runner import run
from lefo.windows import WindowSpec

from _conceal_driver import conceal_past

H = 8
#: One tick each way, no jitter: the robot holds the human's sent row from the next tick on.
STEADY = LinkParams(forward=ChannelConfig(delay_ms=1.0), backward=ChannelConfig(delay_ms=1.0))


@pytest.fixture(scope="module")
def fitted():
    ref = closed_loop_run("tapping_max_stiffness_z", None, seed=0, duration=3.0, loss="none")
    mirror = MirrorModel(WindowSpec("human", 20), horizons=H).fit_parts(*loop_parts(ref, "human"))
    parts = loop_parts(ref, "robot")
    robot = {name: model(WindowSpec("robot", 20), horizons=H).fit_parts(*parts).kernel()
             for name, model in (("ridge-direct", DirectRidge), ("reach", ReachModel))}
    return mirror, robot


def _rings(rows_own, rows_rem, upto):
    own, rem = np.zeros((RING, 9)), np.zeros((RING, 9))
    for t in range(upto + 1):
        own[t % RING], rem[t % RING] = rows_own[t], rows_rem[t]
    return own, rem


@pytest.fixture(scope="module")
def tapping():
    return run(get_scenario("tapping_max_stiffness_z"), 4, 2.5, transport=DEFAULT_TRANSPORT)


@pytest.mark.parametrize("name", ["ridge-direct", "reach", "hold"])
def test_the_copy_computes_what_the_robots_kernel_computes(fitted, tapping, name):
    mirror, robot = fitted
    rk = robot.get(name) or hold_kernel("robot")
    kern = with_shadow(mirror.kernel(), rk)
    assert has_shadow(kern) and not has_shadow(mirror.kernel())
    if name != "hold":
        assert rk.kind in (DIRECT, REACH)
    res = tapping
    st = kern.st0.copy()
    k_reset(kern.kind, kern.ip, kern.fp, kern.wp, st, *kern.buffers()[1:])
    r_st, r_sw, r_si = rk.buffers()
    k_reset(rk.kind, rk.ip, rk.fp, rk.wp, r_st, r_sw, r_si)
    moved = 0
    for j in (700, 1300, 2000):
        own, rem = _rings(res.trace.robot, res.used_robot, j + 30)
        for r in (j + 1, j + 7, j + 25):
            want, got = np.zeros(9), np.zeros(9)
            k_predict(rk.kind, rk.ip, rk.fp, rk.wp, r_st, r_sw, r_si, own, rem, j, r - 1, r, want)
            k_shadow.shadow_predict(kern.ip, kern.fp, st, own, rem, j, r - 1, r, got)
            np.testing.assert_array_equal(got, want)
            moved += np.abs(want - rem[j % RING]).max() > 1e-9
    assert (moved > 0) == (name != "hold")


def _free_air(kernel, own_rows, rem_rows, events, upto, sent=None):
    """A receiver that got every robot row (own rows ≤ t − 1 when row t arrived), told by k_link at
    the given ticks (and, with ``sent``, by k_sent of the own rows its sender sent); the replica's
    robot rows 0 … upto rendered as they stand at the end."""
    st, sw, si = kernel.buffers()
    args = (kernel.kind, kernel.ip, kernel.fp, kernel.wp, st, sw, si)
    k_reset(*args)
    own, rem = np.zeros((RING, 9)), np.zeros((RING, 9))
    for t in range(upto + 1):
        if t in events:
            k_link(*args, *events[t])
        own[t % RING], rem[t % RING] = own_rows[t], rem_rows[t]
        k_observe(*args, own, rem, t, max(t - 1, 0))
        if sent is not None and sent[t]:
            k_sent(*args, t)
    c, rows = np.zeros(9), np.zeros((upto + 1, 9))
    for t in range(upto - RING + 40, upto + 1):
        k_mirror.mirror_render(kernel.ip, kernel.fp, st, t, c)
        rows[t] = c
    return rows


def _free_air_case(fitted):
    """(ip, the plain mirror kernel, it with a holding robot's shadow, a free-air run over a steady
    link): the simulator's material, no jitter weight, lag_f = 1."""
    mirror, _ = fitted
    ip, fp = mirror._pack(1, 1200.0, 8.0, 1.0, 0.7)
    plain = ConcealKernel(name="mirror", side="human", kind=MIRROR, window=20, ip=ip, fp=fp,
                          wp=np.zeros(1, dtype=np.float32), st0=mirror._state())
    res = run(get_scenario("horizontal_movement_fast"), 3, 2.0, link=STEADY, transport=DEFAULT_TRANSPORT)
    return ip, plain, with_shadow(plain, hold_kernel("robot")), res


def _mixed_goal(robot, sj, heard, t):
    """The closed form of the replica's positions at ticks t after the robot's last real row sj:
    the goal the holding robot kept (its proxy at sj, in free air) mixed with the sent row by
    p = exp(−max(t − heard, 0)/m), m the prior's."""
    p = np.exp(-np.maximum(t - heard, 0) / k_behind.BEHIND_PRIOR)[:, None]
    return robot[t, 0:3] + p * (robot[sj, 0:3] - robot[t, 0:3])


def test_an_announced_episode_puts_the_replica_on_the_robots_concealment(fitted):
    """In free air (no face seen) the replica's proxy is its goal, exact bit for bit over a steady
    link. A holding robot conceals with its newest real row: when the acknowledgement from slot s
    first says it is behind, its last real row is taken as s − SHADOW_BACK, and the goal at each
    later tick t is that row mixed with the sent row by p = exp(−max(t − s, 0)/m), the chance it
    is still behind (m the prior's 10 slots); from the slot the robot caught up on, the replica is
    back on the sent rows, as it is without the shadow."""
    _, plain, shadowed, res = _free_air_case(fitted)
    own_rows, rem_rows, robot = res.trace.human, res.used_human, res.trace.robot
    s, s1, end = 1500, 1530, 1540  # behind from slot s, caught up at s1; the loop at s + 2 when told
    events = {s + 2: (1, s, -1), s1 + 2: (0, s1, -1)}
    before = _free_air(shadowed, own_rows, rem_rows, {k: v for k, v in events.items() if k < s1}, s1)
    after = _free_air(shadowed, own_rows, rem_rows, events, end)
    np.testing.assert_array_equal(_free_air(plain, own_rows, rem_rows, events, end)[1200:s + 1], robot[1200:s + 1])
    sj = s - k_mirror.SHADOW_BACK  # the robot's last real row taken
    np.testing.assert_array_equal(after[1200:sj + 1], robot[1200:sj + 1])  # before the episode: as without
    np.testing.assert_allclose(before[sj + 1:s1 + 1, 0:3], _mixed_goal(robot, sj, s, np.arange(sj + 1, s1 + 1)),
                               rtol=0, atol=1e-15)
    assert np.abs(before[sj + 1:s1, 0:3] - robot[sj + 1:s1, 0:3]).max() > 1e-4  # the operator moved on meanwhile
    np.testing.assert_array_equal(after[sj + 1:s1, 0:3], before[sj + 1:s1, 0:3])  # the episode's rows stay
    np.testing.assert_array_equal(after[s1:end + 1, 0:3], robot[s1:end + 1, 0:3])  # caught up: the sent rows
    # never told (a streaming receiver has no transport): the shadowed kernel is the plain one
    np.testing.assert_array_equal(_free_air(shadowed, own_rows, rem_rows, {}, end), _free_air(plain, own_rows, rem_rows, {}, end))


def test_an_episode_announced_late_starts_where_the_first_update_after_the_acknowledged_one_was_lost(fitted):
    """The word "behind" can come late: the backward stream was lost too, and the first slot heard
    saying so is long after the forward loss began. The acknowledgement names the newest update
    the robot held; the sender's log says which own row u was the next one sent. That update was
    lost, so the robot's last real row is taken as u + lag_f − 1 (lag_f = 1 here), the earlier of
    that and heard − SHADOW_BACK; told promptly, the start is heard − SHADOW_BACK as before."""
    ip, plain, shadowed, res = _free_air_case(fitted)
    own_rows, rem_rows, robot = res.trace.human, res.used_human, res.trace.robot
    sent = np.asarray(res.sent_forward, dtype=bool)
    s0, heard, end = 1500, 1525, 1530  # the robot holds the newest update by s0; told at heard
    acked = int(np.flatnonzero(sent[:s0 + 1])[-1])
    u = int(np.flatnonzero(sent[acked + 1:])[0]) + acked + 1  # the first update after it
    assert u < heard - k_mirror.SHADOW_BACK - 5
    late = _free_air(shadowed, own_rows, rem_rows, {heard + 2: (1, heard, acked)}, end, sent)
    sj = u + ip[0] - 1
    np.testing.assert_array_equal(late[1200:sj + 1], _free_air(plain, own_rows, rem_rows, {}, end, sent)[1200:sj + 1])
    np.testing.assert_allclose(late[sj + 1:end + 1, 0:3], _mixed_goal(robot, sj, heard, np.arange(sj + 1, end + 1)),
                               rtol=0, atol=1e-15)
    assert np.abs(late[sj + 1:heard, 0:3] - robot[sj + 1:heard, 0:3]).max() > 1e-4  # the operator moved on
    # told promptly (the first update after the acknowledged one is not older): heard − SHADOW_BACK
    acked_now = int(np.flatnonzero(sent[:heard - k_mirror.SHADOW_BACK + 1])[-1])
    prompt = _free_air(shadowed, own_rows, rem_rows, {heard + 2: (1, heard, acked_now)}, end, sent)
    sj = heard - k_mirror.SHADOW_BACK
    np.testing.assert_allclose(prompt[sj + 1:end + 1, 0:3], _mixed_goal(robot, sj, heard, np.arange(sj + 1, end + 1)),
                               rtol=0, atol=1e-15)


def test_pairing_and_refusals(fitted):
    mirror, robot = fitted
    human = mirror.kernel()
    paired = pair_kernels({"human": human, "robot": robot["reach"]})
    assert has_shadow(paired["human"]) and paired["robot"] is robot["reach"]
    assert pair_kernels({"human": paired["human"], "robot": robot["reach"]})["human"] is paired["human"]
    other = {"human": hold_kernel("human"), "robot": robot["reach"]}
    assert pair_kernels(other) == other
    with pytest.raises(ConfigError, match="already carries"):
        with_shadow(paired["human"], robot["reach"])
    with pytest.raises(ConfigError, match="robot side's hold, ridge-direct, reach"):
        with_shadow(human, hold_kernel("human"))
    with pytest.raises(ConfigError, match="operator side's mirror"):
        with_shadow(hold_kernel("human"), robot["reach"])


def test_a_shadowed_kernel_survives_its_file(fitted, tmp_path):
    mirror, robot = fitted
    kern = with_shadow(mirror.kernel(), robot["ridge-direct"])
    back = load_kernel(save_kernel(kern, tmp_path / "k.safetensors"))
    assert has_shadow(back)
    for a in ("ip", "fp", "st0"):
        np.testing.assert_array_equal(getattr(back, a), getattr(kern, a))


def test_the_closed_loop_pairs_unless_told_not_to(fitted):
    mirror, robot = fitted
    kernels = {"human": mirror.kernel(), "robot": robot["ridge-direct"]}
    runs = {sh: closed_loop_run("tapping_max_stiffness_z", kernels, seed=3, duration=2.0, loss_rate=0.1,
                                burst_mean=20.0, shadow=sh) for sh in (False, True)}
    a, b = (runs[sh].receivers["human"] for sh in (False, True))
    assert not np.array_equal(a.used, b.used)  # forward losses announced: the replica differs
    first = int(np.argmax(runs[False].receivers["robot"].concealed))  # the robot's first loss
    assert first > 0
    np.testing.assert_array_equal(a.used[:first], b.used[:first])  # nothing differs before it


def test_the_shadow_reads_nothing_beyond_own_o_and_remote_j(fitted, tapping):
    """During an announced episode the copy runs on rows the operator side has: its own rows ≤ o
    (what its sender sent) and the robot rows ≤ j (the replica's faces); rows beyond them replaced
    by noise change nothing."""
    mirror, robot = fitted
    own_rows, rem_rows = tapping.trace.human, tapping.used_human
    first = {name: _told_behind(kern, own_rows, rem_rows, 900)
             for name, kern in (("plain", mirror.kernel()), ("shadow", with_shadow(mirror.kernel(), robot["ridge-direct"])))}
    assert not np.array_equal(first["plain"], first["shadow"])  # the episode is the shadow's


def _told_behind(kern, own_rows, rem_rows, j0):
    """Robot rows j + 1 … j + 29 concealed after the robot was announced behind, for three j from
    ``j0``; the same with noise in every row beyond own o and remote j (must be the same)."""
    rng = np.random.default_rng(1)
    moved, first = 0, None
    for j in (j0, j0 + 500, j0 + 1100):
        st0, sw, si = kern.buffers()
        args = (kern.kind, kern.ip, kern.fp, kern.wp)
        k_reset(*args, st0, sw, si)
        own, rem = np.zeros((RING, 9)), np.zeros((RING, 9))
        for t in range(j + 1):
            own[t % RING], rem[t % RING] = own_rows[t], rem_rows[t]
            k_observe(*args, st0, sw, si, own, rem, t, max(t - 1, 0))
        k_link(*args, st0, sw, si, 1, j - 1, -1)  # the robot behind since slot j − 1
        outs = [conceal_past(kern, st0, own, rem, own_rows, rem_rows, j, rng, noisy) for noisy in (False, True)]
        np.testing.assert_array_equal(outs[0], outs[1])
        moved += np.any(outs[0] != rem_rows[j])
        first = outs[0] if first is None else first
    assert moved == 3
    return first
