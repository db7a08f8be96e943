"""The information each player may see (the Stackelberg asymmetry) and the rollout."""

import numpy as np
import pytest

from lefo.errors import ConfigError, DataError
from lefo.predictors.base import Predictor
from lefo.trace import Trace
from lefo.windows import WindowSpec


def arrays(n=40, seed=1):
    rng = np.random.default_rng(seed)
    return rng.normal(size=(n, 9)).cumsum(0), rng.normal(size=(n, 9)).cumsum(0)


@pytest.mark.parametrize("side, sees_next", [("human", True), ("human", False), ("robot", True)])
def test_no_sample_from_beyond_what_a_player_may_see(side, sees_next):
    spec = WindowSpec(side, window=5, leader_sees_next=sees_next)
    h, r = arrays()
    base = spec.build(h, r)
    t = 20
    row = int(np.flatnonzero(base.index == t)[0])
    own_limit = t + 1 if spec.sees_own_next else t  # rows the player may see: < limit
    # Perturb everything the player may not see: its prediction inputs must not change.
    h2, r2 = h.copy(), r.copy()
    h2[own_limit:] += 100.0
    r2[t:] += 100.0
    w2 = spec.build(h2, r2)
    np.testing.assert_array_equal(w2.human[row], base.human[row])
    np.testing.assert_array_equal(w2.robot[row], base.robot[row])
    # ... and perturbing the newest allowed sample of each side does change them.
    h3, r3 = h.copy(), r.copy()
    h3[own_limit - 1] += 1.0
    r3[t - 1] += 1.0
    w3 = spec.build(h3, r3)
    assert not np.array_equal(w3.human[row], base.human[row])
    assert not np.array_equal(w3.robot[row], base.robot[row])


def test_targets_and_last_target():
    h, r = arrays()
    win = WindowSpec("human", window=4).build(h, r)
    np.testing.assert_array_equal(win.target, r[4:])
    np.testing.assert_array_equal(win.last_target, r[3:-1])
    np.testing.assert_array_equal(win.human[:, -1], h[4:])  # the leader's own next move
    rwin = WindowSpec("robot", window=4).build(h, r)
    np.testing.assert_array_equal(rwin.target, h[4:])
    np.testing.assert_array_equal(rwin.human[:, -1], h[3:-1])
    assert WindowSpec("robot", 10).input_dim == 180


def test_bad_specs_and_short_traces():
    with pytest.raises(ConfigError, match="side must be one of"):
        WindowSpec("remote")
    with pytest.raises(ConfigError, match="window must be an integer"):
        WindowSpec("human", window=0)
    h, r = arrays(5)
    with pytest.raises(DataError, match="too short for a window of 10"):
        WindowSpec("human", 10).build(h, r)


class _Linear(Predictor):
    """Predicts a fixed linear function of the target window: lets the rollout be checked by hand."""

    name = "lin"

    def fit(self, train, val=None):
        return self

    def predict_batch(self, hw, rw):
        tw = rw if self.spec.target_side == "robot" else hw
        return 0.5 * tw[:, -1] + 0.25 * tw[:, -2] + 0.01 * (hw[:, -1] if self.spec.target_side == "robot" else rw[:, -1])


@pytest.mark.parametrize("side", ["human", "robot"])
def test_rollout_equals_a_step_by_step_loop(side):
    h, r = arrays(30)
    tr = Trace(np.arange(30) / 1000.0, h, r)
    p = _Linear(WindowSpec(side, window=3))
    horizon = 4
    got = p.predict_series(tr, horizon)
    target = h if side == "robot" else r  # the robot side predicts the human, and vice versa
    own = h if side == "human" else r
    for t in range(3 + horizon - 1, 30):
        c = t - horizon
        seq = list(target[: c + 1])
        for j in range(c + 1, t + 1):
            own_now = own[j] if p.spec.sees_own_next else own[j - 1]
            seq.append(0.5 * seq[j - 1] + 0.25 * seq[j - 2] + 0.01 * own_now)
        np.testing.assert_allclose(got[t], seq[t], rtol=1e-12, atol=1e-12)
    assert np.isnan(got[: 3 + horizon - 1]).all()
