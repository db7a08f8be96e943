"""Baselines: hold, extrapolation, constant-velocity Kalman and VAR against known answers."""

from __future__ import annotations

import numpy as np
import pytest

from lefo.errors import ConfigError, DataError
from lefo.features import OTHER_SIDE
from lefo import registry
from lefo.predictors import HoldLast, KalmanCV, LinearExtrapolation, VARPredictor
from lefo.predictors.baselines import extrapolation_weights
from lefo.trace import Trace
from lefo.windows import WindowSpec


def make_trace(human: np.ndarray, robot: np.ndarray, name: str = "synthetic") -> Trace:
    return Trace(time=np.arange(len(human)) / 1000.0, human=human, robot=robot, name=name)


def ramps(n: int, seed: int = 0) -> np.ndarray:
    """(n, 9) exact lines a + b t with a different offset and slope per feature."""
    rng = np.random.default_rng(seed)
    t = np.arange(n, dtype=np.float64)[:, None]
    return rng.uniform(-1, 1, 9) + rng.uniform(-0.01, 0.01, 9) * t


def random_walk(n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.standard_normal((n, 9)), axis=0) * 0.01 + 0.002 * rng.standard_normal((n, 9))


@pytest.mark.parametrize("side", ["human", "robot"])
def test_hold_exact_on_constant(side: str) -> None:
    const = np.tile(np.linspace(-1, 1, 9), (200, 1))
    other = random_walk(200, 1)
    tr = make_trace(other, const) if side == "human" else make_trace(const, other)
    out = HoldLast(WindowSpec(side)).fit(tr).predict_series(tr)
    assert np.isnan(out[:10]).all()
    assert np.array_equal(out[10:], const[10:])


@pytest.mark.parametrize("horizon", [1, 3, 12])
@pytest.mark.parametrize("side", ["human", "robot"])
def test_hold_at_horizon_is_the_sample_h_steps_back(side: str, horizon: int) -> None:
    tr = make_trace(random_walk(300, 2), random_walk(300, 3))
    target = tr.side("robot" if side == "human" else "human")
    out = HoldLast(WindowSpec(side)).fit(tr).predict_series(tr, horizon=horizon)
    first = 10 + horizon - 1
    assert np.isnan(out[:first]).all()
    assert np.array_equal(out[first:], target[first - horizon:len(tr) - horizon])


def test_extrapolation_weights_closed_form() -> None:
    assert np.array_equal(extrapolation_weights(2), [-1.0, 2.0])  # 2 s[t-1] − s[t-2]
    # LS line through 3 points, at the next time: (−2/3, 1/3, 4/3)
    assert extrapolation_weights(3) == pytest.approx([-2 / 3, 1 / 3, 4 / 3])
    for n in range(2, 11):
        w = extrapolation_weights(n)
        assert w.sum() == pytest.approx(1.0)  # exact on constants
        assert w @ np.arange(n) == pytest.approx(n)  # exact on lines


@pytest.mark.parametrize("fit_window", [2, 5, 10])
@pytest.mark.parametrize("horizon", [1, 4])
def test_extrapolation_exact_on_lines(fit_window: int, horizon: int) -> None:
    line = ramps(200)
    tr = make_trace(line, random_walk(200, 4))
    out = LinearExtrapolation(WindowSpec("robot"), fit_window=fit_window).fit(tr).predict_series(tr, horizon)
    assert np.allclose(out[10 + horizon - 1:], line[10 + horizon - 1:], rtol=0, atol=1e-12)


def test_two_point_rule_error_on_a_parabola() -> None:
    # s = t²: 2 (t-1)² − (t-2)² = t² − 2, an error of exactly −2 (the second difference)
    t = np.arange(100, dtype=np.float64)
    par = np.tile((t**2)[:, None], (1, 9))
    tr = make_trace(par, par)
    out = LinearExtrapolation(WindowSpec("human")).fit(tr).predict_series(tr)
    assert np.array_equal(out[10:] - par[10:], np.full((90, 9), -2.0))


def kalman_reference(series: np.ndarray, lam: float) -> float:
    """Scalar textbook constant-velocity KF over one window (r = 1, q = lam): the next value."""
    F = np.array([[1.0, 1.0], [0.0, 1.0]])
    H = np.array([[1.0, 0.0]])
    Q = lam * np.array([[1 / 3, 1 / 2], [1 / 2, 1.0]])
    R = np.array([[1.0]])
    x = np.array([series[1], series[1] - series[0]])
    P = np.array([[1.0, 1.0], [1.0, 2.0]])
    for z in series[2:]:
        x = F @ x
        P = F @ P @ F.T + Q
        S = H @ P @ H.T + R
        K = P @ H.T @ np.linalg.inv(S)
        x = x + (K @ (np.array([z]) - H @ x)).ravel()
        P = (np.eye(2) - K @ H) @ P
    return float((H @ F @ x)[0])


