"""The operator side's suspect rows: a receiver current on the robot's stream whose replica says the
robot's deadband fired in a slot not heard yet shows its concealment instead of the held row
(:func:`lefo.conceal.k_mirror.mirror_suspect`, through :func:`lefo.conceal.kernel.k_suspect`).

Checked against what the loop itself did (the channel's schedule, the packet kinds): where the row
was shown concealed, the robot's packet of the slot before was unheard and no update had arrived;
most of those slots did carry an update, and what was shown is nearer the robot's force than the
held row; off (``suspect=0``) the receiver shows the held row on every current row, as before."""

import numpy as np
import pytest

from lefo.conceal import k_mirror
from lefo.conceal.kernel import MIRROR, RING, k_link, k_observe, k_reset, k_sent, k_suspect
from lefo.conceal.loop import DEFAULT_TRANSPORT, closed_loop_run, lossy_link
from lefo.network.transport import CURRENT, DATA
from lefo.predictors.mirror import MirrorModel
from lefo.predictors.receiver import loop_parts
from lefo.sim import get_scenario
from lefo.sim.runner import run
from lefo.windows import WindowSpec

H = 8


@pytest.fixture(scope="module")
def mirror():
    ref = closed_loop_run("tapping_max_stiffness_z", None, seed=0, duration=3.0, loss="none")
    return MirrorModel(WindowSpec("human", 20), horizons=H).fit_parts(*loop_parts(ref, "human"))


def _loss_free(kernel):
    return run(get_scenario("tapping_max_stiffness_z"), 3, 3.0, link=lossy_link("none", 0.0),
               transport=DEFAULT_TRANSPORT, kernels={"human": kernel})


def _newest_heard(arrival: np.ndarray, kinds: np.ndarray, n: int) -> np.ndarray:
    """The newest backward slot heard by each tick (−1 before the first)."""
    at = np.full(n, -1, dtype=np.int64)
    for s in np.flatnonzero((arrival >= 0) & (arrival < n) & (kinds[:arrival.size] != 0)):
        at[arrival[s]] = max(at[arrival[s]], s)
    return np.maximum.accumulate(at)


def _shown_concealed(res) -> np.ndarray:
    held = res.trace.robot[np.maximum(res.held_backward, 0)]
    shown = (res.state_backward == CURRENT) & np.any(res.used_human != held, axis=1)
    shown[:50] = False  # before the first arrivals the receiver holds the device's first position
    return shown


def test_a_suspect_row_is_one_whose_update_is_unheard_and_it_is_nearer_the_robot(mirror):
    res = _loss_free(mirror.kernel())
    n = len(res.trace)
    shown = _shown_concealed(res)
    t = np.flatnonzero(shown)
    assert t.size >= 20, t.size  # tapping at 64 µm resolution: the force crosses its deadband often
    heard = _newest_heard(res.schedules.backward_arrival, res.kind_backward, n)
    assert np.all(heard[t] == t - 2)  # the slot before unheard, the one before that heard
    assert np.all(res.held_backward[t] == res.held_backward[t - 1])  # no update arrived at t
    # most such slots did carry an update (measured: 65 of 93; the rest are an update the robot sent
    # a tick later), and what was shown is nearer the robot's force at t than the held row, both
    # where the slot carried one and where it did not (measured: 0.055 against 0.29 N, 0.030 against 0.27 N)
    update = res.kind_backward[t - 1] == DATA
    assert update.mean() >= 0.5
    robot, held = res.trace.robot, res.trace.robot[np.maximum(res.held_backward, 0)]
    for rows in (t[update], t[~update]):
        err_shown = np.sqrt(np.mean(np.sum((res.used_human[rows, 6:9] - robot[rows, 6:9]) ** 2, axis=1)))
        err_held = np.sqrt(np.mean(np.sum((held[rows, 6:9] - robot[rows, 6:9]) ** 2, axis=1)))
        assert err_shown < 0.5 * err_held, (err_shown, err_held)


def test_off_the_receiver_shows_the_held_row_on_every_current_row(mirror):
    mirror.params["suspect"] = 0.0
    try:
        res = _loss_free(mirror.kernel())
    finally:
        mirror.params["suspect"] = 1.0
    assert not _shown_concealed(res).any()


def _replayed(kern, res, heard, until, behind_from=None):
    """The operator receiver's calls of the loop replayed in Python on a loss-free run's arrays up to
    tick ``until``: the ticks where ``k_suspect`` fired (told the robot is behind from tick
    ``behind_from`` on, if given)."""
    st, sw, si = kern.buffers()
    k_reset(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
    own, rem, out = np.zeros((RING, 9)), np.zeros((RING, 9)), np.zeros(9)
    human, held = res.trace.human, res.trace.robot[np.maximum(res.held_backward, 0)]
    fired = []
    for t in range(until + 1):
        behind = int(behind_from is not None and t >= behind_from)
        k_link(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, behind, heard[t], -1)
        rem[t % RING] = held[t]
        k_observe(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, t, t - 1)
        if k_suspect(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, t, out):
            fired.append(t)
        own[t % RING] = human[t]
        if res.sent_forward[t]:
            k_sent(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, t)
    return np.array(fired, dtype=np.int64)


def test_the_loops_suspect_rows_replayed_and_none_while_the_robot_is_behind(mirror):
    kern = mirror.kernel()
    res = _loss_free(kern)
    n = len(res.trace)
    heard = _newest_heard(res.schedules.backward_arrival, res.kind_backward, n)
    t = np.flatnonzero(_shown_concealed(res))
    end = int(t[5])
    got = _replayed(kern, res, heard, end)
    assert np.array_equal(got[got >= 50], t[t <= end])  # the compiled loop's decisions, tick for tick
    # told that the robot's receiver is behind on the operator's stream from just before: none
    assert _replayed(kern, res, heard, end, behind_from=end - 1)[-1] < end - 1


def test_no_suspect_row_before_any_face(mirror):
    kern = mirror.kernel()
    assert kern.kind == MIRROR
    st, sw, si = kern.buffers()
    k_reset(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si)
    own, rem, out = np.zeros((RING, 9)), np.zeros((RING, 9)), np.zeros(9)
    t = 100
    st[k_mirror._BEHIND + 1] = t - 2  # the slot before unheard, the robot not behind: but no face seen
    assert not k_suspect(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, t, out)
