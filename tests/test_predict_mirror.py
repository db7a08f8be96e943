"""mirror: the replica of the robot side against the simulator's own rows (exact in free air and,
once the faces are seen, in contact), the information boundary, and the gates to hold."""

import numpy as np
import pytest

from lefo import registry
from lefo.conceal import k_behind, k_mirror, k_mirror_fit
from lefo.conceal.kernel import MIRROR, RING, k_link, k_observe, k_predict, k_reset, k_sent
from lefo.conceal.loop import DEFAULT_TRANSPORT, closed_loop_run
from lefo.errors import ConfigError
from lefo.network.channel import ChannelConfig
from lefo.network.transport import TransportConfig
from lefo.predictors.mirror import JITTER_WEIGHTS, MirrorModel
from lefo.predictors.receiver import ReceiverPart, loop_parts
from lefo.sim import LinkParams, get_scenario
from lefo.sim.runner import run
from lefo.windows import WindowSpec

from _conceal_driver import conceal_past

H = 8
#: One tick each way, no jitter: the robot holds the human's sent row from the next tick on.
STEADY = LinkParams(forward=ChannelConfig(delay_ms=1.0), backward=ChannelConfig(delay_ms=1.0))


@pytest.fixture(scope="module")
def parts():
    """The training and validation parts of a loss-free loop over the default link."""
    return loop_parts(closed_loop_run("tapping_max_stiffness_z", None, seed=0, loss="none"), "human")


@pytest.fixture(scope="module")
def fitted(parts):
    return MirrorModel(WindowSpec("human", 20), horizons=H).fit_parts(*parts)


def replica(model, dataset, lag=1, duration=4.0):
    """The replica's robot rows over a jitter-free, loss-free loop, with the simulator's material
    (k 1200 N/m, μs 1.0, μd 0.7), against the robot's rows."""
    res = run(get_scenario(dataset), 3, duration, link=STEADY, transport=DEFAULT_TRANSPORT)
    ip, fp = model._pack(lag, 1200.0, 8.0, 1.0, 0.7)  # no jitter weight: the link has none
    rows = np.zeros_like(res.trace.robot)
    regime = np.zeros(len(rows), dtype=np.int64)
    k_mirror_fit.mirror_trace(ip, fp, model._state(), res.trace.human, res.used_human, rows, regime)
    return rows, regime, res


def test_free_air_replica_is_exact(fitted):
    rows, regime, res = replica(fitted, "horizontal_movement_fast")
    robot, own = res.trace.robot, res.trace.human
    np.testing.assert_array_equal(rows, robot)  # position, 15 ms velocity, zero force: bit for bit
    assert np.all(regime == 0)  # no face seen
    # the deadband's copy matters: the hand's own position one tick back is off by whole quanta
    plain = np.abs(own[np.maximum(np.arange(len(own)) - 1, 0), 0:3] - robot[:, 0:3]).max()
    assert plain >= 6e-5
    wrong_lag, _, _ = replica(fitted, "horizontal_movement_fast", lag=2)
    assert np.abs(wrong_lag[:, 0:3] - robot[:, 0:3]).max() > 1e-4


def test_contact_replica_is_exact_once_the_table_is_seen(fitted):
    rows, regime, res = replica(fitted, "tapping_max_stiffness_z")
    robot = res.trace.robot
    first = np.flatnonzero(np.linalg.norm(robot[:, 6:9], axis=1) > 0.2)[0]
    np.testing.assert_allclose(rows[first + 500:], robot[first + 500:], rtol=0, atol=1e-9)
    assert (regime[first + 500:] == 2).any() and (regime[first + 500:] == 1).any()
    touching = res.constraints[first + 500:] > 0
    np.testing.assert_array_equal(regime[first + 500:] == 2, touching)