def test_kalman_matches_textbook_loop() -> None:
    tr = make_trace(random_walk(3000, 5), random_walk(3000, 6))
    spec = WindowSpec("human", window=12)
    kf = KalmanCV(spec).fit(tr)
    assert kf.ratio_.shape == kf.q_.shape == kf.r_.shape == (9,)
    win = spec.build(tr.human, tr.robot)
    rows = np.arange(0, len(win), 97)
    pred = kf.predict_batch(win.human[rows], win.robot[rows])
    for a, row in enumerate(rows[:12]):
        for f in range(9):
            assert pred[a, f] == pytest.approx(kalman_reference(win.robot[row, :, f], kf.ratio_[f]), abs=1e-12)


def test_kalman_window_weights_reproduce_the_filter() -> None:
    kf = KalmanCV(WindowSpec("robot", window=15))
    lam = np.logspace(-6, 2, 9)
    w = kf.weights(lam)  # (15, 9)
    assert w.sum(axis=0) == pytest.approx(np.ones(9))  # exact on constants
    win = np.random.default_rng(3).standard_normal((40, 15, 9))
    assert np.allclose(np.einsum("mwf,wf->mf", win, w), kf.filter_windows(win, lam)[0], atol=1e-12)


@pytest.mark.parametrize("window", [3, 10, 40])
def test_kalman_exact_on_lines(window: int) -> None:
    spec = WindowSpec("robot", window=window)
    kf = KalmanCV(spec).fit(make_trace(random_walk(2000, 7), random_walk(2000, 8)))
    line = ramps(300, 1)
    tr = make_trace(line, random_walk(300, 9))
    out = kf.predict_series(tr)
    assert np.allclose(out[window:], line[window:], rtol=0, atol=1e-12)


def test_kalman_fits_the_noise_ratio_of_a_cv_process() -> None:
    # Simulated constant-velocity process: q = 1e-4 (per sample), r = 1e-2 -> q/r = 1e-2.
    rng = np.random.default_rng(11)
    n, q, r = 20000, 1e-4, 1e-2
    F = np.array([[1.0, 1.0], [0.0, 1.0]])
    L = np.linalg.cholesky(q * np.array([[1 / 3, 1 / 2], [1 / 2, 1.0]]))
    x = np.zeros((9, 2))
    obs = np.empty((n, 9))
    for t in range(n):
        x = x @ F.T + rng.standard_normal((9, 2)) @ L.T
        obs[t] = x[:, 0] + np.sqrt(r) * rng.standard_normal(9)
    tr = make_trace(random_walk(n, 12), obs)
    kf = KalmanCV(WindowSpec("human", window=40)).fit(tr)
    assert np.all((kf.ratio_ > 1e-2 / 4) & (kf.ratio_ < 1e-2 * 4))
    assert kf.r_ == pytest.approx(np.full(9, r), rel=0.2)
    # and it beats hold and extrapolation out of sample on this process
    test = make_trace(random_walk(3000, 13), obs[-3000:])
    err = {}
    for name in ("hold", "extrapolation", "kalman"):
        p = registry.fit(name, "human", tr, None, WindowSpec("human", window=40)).predict_series(test)
        err[name] = np.nanmean((p - test.robot) ** 2)
    assert err["kalman"] < err["hold"] and err["kalman"] < err["extrapolation"]


def test_kalman_needs_fit_and_valid_config() -> None:
    with pytest.raises(ConfigError, match="not fitted"):
        KalmanCV(WindowSpec("human")).predict_batch(np.zeros((1, 10, 9)), np.zeros((1, 10, 9)))
    with pytest.raises(ConfigError, match="at least 2"):
        KalmanCV(WindowSpec("human", window=1))
    with pytest.raises(ConfigError, match="ratios"):
        KalmanCV(WindowSpec("human"), ratios=[-1.0])
    with pytest.raises(ConfigError, match="fit_window"):
        LinearExtrapolation(WindowSpec("human", window=4), fit_window=5)
    with pytest.raises(DataError, match="too short|needs at least"):
        HoldLast(WindowSpec("human")).fit(make_trace(np.zeros((5, 9)), np.zeros((5, 9))))


# --- VAR --------------------------------------------------------------------------------

