"""The robot side's replica of the displayed force and the arm's response: known answers, both
paths, and what the robot may not see (rows after o and j)."""

import numpy as np
import pytest

import lefo
from lefo.conceal.k_direct import ROBOT_OWN
from lefo.conceal.kernel import MAX_HORIZON, RING, hold_kernel, k_predict, k_reset, k_sent
from lefo.conceal.loop import closed_loop_run, lossy_link
from lefo.conceal.pydriver import receive
from lefo.conceal.replay import Boundary, replay_run
from lefo.errors import ConfigError
from lefo.network.deadband import apply_deadband
from lefo.network.transport import CURRENT, TransportConfig
from lefo.predictors.direct import DirectRidge, HorizonFeatures, features_at
from lefo.predictors.gating import consistent_gain
from lefo.predictors.receiver import ReceiverPart, loop_parts
from lefo.predictors.replica import LAGS, ReplicaParams, fit_lag, replica_features
from lefo.sim import get_scenario
from lefo.sim.runner import run as sim_run
from lefo.realtime.streaming import StreamingPredictor
from lefo.sim.step import _arm_step
from lefo.sim.operator import OperatorParams
from lefo.trace import Trace
from lefo.windows import WindowSpec

N = 400


def synthetic_loop(lag: int, seed: int = 0):
    """Robot rows with a wandering force; human rows whose force is that force through the Weber
    deadband, ``lag`` rows late (what the human's device displays in a loss-free loop)."""
    rng = np.random.default_rng(seed)
    own = np.zeros((N, 9))
    own[:, 6:9] = np.cumsum(rng.normal(scale=0.08, size=(N, 3)), axis=0)
    own[:, 0:6] = rng.normal(scale=1e-3, size=(N, 6))
    held, _ = apply_deadband(own[:, 6:9], ReplicaParams().deadband)
    rem = rng.normal(scale=1e-3, size=(N, 9))
    rem[lag:, 6:9] = held[:-lag]
    rem[:lag, 6:9] = held[0]
    return own, rem


@pytest.mark.parametrize("lag", LAGS)
def test_the_replica_of_a_delayed_deadband_force_is_exact(lag):
    own, rem = synthetic_loop(lag)
    j = np.arange(30, N - 70, 7)
    for h in (1, 3, 20, 64):
        r = j + h
        x = replica_features(own, rem, j, r - 1, r, ReplicaParams(lag=lag, grips=()))
        np.testing.assert_allclose(x[:, 0:3] + rem[j, 6:9], rem[r, 6:9], rtol=0, atol=1e-12)
    anchors = np.arange(30, N - 20)
    assert fit_lag(own, rem, rem, anchors, 1, ReplicaParams()).lag == lag


def test_the_arm_response_is_the_simulators_arm():
    own, rem = synthetic_loop(1, seed=3)
    grip = 0.5
    params = ReplicaParams(lag=1, grips=(grip,))
    j, h = 100, 90
    x = replica_features(own, rem, [j], [j + h - 1], [j + h], params)[0]
    force = replica_features(own, rem, np.full(h, j), np.arange(j, j + h) - 1 + 0 * j, np.arange(j, j + h),
                             ReplicaParams(lag=1, grips=()))[:, 0:3]  # ΔF̂(j + u), u = 0 … h − 1
    force[0] = 0.0
    # the simulator's own arm step, from rest, driven by ΔF̂ (column 6:9 of its "human" rows)
    op = OperatorParams()
    human = np.zeros((h, 9))
    human[:, 6:9] = force
    e, de = np.zeros(3), np.zeros(3)
    path = [e.copy()]
    opv = np.array([op.mass_kg, op.damping_ns_per_m, op.stiffness_n_per_m, op.stiffness_grip_gain,
                    op.damping_grip_gain])
    for t in range(h):
        _arm_step(t, human, np.full(h, grip), opv, e, de, 1e-3)
        path.append(e.copy())
    np.testing.assert_allclose(x[3:6], path[h], rtol=1e-10, atol=1e-15)
    np.testing.assert_allclose(x[6:9], (path[h] - path[h - 15]) / 15e-3, rtol=1e-9, atol=1e-12)
    assert np.abs(x[3:6]).max() > 1e-4  # the force moved the hand