def test_two_faces_of_a_block_are_learned_and_the_table_top_cut_back(fitted):
    rows, _, res = replica(fitted, "tapping_max_stiffness_yz")
    robot = res.trace.robot
    assert np.abs(rows[:2000] - robot[:2000]).max() > 1e-3  # before the wall is seen: the top swallows it
    np.testing.assert_allclose(rows[3000:], robot[3000:], rtol=0, atol=1e-9)
    wall = res.constraints[3000:] > 0
    assert np.abs(robot[3000:, 7][wall]).max() > 1.0  # the wall (normal y) is pressed in that stretch


def run_to(kern, own_rows, rem_rows, j):
    """A receiver that got every row up to j (own rows ≤ j − 1 when row j arrived)."""
    st, sw, si = kern.buffers()
    own, rem = np.zeros((RING, 9)), np.zeros((RING, 9))
    args = (kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
    k_reset(*args)
    for t in range(j + 1):
        own[t % RING], rem[t % RING] = own_rows[t], rem_rows[t]
        k_observe(*args, own, rem, t, max(t - 1, 0))
    return st, own, rem


def test_nothing_beyond_own_o_and_remote_j_is_read(fitted):
    res = run(get_scenario("tapping_max_stiffness_z"), 5, 3.0, transport=DEFAULT_TRANSPORT)
    own_rows, rem_rows = res.trace.human, res.used_human
    kern = fitted.kernel()
    rng = np.random.default_rng(1)
    moved = 0
    for j in (900, 1400, 2100):
        st0, own, rem = run_to(kern, own_rows, rem_rows, j)
        outs = [conceal_past(kern, st0, own, rem, own_rows, rem_rows, j, rng, noisy) for noisy in (False, True)]
        np.testing.assert_array_equal(outs[0], outs[1])
        moved += np.any(outs[0] != rem_rows[j])
    assert moved == 3  # it does conceal (not hold) in these runs


def test_unrelated_truth_gates_to_hold():
    ref = closed_loop_run("horizontal_movement_fast", None, seed=0, duration=3.0, loss="none")
    train, val = loop_parts(ref, "human")
    rng = np.random.default_rng(0)
    noisy = [ReceiverPart("human", p.own, p.view, p.view + rng.normal(scale=0.01, size=p.view.shape)) for p in (train, val)]
    model = MirrorModel(WindowSpec("human", 20), horizons=H).fit_parts(*noisy)
    bm, bd = model.beta_
    assert np.all(bm == 0.0)
    kern = model.kernel()
    st, own, rem = run_to(kern, ref.trace.human, ref.receivers["human"].used, 2000)
    out = np.zeros(9)
    for r in range(2001, 2020):
        own[(r - 1) % RING] = ref.trace.human[r - 1]
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, *kern.buffers()[1:], own, rem, 2000, r - 1, r, out)
        np.testing.assert_array_equal(out, rem[2000 % RING])


def test_fitted_parameters_and_blend(fitted):
    # the default link's latency is 1 ms + U(0, 1 ms): half the operator's updates reach the robot
    # one row later, so the goal is the row one back and the row two back, half each
    assert (fitted.lag_, fitted.jitter_) == (1, 0.5)
    assert fitted.k_ == pytest.approx(1200.0, rel=0.01)  # the material, by least squares on the replica
    bm, bd = fitted.beta_
    assert np.all((bm >= 0) & (bd >= 0) & (bm + bd <= 1 + 1e-12))
    assert bm[2, 2:, 8].mean() > 0.8  # in contact the replica carries the normal force
    assert bm[1, 2:, 2].mean() > 0.8  # free: the replica carries the height


def test_the_lag_and_its_jitter_weight_are_fitted_together(fitted, parts):
    """With the default link's jitter the goal is lag 1, weight ½ (above), which a lag fitted first
    without the weight misses: lag 2 is nearer than lag 1 alone, and no weight of the row after it
    beats weight 0, so one after the other gave lag 2, weight 0. Over a link without jitter (one
    tick each way) the goal is the row one back alone: lag 1, weight 0."""
    train = parts[0]
    ok = train.continuous_rows(20)

    def err(lag, w):  # the fit's criterion: the replica's squared position error on the training part
        return fitted._position_error(train, ok, *fitted._pack(lag, 0.0, np.inf, fitted.mu_s_, fitted.mu_d_, jitter=w))

    assert err(2, 0.0) < err(1, 0.0)
    assert all(err(2, 0.0) <= err(2, w) for w in JITTER_WEIGHTS)
    assert err(1, 0.5) < 0.8 * err(2, 0.0)
    ref = closed_loop_run("tapping_max_stiffness_z", None, seed=0, duration=3.0, loss="none", link=STEADY)
    model = MirrorModel(WindowSpec("human", 20), horizons=H).fit_parts(*loop_parts(ref, "human"))
    assert (model.lag_, model.jitter_) == (1, 0.0)