def var2_process(n: int, seed: int, cross_cov: float = 0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """A stable 18-dim VAR(2) with known A1, A2, c; innovations optionally correlated h <-> r."""
    rng = np.random.default_rng(seed)
    d = 18
    a1 = 0.5 * np.eye(d) + 0.04 * rng.standard_normal((d, d))
    a2 = -0.25 * np.eye(d) + 0.04 * rng.standard_normal((d, d))
    comp = np.block([[a1, a2], [np.eye(d), np.zeros((d, d))]])
    assert np.abs(np.linalg.eigvals(comp)).max() < 0.95
    c = rng.uniform(-0.5, 0.5, d)
    cov = np.eye(d)
    cov[:9, 9:] = cov[9:, :9] = cross_cov * np.eye(9)
    u = rng.multivariate_normal(np.zeros(d), 0.01 * cov, size=n + 200)
    y = np.zeros((n + 200, d))
    for t in range(2, n + 200):
        y[t] = c + a1 @ y[t - 1] + a2 @ y[t - 2] + u[t]
    return y[200:], a1, a2, c


def test_var_recovers_var2_coefficients() -> None:
    y, a1, a2, c = var2_process(5000, 0)
    tr = make_trace(y[:, :9], y[:, 9:])
    fixed = VARPredictor(WindowSpec("robot"), order=2).fit(tr)
    assert fixed.order_ == 2 and fixed.coefs_.shape == (2, 18, 18)
    # standard error of one coefficient about 0.016 at n = 5000; the max over 648 stays below 0.07
    assert np.abs(fixed.coefs_[0] - a1).max() < 0.07
    assert np.abs(fixed.coefs_[1] - a2).max() < 0.07
    assert fixed.intercept_ == pytest.approx(c, abs=0.1)  # c absorbs the coefficient errors times the mean
    auto = VARPredictor(WindowSpec("robot"), max_order=4).fit(tr)
    assert auto.order_ == 2
    # predictions are the model's formula c + A1 y[t-1] + A2 y[t-2] for the human side (robot's target)
    win = WindowSpec("robot").build(tr.human, tr.robot)
    pred = fixed.predict_batch(win.human[:50], win.robot[:50])
    idx = win.index[:50]
    ref = fixed.intercept_ + y[idx - 1] @ fixed.coefs_[0].T + y[idx - 2] @ fixed.coefs_[1].T
    assert np.allclose(pred, ref[:, :9], atol=1e-10)


def test_var_human_side_conditions_on_its_next_sample() -> None:
    y, *_ = var2_process(5000, 1, cross_cov=0.8)
    train, test = make_trace(y[:3000, :9], y[:3000, 9:]), make_trace(y[3000:, :9], y[3000:, 9:])
    spec = WindowSpec("human")
    cond = VARPredictor(spec, order=2).fit(train)
    plain = VARPredictor(spec, order=2, condition_on_own_next=False).fit(train)
    e_cond = np.nanmean((cond.predict_series(test) - test.robot) ** 2)
    e_plain = np.nanmean((plain.predict_series(test) - test.robot) ** 2)
    # innovations correlated 0.8: conditioning leaves 1 − 0.8² = 36 % of the error variance
    assert e_cond / e_plain == pytest.approx(0.36, abs=0.06)


def test_var_constant_and_dependent_columns() -> None:
    y, *_ = var2_process(2000, 2)
    human, robot = y[:, :9].copy(), y[:, 9:].copy()
    human[:, 6:] = 0.0  # no force in free air
    robot[:, 0] = 2.0 * human[:, 0] + 0.1  # robot position_x an affine copy of the device's
    tr = make_trace(human, robot)
    robot_side = VARPredictor(WindowSpec("robot"), order=2).fit(tr)
    assert robot_side.constant_ == ["human_force_x", "human_force_y", "human_force_z"]
    assert len(robot_side.derived_) == 1 and len(robot_side.modelled_) == 14
    pred = robot_side.predict_series(tr)
    assert np.array_equal(pred[10:, 6:], np.zeros((len(tr) - 10, 3)))
    human_side = VARPredictor(WindowSpec("human"), order=2).fit(tr)
    pred = human_side.predict_series(tr)
    assert np.isfinite(pred[10:]).all()
    # the relation robot_x = 2 h_x + 0.1 holds for the prediction, with h_x[t] known to the leader
    assert np.allclose(pred[10:, 0], 2.0 * human[10:, 0] + 0.1, atol=1e-9)


def test_var_config_errors() -> None:
    with pytest.raises(ConfigError, match="from 1 to 9"):
        VARPredictor(WindowSpec("human"), order=10)
    with pytest.raises(ConfigError, match="from 1 to 10"):
        VARPredictor(WindowSpec("robot"), max_order=11)
    with pytest.raises(ConfigError, match="not fitted"):
        VARPredictor(WindowSpec("robot")).predict_batch(np.zeros((1, 10, 9)), np.zeros((1, 10, 9)))
    with pytest.raises(DataError, match="needs at least"):
        VARPredictor(WindowSpec("robot")).fit(make_trace(np.ones((100, 9)), np.ones((100, 9))))


def test_registry_names() -> None:
    assert registry.baseline_names() == ("hold", "extrapolation", "kalman", "var")
    assert {n: registry.build(n, "human").name for n in registry.baseline_names()} == {n: n for n in registry.baseline_names()}


@pytest.mark.parametrize("name", ["hold", "extrapolation", "kalman", "var"])
@pytest.mark.parametrize("side", ["human", "robot"])
def test_no_input_from_beyond_what_the_side_may_see(name: str, side: str) -> None:
    # Predicting row t: the robot side may see rows < t of both sides; the human side also
    # its own row t. Changing what it may not see must not change the prediction.
    y, *_ = var2_process(1500, 4, cross_cov=0.5)
    tr = make_trace(y[:, :9], y[:, 9:])
    pred = registry.fit(name, side, tr)
    base = pred.predict_series(tr)
    t0 = 900
    human, robot = y[:, :9].copy(), y[:, 9:].copy()
    human[t0 + (1 if side == "human" else 0):] += 5.0
    robot[t0:] -= 3.0
    moved = pred.predict_series(make_trace(human, robot))
    assert np.array_equal(moved[: t0 + 1], base[: t0 + 1], equal_nan=True)
    if side == "human" and name == "var":
        # the leader's own row t0 is used: moving it (only) changes the prediction of row t0
        human = human.copy()  # Trace made the array read-only
        human[t0] += 1.0
        assert not np.array_equal(pred.predict_series(make_trace(human, robot))[t0], base[t0])


def test_var_order_selection_survives_columns_constant_only_on_the_recent_stretch():
    # Robot z of a long drag is constant late in the training part but not early on.
    import lefo
    from lefo.predictors import VARPredictor

    tr = lefo.simulate("drag_max_stiffness_y", seed=0, duration=30)
    train, val, test = tr.split()
    p = VARPredictor(WindowSpec("human", 4), max_order=3).fit(train, val)
    assert 1 <= p.order_ <= 3
    assert np.isfinite(p.predict_series(test)[10:]).all()


def test_var_order_selection_matches_statsmodels_where_statsmodels_works() -> None:
    from statsmodels.tsa.api import VAR

    from lefo.predictors.var import select_order_aic

    y, *_ = var2_process(3000, 5)
    z = (y - y.mean(axis=0)) / y.std(axis=0)
    assert select_order_aic(z, 6) == VAR(z[-3000:]).select_order(maxlags=6, trend="c").aic == 2


def test_var_fits_a_near_deterministic_integrator_at_window_20() -> None:
    # Position integrates velocity exactly: at high orders the innovation covariance is
    # numerically singular and statsmodels' own AIC fails (Cholesky); the VAR must still fit.
    from statsmodels.tsa.api import VAR

    rng = np.random.default_rng(3)
    n = 3000
    vel = np.cumsum(rng.normal(scale=1e-3, size=(n, 3)), axis=0)
    pos = np.cumsum(vel, axis=0) * 1e-3
    force = np.tanh(pos * 50) + rng.normal(scale=1e-9, size=(n, 3))
    human = np.hstack([pos, vel, force])
    robot = np.roll(human, 2, axis=0) * 0.8
    robot[:2] = robot[2]
    tr = make_trace(human, robot)
    data = np.hstack([human, robot])
    data = (data - data.mean(axis=0)) / data.std(axis=0)
    with pytest.raises(np.linalg.LinAlgError):
        VAR(data).select_order(maxlags=20, trend="c")
    for side in ("human", "robot"):
        var = VARPredictor(WindowSpec(side, 20)).fit(tr)
        out = var.predict_series(tr)
        assert 1 <= var.order_ <= 20 and np.isfinite(out[20:]).all()
        target = tr.side(OTHER_SIDE[side])[20:]
        hold = tr.side(OTHER_SIDE[side])[19:-1]
        assert np.mean((out[20:] - target) ** 2) < np.mean((hold - target) ** 2)