@pytest.fixture(scope="module")
def fitted():
    transport = TransportConfig.parse("ack:keepalive_ms=1")
    ref = closed_loop_run("tapping_max_stiffness_z", None, seed=0, duration=10.0, loss="none", transport=transport)
    train, val = loop_parts(ref, "robot")
    return DirectRidge(WindowSpec("robot", 20), horizons=10).fit_parts(train, val), train, val


def rings(part: ReceiverPart, start: int):
    """Rows start … start + RING − 1 of a part in rings (row t at t % RING) and as arrays."""
    own, rem = np.zeros((RING, 9)), np.zeros((RING, 9))
    rows = np.arange(start, start + RING)
    own[rows % RING], rem[rows % RING] = part.own[rows], part.view[rows]
    return own, rem


def test_kernel_matches_numpy_path_with_own_rows_up_to_o(fitted):
    pred, train, _ = fitted
    kern = pred.kernel()
    assert kern.ip[3] == ROBOT_OWN
    st, sw, si = kern.buffers()
    start = 3000  # in contact
    own, rem = rings(train, start)
    rng = np.random.default_rng(2)
    out = np.zeros(9)
    moved = 0
    for _ in range(80):
        j = start + int(rng.integers(25, RING - 60))
        r = j + int(rng.integers(1, 40))
        o = int(rng.integers(j, r + 1))
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, o, r, out)
        np.testing.assert_allclose(out, pred.predict_at(train.own, train.view, j, o, r)[0], rtol=1e-9, atol=1e-12)
        moved += not np.allclose(out[6:9], rem[j % RING, 6:9])
    assert moved > 20  # the force is not just held


def test_rows_after_o_and_j_do_not_move_it_and_rows_up_to_o_do(fitted):
    pred, train, _ = fitted
    kern = pred.kernel()
    st, sw, si = kern.buffers()
    start = 3000
    own, rem = rings(train, start)
    rng = np.random.default_rng(4)
    out, out2 = np.zeros(9), np.zeros(9)
    moved = 0
    for _ in range(40):
        j = start + int(rng.integers(40, RING - 80))
        r = j + int(rng.integers(2, 30))
        o = r - 1
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, o, r, out)
        own2, rem2 = own.copy(), rem.copy()
        after_o, after_j = np.arange(o + 1, start + RING) % RING, np.arange(j + 1, start + RING) % RING
        own2[after_o] += rng.normal(scale=5.0, size=(after_o.size, 9))
        rem2[after_j] += rng.normal(scale=5.0, size=(after_j.size, 9))
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own2, rem2, j, o, r, out2)
        np.testing.assert_array_equal(out2, out)
        own3 = own.copy()
        during = np.arange(j + 1, o + 1) % RING
        own3[during, 6:9] = own3[during, 6:9] * 1.1 + 0.2  # the robot's own force during the run: it may see it
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own3, rem, j, o, r, out2)
        moved += not np.array_equal(out2, out)
    assert moved > 10


def test_on_the_validation_part_never_worse_than_hold(fitted):
    pred, _, val = fitted
    j = np.arange(25, len(val) - pred.horizons)
    for h in range(1, pred.horizons + 1):
        got = pred.predict_at(val.own, val.view, j, j + h - 1, j + h)
        err = ((got - val.true[j + h]) ** 2).sum(0)
        hold = ((val.view[j] - val.true[j + h]) ** 2).sum(0)
        assert np.all(err <= hold * (1 + 1e-9) + 1e-30), (h, err / np.maximum(hold, 1e-300))
    # the force: the replica makes it far better than hold at every horizon
    got = pred.predict_at(val.own, val.view, j, j + 9, j + 10)
    assert ((got - val.true[j + 10])[:, 6:9] ** 2).sum() < 0.2 * ((val.view[j] - val.true[j + 10])[:, 6:9] ** 2).sum()