def test_closed_loop_free_air_far_below_hold(fitted):
    ref = closed_loop_run("horizontal_movement_fast", None, seed=0, duration=4.0, loss="none")
    kern = MirrorModel(WindowSpec("human", 20), horizons=H).fit_parts(*loop_parts(ref, "human")).kernel()
    assert kern.kind == MIRROR
    errs = []
    for k in (kern, None):
        lr = closed_loop_run("horizontal_movement_fast", {"human": k} if k else None, seed=2, duration=4.0,
                             loss="gilbert_elliott", loss_rate=0.1, burst_mean=5.0)
        rec = lr.receivers["human"]
        rows = rec.concealed & rec.scored
        errs.append(((rec.used - rec.true)[rows, 0:3] ** 2).sum())
    assert errs[0] < 0.05 ** 2 * errs[1]


def test_robot_side_and_unknown_parameters_are_refused():
    with pytest.raises(ConfigError, match="human side only"):
        MirrorModel(WindowSpec("robot", 20))
    with pytest.raises(ConfigError, match="unknown parameters"):
        MirrorModel(WindowSpec("human", 20), stiffness=3)
    assert registry.get("mirror").sides == ("human",)


def test_while_the_robot_is_behind_it_leans_to_hold_by_the_chance_it_still_is(fitted):
    """k_link's word: the concealed force is hold + (1 − p)(blend − hold), p = exp(−(r − s)/m), m
    the mean length of the behind episodes seen, from a prior of 10 slots (weight 2); position and
    velocity stay the blend's."""
    res = run(get_scenario("tapping_max_stiffness_z"), 5, 3.0, transport=DEFAULT_TRANSPORT)
    own_rows, rem_rows = res.trace.human, res.used_human
    kern = fitted.kernel()
    j = 900 + int(np.argmax(np.linalg.norm(rem_rows[900:2500, 6:9], axis=1) > 1.0))  # in contact
    st0, own, rem = run_to(kern, own_rows, rem_rows, j)
    hold = rem_rows[j]

    def conceal(st, r):
        out = np.zeros(9)
        k_predict(kern.kind, kern.ip, kern.fp, kern.wp, st, *kern.buffers()[1:], own, rem, j, r - 1, r, out)
        return out

    for r in (j + 3, j + 12):
        free = conceal(st0.copy(), r)
        assert np.abs(free - hold).max() > 1e-6
        st = st0.copy()
        k_link(kern.kind, kern.ip, kern.fp, kern.wp, st, *kern.buffers()[1:], 1, j - 2, -1)  # behind since slot j − 2
        keep = np.r_[np.ones(6), np.full(3, 1.0 - np.exp(-(r - (j - 2)) / k_behind.BEHIND_PRIOR))]
        assert np.abs(free[6:9] - hold[6:9]).max() > 1e-6
        np.testing.assert_allclose(conceal(st, r), hold + keep * (free - hold), rtol=0, atol=1e-12)
        st = st0.copy()  # one episode of 40 slots seen: m = (10 · 2 + 40) / 3 = 20
        for behind, slot in ((1, j - 100), (0, j - 60), (1, j - 2)):
            k_link(kern.kind, kern.ip, kern.fp, kern.wp, st, *kern.buffers()[1:], behind, slot, -1)
        keep = np.r_[np.ones(6), np.full(3, 1.0 - np.exp(-(r - (j - 2)) / 20.0))]
        np.testing.assert_allclose(conceal(st, r), hold + keep * (free - hold), rtol=0, atol=1e-12)
        st = st0.copy()  # caught up: the blend again
        for behind, slot in ((1, j - 30), (0, j - 1)):
            k_link(kern.kind, kern.ip, kern.fp, kern.wp, st, *kern.buffers()[1:], behind, slot, -1)
        np.testing.assert_array_equal(conceal(st, r), free)