def test_a_silent_half_of_the_validation_part_does_not_veto_a_real_gain():
    rng = np.random.default_rng(0)
    y = np.zeros((400, 2))
    y[:200] = rng.normal(size=(200, 2))  # the second half: no change at all (no contact)
    pred = y + rng.normal(scale=0.1, size=y.shape)
    pred[200:] = rng.normal(scale=0.01, size=(200, 2))  # tiny errors where hold is exact
    assert consistent_gain(pred, y).tolist() == [True, True]
    pred[200:, 1] = rng.normal(scale=1.0, size=200)  # real harm in the silent half: vetoed
    assert consistent_gain(pred, y).tolist() == [True, False]
    lucky = np.zeros_like(y)
    lucky[:200] = y[:200]
    y2 = y.copy()
    y2[200:] = rng.normal(size=(200, 2))  # a gain on one half only, the other half not silent
    assert consistent_gain(lucky, y2).tolist() == [False, False]


def test_outside_the_envelope_the_force_follows_the_replica(fitted):
    pred, train, _ = fitted
    kern = pred.kernel()
    st, sw, si = kern.buffers()
    start = 3000
    own, rem = rings(train, start)
    j, r = start + 290, start + 300  # the force changes here
    rem[(j - 5) % RING, 0] += 1.0  # a remote position far outside anything seen in training
    out = np.zeros(9)
    k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, r - 1, r, out)
    np.testing.assert_array_equal(out[0:6], rem[j % RING, 0:6])  # position and velocity: hold
    own_a, rem_a = train.own[:start + RING].copy(), train.view[:start + RING].copy()
    rem_a[j - 5, 0] += 1.0
    f_hat = replica_features(own_a, rem_a, [j], [r - 1], [r], pred.replica_)[0, 0:3]
    np.testing.assert_allclose(out[6:9], rem_a[j, 6:9] + pred.replica_alpha_[9] * f_hat, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(out, pred.predict_at(own_a, rem_a, j, r - 1, r)[0], rtol=1e-12, atol=1e-12)
    assert pred.replica_alpha_.min() > 0.5 and np.abs(f_hat).max() > 0.05  # the force moved, and it follows


def _runs(mask):
    edges = np.diff(np.r_[0, mask.view(np.int8), 0])
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def test_in_replay_the_boundary_holds_it_to_what_it_may_see():
    train, val, test = lefo.simulate("tapping_max_stiffness_z", seed=0, duration=10.0).split()
    kern = DirectRidge(WindowSpec("robot", 20), horizons=10, own_delay=0).fit(train, val).kernel()
    rng = np.random.default_rng(5)
    for boundary, visible in ((Boundary(), ()), (Boundary(robot=("position", "velocity")), (6, 7, 8))):
        base = replay_run(test, {"robot": kern}, burst_mean=5.0, seed=3, boundary=boundary)
        lost = base.receivers["robot"].concealed
        a, b = _runs(lost)[len(_runs(lost)) // 2]
        human, robot = test.human.copy(), test.robot.copy()
        human[lost] += rng.normal(size=(lost.sum(), 9))  # the lost human rows
        hidden = [f for f in range(9) if f not in visible]
        robot[a:b + 1, hidden] += rng.normal(size=(b + 1 - a, len(hidden)))  # its hidden own features of a run
        moved = replay_run(Trace(test.time, human, robot, name=test.name), {"robot": kern}, burst_mean=5.0, seed=3,
                           boundary=boundary)
        np.testing.assert_array_equal(moved.receivers["robot"].used[:b + 1], base.receivers["robot"].used[:b + 1])
    # what it may see moves it: its own force during the runs, where the boundary shows it
    robot = test.robot.copy()
    robot[lost, 6:9] += 0.5
    moved = replay_run(Trace(test.time, test.human, robot, name=test.name), {"robot": kern}, burst_mean=5.0, seed=3,
                       boundary=boundary)
    assert not np.array_equal(moved.receivers["robot"].used[lost], base.receivers["robot"].used[lost])


# ---- the sender's log: the robot knows which of its own rows it sent ---------------------------
def _log_kernel(pred, marks):
    """The fitted kernel with its sent log marked at ``marks`` (own rows), through ``k_sent``."""
    kern = pred.kernel()
    st, sw, si = kern.buffers()
    k_reset(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
    for t in marks:
        k_sent(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, int(t))
    return kern, st, sw, si


def _expected_display(own, sent, r, o, params):
    """The closed form: the newest own rows sent by r − lag and by r − lag − 1, mixed."""
    near = own[np.flatnonzero(sent[:min(r - params.lag, o) + 1])[-1], 6:9]
    far = own[np.flatnonzero(sent[:min(r - params.lag - 1, o) + 1])[-1], 6:9]
    return (1.0 - params.mix) * near + params.mix * far


def test_the_fit_finds_the_jitter_of_a_link_with_one_or_two_rows_of_delay():
    own, rem1 = synthetic_loop(1)
    _, rem2 = synthetic_loop(2)
    rng = np.random.default_rng(1)
    late = rng.random(N) < 0.3  # 30 % of the rows show the display one row later
    rem = np.where(late[:, None], rem2, rem1)
    p = fit_lag(own, rem, rem, np.arange(30, N - 20), 1, ReplicaParams(grips=()))
    assert p.lag == 1 and 0.2 < p.mix < 0.4, p


def test_with_the_senders_log_the_force_is_the_newest_row_sent_lag_rows_back(fitted):
    pred, train, _ = fitted
    start = 3000
    own, rem = rings(train, start)
    rng = np.random.default_rng(8)
    sent = np.zeros(len(train.own), bool)
    sent[start:start + RING] = rng.random(RING) < 0.2  # re-sends and updates anywhere, not the deadband's
    kern, st, sw, si = _log_kernel(pred, np.flatnonzero(sent))
    assert 0.0 < pred.replica_.mix < 1.0  # the link's jitter: one or two rows
    out = np.zeros(9)
    moved = 0
    for _ in range(60):
        j = start + int(rng.integers(60, RING - 60))
        r = j + int(rng.integers(1, 40))
        o = r - 1
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, o, r, out)
        shown = _expected_display(train.own, sent, r, o, pred.replica_)
        h = min(r - j, pred.horizons)
        expect = rem[j % RING, 6:9] + pred.replica_alpha_[h - 1] * (shown - rem[j % RING, 6:9])
        np.testing.assert_allclose(out[6:9], expect, rtol=0, atol=1e-12)
        f_np = replica_features(train.own, train.view, [j], [o], [r], pred.replica_, sent)[0, 0:3]
        np.testing.assert_allclose(rem[j % RING, 6:9] + f_np, shown, rtol=0, atol=1e-12)
        moved += not np.allclose(out[6:9], rem[j % RING, 6:9])
    assert moved > 20


def test_marks_after_o_do_not_move_it_and_marks_up_to_o_do_and_reset_forgets_them(fitted):
    pred, train, _ = fitted
    start = 3000
    own, rem = rings(train, start)
    rng = np.random.default_rng(9)
    marks = start + np.flatnonzero(rng.random(RING) < 0.1)
    out, out2 = np.zeros(9), np.zeros(9)
    moved = 0
    for _ in range(30):
        j = start + int(rng.integers(60, RING - 60))
        r = j + int(rng.integers(3, 40))
        o = r - 2
        kern, st, sw, si = _log_kernel(pred, marks[marks <= o])
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, o, r, out)
        later = np.arange(o + 1, start + RING)
        for t in later:  # the sender sends after o: not yet visible
            k_sent(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, int(t))
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, o, r, out2)
        np.testing.assert_array_equal(out2, out)
        kern, st, sw, si = _log_kernel(pred, np.r_[marks[marks <= o], np.arange(j + 1, o + 1)])
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, o, r, out2)
        moved += not np.array_equal(out2, out)  # a row sent during the run, which it knows of
    assert moved > 10
    # k_reset: a new stream has no log, and the replica copies the deadband again
    k_reset(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
    j, r = start + 300, start + 320
    k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, j, r - 1, r, out)
    np.testing.assert_allclose(out, pred.predict_at(train.own, train.view, j, r - 1, r)[0], rtol=1e-9, atol=1e-12)


def test_in_the_closed_loop_the_robots_force_is_the_replica_of_what_it_sent(fitted):
    """The loop marks every backward data packet (update or re-send): on every robot-concealed row
    the force equals the closed form from the run's own arrays, guarded, re-sends included."""
    pred, _, _ = fitted
    kern = pred.kernel()
    transport = TransportConfig.parse("ack:keepalive_ms=1")
    res = sim_run(get_scenario("tapping_max_stiffness_z"), 1, 6.0, link=lossy_link("gilbert_elliott", 0.1, 20.0),
                  transport=transport, kernels={"robot": kern, "human": hold_kernel("human")})
    robot, used = res.trace.robot, res.used_robot
    current = res.state_forward == CURRENT
    sent = res.sent_backward
    resent = np.flatnonzero(res.kind_backward == 2)
    n = len(robot)
    last_current = np.maximum.accumulate(np.where(current, np.arange(n), -1))
    env = kern.fp[:36]
    H = pred.horizons
    checked = 0
    for r in np.flatnonzero(~current):
        j = last_current[r]
        if j < 25 or r - j >= MAX_HORIZON:
            continue
        base = used[j, 6:9]
        shown = _expected_display(robot, sent, r, r - 1, pred.replica_)
        f = base + pred.replica_alpha_[min(r - j, H) - 1] * (shown - base)
        f = base + np.clip(f - base, env[6:9], env[15:18])
        f = np.clip(f, np.minimum(env[24:27], base), np.maximum(env[33:36], base))
        np.testing.assert_allclose(used[r, 6:9], f, rtol=0, atol=1e-12)
        checked += 1
    assert checked > 300 and resent.size > 10  # many concealed rows, and re-sends among the sends