def test_with_the_senders_log_the_replica_follows_the_transports_re_sends(fitted):
    """The ``refresh`` transport re-sends the current row after 5 ms of silence, which a copy of the
    deadband cannot know; told what was sent (``k_sent``, as the closed loop does), the free-air
    replica is exact bit for bit again."""
    res = run(get_scenario("horizontal_movement_slow"), 3, 2.0, link=STEADY,
              transport=TransportConfig.parse("refresh:refresh_ms=5"))
    own, robot = res.trace.human, res.trace.robot
    assert (res.kind_forward == 2).sum() > 20  # re-sends happened
    ip, fp = fitted._pack(1, 1200.0, 8.0, 1.0, 0.7)
    rows = {}
    for told in (False, True):
        st = fitted._state()
        k_mirror.mirror_reset(ip, fp, st)
        c = np.zeros(9)
        out = np.zeros_like(robot)
        for j in range(len(own)):
            if told and j > 0 and res.sent_forward[j - 1]:
                k_sent(MIRROR, ip, fp, np.zeros(1, np.float32), st, np.zeros(1, np.float32), np.zeros(1, np.int64), j - 1)
            k_mirror.mirror_observe(ip, fp, st, own, res.used_human, j, max(j - 1, 0))
            k_mirror.mirror_render(ip, fp, st, j, c)
            out[j] = c
        rows[told] = out
    np.testing.assert_array_equal(rows[True], robot)
    assert np.abs(rows[False][:, 0:3] - robot[:, 0:3]).max() > 1e-5  # the copy missed the re-sends


def test_a_regime_validation_barely_saw_takes_the_weights_of_all_the_horizons_rows():
    # _blend's routing with a known answer: every anchor's true change is half the replica's and
    # the ridge predicts hold, so the fit on any rows is βm = 0.5, βd = 0. The free regime (1) has
    # fewer than MIN_ROWS anchors: it takes that pooled fit (it had been the ridge alone: 0, 1),
    # while regime 0 (no face seen, the replica has no environment) keeps the ridge alone.
    from lefo.predictors import mirror as mirror_mod

    class Hold:  # the ridge's prediction at every horizon: the held row
        def predict_horizons(self, own, view, j, own_delay=None):
            return lambda h: view[j]

    model = MirrorModel(WindowSpec("human", 20), horizons=H)
    model.direct_ = Hold()
    rng = np.random.default_rng(3)
    m, n = 300, 400
    view = rng.normal(size=(n, 9))
    j = np.arange(m)
    pred = view[j][:, None, :] + rng.normal(size=(m, H, 9))
    true = np.zeros((n, 9))
    regime = np.full((m, H), 2, dtype=np.int64)
    regime[:mirror_mod.MIN_ROWS - 1] = 1  # one anchor short, at every horizon
    regime[-3:] = 0
    for h in range(1, H + 1):  # each horizon its own anchors' truth: true[j + h] = hold + 0.5 Δ̂
        true_h = view[j] + 0.5 * (pred[:, h - 1] - view[j])
        bm, bd = model._blend(np.zeros((n, 9)), view, _with_rows(true, j + h, true_h), j, pred, regime)
        np.testing.assert_allclose(bm[1:, h - 1], 0.5, atol=1e-12)
        np.testing.assert_allclose(bd[1:, h - 1], 0.0, atol=1e-12)
        np.testing.assert_array_equal(bm[0, h - 1], 0.0)
        np.testing.assert_array_equal(bd[0, h - 1], 1.0)


def _with_rows(a, rows, values):
    out = a.copy()
    out[rows] = values
    return out