def test_a_streaming_receiver_told_what_was_sent_follows_the_same_closed_form(fitted):
    pred, train, _ = fitted
    rng = np.random.default_rng(11)
    start, n = 2900, 400
    sent = np.zeros(len(train.own), bool)
    sent[start:start + n] = rng.random(n) < 0.25
    lost = np.zeros(n, bool)
    lost[200:240] = True  # one run of 40 rows, in contact
    told, blind = (StreamingPredictor.from_kernel(pred.kernel()) for _ in range(2))
    moved = 0
    for i in range(n):
        t = start + i
        for sp in (told, blind):
            sp.push_own(train.own[t])
            if not lost[i]:
                sp.push_remote(train.view[t])
        if sent[t]:
            told.mark_sent()
        got, other = told.commit().copy(), blind.commit().copy()
        if lost[i]:
            j = start + 199
            h = min(t - j, pred.horizons)
            shown = _expected_display(train.own, sent, t, t, pred.replica_)
            expect = train.view[j, 6:9] + pred.replica_alpha_[h - 1] * (shown - train.view[j, 6:9])
            np.testing.assert_allclose(got[6:9], expect, rtol=0, atol=1e-12)
            moved += not np.allclose(got[6:9], other[6:9])
    assert moved > 20  # the log changed what the receiver shows
    with pytest.raises(ConfigError, match="push_own"):
        StreamingPredictor.from_kernel(pred.kernel()).mark_sent()


def test_the_reference_receiver_told_what_was_sent_follows_the_same_closed_form(fitted):
    # lefo.conceal.pydriver.receive (the kernels' benchmark's driver) with the sender's log: k_sent
    # after each sent row's tick, so a row concealed at t reads the marks up to t − 1.
    pred, train, _ = fitted
    rng = np.random.default_rng(12)
    start, n = 2900, 400
    own, view = train.own[start:start + n], train.view[start:start + n]
    sent = rng.random(n) < 0.25
    lost = np.zeros(n, bool)
    lost[200:240] = True
    used = receive(pred.kernel(), own, view, lost, robot_sees_own=True, sent=sent)
    blind = receive(pred.kernel(), own, view, lost, robot_sees_own=True)
    for t in range(200, 240):
        h = min(t - 199, pred.horizons)
        shown = _expected_display(own, sent, t, t - 1, pred.replica_)
        expect = view[199, 6:9] + pred.replica_alpha_[h - 1] * (shown - view[199, 6:9])
        np.testing.assert_allclose(used[t, 6:9], expect, rtol=0, atol=1e-12)
    assert not np.allclose(used[200:240, 6:9], blind[200:240, 6:9])
    with pytest.raises(ConfigError, match="one flag per row"):
        receive(pred.kernel(), own, view, lost, sent=sent[:-1])


@pytest.mark.parametrize("case", ["robot, fitted replica", "robot, arm response", "human", "robot, no own rows"])
def test_the_fits_horizon_features_are_features_at_bit_for_bit(fitted, case):
    """The fit builds what does not depend on the horizon once (HorizonFeatures); each horizon's
    features must be exactly what features_at computes for it."""
    pred, train, _ = fitted
    if case == "robot, arm response":
        pred = DirectRidge(WindowSpec("robot", 20), horizons=10, arm_grip=0.5)
    elif case == "robot, no own rows":
        pred = DirectRidge(WindowSpec("robot", 20), horizons=10, own_rows=False)
    part = train
    if case == "human":
        pred = DirectRidge(WindowSpec("human", 20), horizons=10)
        ref = closed_loop_run("tapping_max_stiffness_z", None, seed=0, duration=10.0, loss="none",
                              transport=TransportConfig.parse("ack:keepalive_ms=1"))
        part = loop_parts(ref, "human")[0]
    j = part.anchors(20, pred.horizons)[::7]
    feats = HorizonFeatures.of_part(pred, part, j)
    for h in range(1, pred.horizons + 1):
        r = j + h
        o = np.maximum(r - pred.own_delay, j) if pred.side == "human" or pred.own_rows else j
        x, y = feats.at(h)
        want = features_at(part.own, part.view, j, o, r, 20, pred.offsets, pred.replica_)
        assert x.shape == want.shape and np.array_equal(x, want), h
        assert np.array_equal(y, part.true[r] - part.view[j])


@pytest.mark.parametrize("side, own_delay", [("robot", None), ("human", 1), ("human", 0)])
def test_predictions_at_every_horizon_are_predict_at_bit_for_bit(fitted, side, own_delay):
    """The blended methods' fits read every horizon at the same anchors (predict_horizons); it
    must give what predict_at gives for each horizon, with the receiver's own rows."""
    pred, part, val = fitted
    if side == "human":
        ref = closed_loop_run("tapping_max_stiffness_z", None, seed=0, duration=10.0, loss="none",
                              transport=TransportConfig.parse("ack:keepalive_ms=1"))
        part, val = loop_parts(ref, "human")
        pred = DirectRidge(WindowSpec("human", 20), horizons=10).fit_parts(part, val)
    delay = pred.own_delay if own_delay is None else own_delay
    j = np.concatenate([[5], part.anchors(20, pred.horizons)[::11]])  # one anchor without a full window: hold
    at = pred.predict_horizons(part.own, part.view, j, own_delay=own_delay)
    moved = 0
    for h in range(1, pred.horizons + 1):
        o = np.maximum(j + h - delay, j) if side == "human" or pred.own_rows else j
        want = pred.predict_at(part.own, part.view, j, o, j + h)
        got = at(h)
        assert np.array_equal(got, want), h
        moved += int(np.sum(got != part.view[j]))
    assert moved > 100
