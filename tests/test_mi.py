"""KSG mutual information: closed forms, scikit-learn, an independent O(n²) implementation."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import cKDTree
from scipy.special import digamma
from sklearn.feature_selection import mutual_info_regression

from lefo import mutual_information
from lefo.errors import ConfigError, DataError
from lefo.mi import mutual_information_grouped, prepare_samples


def gaussian_pair(rho: float, n: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    z = np.random.default_rng(seed).multivariate_normal([0.0, 0.0], [[1.0, rho], [rho, 1.0]], size=n)
    return z[:, 0], z[:, 1]


def block_gaussian(r: np.ndarray, n: int, seed: int) -> tuple[np.ndarray, np.ndarray, float]:
    """x, y of len(r) dims each with corr(x_i, y_i) = r_i; closed form ½ ln(det Σx det Σy / det Σ)."""
    d = r.size
    cov = np.block([[np.eye(d), np.diag(r)], [np.diag(r), np.eye(d)]])
    z = np.random.default_rng(seed).multivariate_normal(np.zeros(2 * d), cov, size=n)
    exact = 0.5 * np.log(np.linalg.det(cov[:d, :d]) * np.linalg.det(cov[d:, d:]) / np.linalg.det(cov))
    return z[:, :d], z[:, d:], float(exact)


def naive_ksg(xs: np.ndarray, ys: np.ndarray, k: int, estimator: int) -> float:
    """Textbook KSG from full distance matrices (no trees, no compiled code)."""
    n = xs.shape[0]
    dx = np.abs(xs[:, None, :] - xs[None, :, :]).max(axis=2)
    dy = np.abs(ys[:, None, :] - ys[None, :, :]).max(axis=2)
    dz = np.maximum(dx, dy)
    np.fill_diagonal(dz, np.inf)
    order = np.argsort(dz, axis=1, kind="stable")[:, :k]  # ties to the lower index, as documented
    off = ~np.eye(n, dtype=bool)
    if estimator == 1:
        eps = np.take_along_axis(dz, order[:, -1:], axis=1)
        nx = ((dx < eps) & off).sum(axis=1)
        ny = ((dy < eps) & off).sum(axis=1)
        return digamma(n) + digamma(k) - np.mean(digamma(nx + 1)) - np.mean(digamma(ny + 1))
    ex = np.take_along_axis(dx, order, axis=1).max(axis=1, keepdims=True)
    ey = np.take_along_axis(dy, order, axis=1).max(axis=1, keepdims=True)
    nx = ((dx <= ex) & off).sum(axis=1)
    ny = ((dy <= ey) & off).sum(axis=1)
    return digamma(k) - 1 / k + digamma(n) - np.mean(digamma(nx) + digamma(ny))


@pytest.mark.parametrize("estimator", [1, 2])
@pytest.mark.parametrize("rho", [0.0, 0.5, 0.9])
def test_bivariate_gaussian_closed_form(rho: float, estimator: int) -> None:
    exact = -0.5 * np.log(1 - rho**2)
    # mean of 4 independent samples of n = 2000 (one estimate has a spread of about 0.015 nats)
    est = np.mean([mutual_information(*gaussian_pair(rho, 2000, s), estimator=estimator) for s in range(4)])
    assert abs(est - exact) < 0.03


@pytest.mark.parametrize("estimator", [1, 2])
def test_multivariate_gaussian_2plus2_at_2000(estimator: int) -> None:
    # Moderate MI (0.19 nats): measured bias about -0.016. KSG's negative small-sample bias
    # grows with the MI and the dimension (about -0.04 at 0.65 nats in 2 + 2 at n = 2000).
    r = np.array([0.3, 0.5])
    vals, exact = [], 0.0
    for s in range(3):
        x, y, exact = block_gaussian(r, 2000, s)
        vals.append(mutual_information(x, y, estimator=estimator))
    assert abs(np.mean(vals) - exact) < 0.03


def test_multivariate_gaussian_3plus3_needs_larger_n() -> None:
    # With k = 11 in 6 dimensions KSG underestimates by about 0.07 nats at n = 2000 (measured);
    # the 0.03 tolerance holds from about n = 10 000. Checked here at n = 20 000.
    x, y, exact = block_gaussian(np.array([0.3, 0.5, 0.6]), 20000, 0)
    assert abs(mutual_information(x, y) - exact) < 0.03


@pytest.mark.parametrize("k", [3, 11])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_equals_sklearn_on_1d_pairs(k: int, seed: int) -> None:
    x, y = gaussian_pair(0.6, 1500, seed + 10)
    x = 3.0 * x + 1.0  # not unit scale: both scale the same way
    ours = mutual_information(x, y, k=k, seed=seed)
    theirs = mutual_info_regression(x[:, None], y, n_neighbors=k, random_state=seed)[0]
    assert theirs > 0  # sklearn clips at zero; we do not, so compare where it does not bite
    assert abs(ours - theirs) < 1e-10


def test_sklearn_clip_is_the_only_difference_when_independent() -> None:
    x, y = gaussian_pair(0.0, 1500, 3)
    ours = mutual_information(x, y, k=3, seed=5)
    theirs = mutual_info_regression(x[:, None], y, n_neighbors=3, random_state=5)[0]
    assert abs(max(ours, 0.0) - theirs) < 1e-10


@pytest.mark.parametrize("estimator", [1, 2])
@pytest.mark.parametrize("algorithm", ["brute", "kdtree"])
def test_matches_independent_naive_implementation(estimator: int, algorithm: str) -> None:
    rng = np.random.default_rng(7)
    x = rng.standard_normal((300, 3))
    y = x[:, :2] @ rng.standard_normal((2, 2)) + 0.5 * rng.standard_normal((300, 2))
    xs, ys = prepare_samples(x, y, noise=1e-10, seed=0)
    ours = mutual_information(x, y, k=5, estimator=estimator, algorithm=algorithm)
    assert ours == pytest.approx(naive_ksg(xs, ys, 5, estimator), abs=1e-12)


@pytest.mark.parametrize("estimator", [1, 2])
@pytest.mark.parametrize("dims", [(1, 1), (3, 3), (9, 9)])
def test_brute_and_kdtree_paths_agree_exactly(dims: tuple[int, int], estimator: int) -> None:
    rng = np.random.default_rng(sum(dims))
    x = rng.standard_normal((1200, dims[0]))
    y = np.tanh(x[:, : dims[1]]) + 0.3 * rng.standard_normal((1200, dims[1]))
    a = mutual_information(x, y, estimator=estimator, algorithm="brute")
    b = mutual_information(x, y, estimator=estimator, algorithm="kdtree")
    c = mutual_information(x, y, estimator=estimator, algorithm="brute", workers=3)
    assert a == b == c


def test_float32_screen_is_within_its_tolerance_of_every_exact_distance() -> None:
    # The compiled path decides on float64 distances but screens with float32 ones; every
    # screened pair distance must lie within the stated tol of the exact one, offsets included.
    from lefo.mi import _screens

    rng = np.random.default_rng(11)
    pts = np.vstack([rng.standard_normal(300) * 10.0 ** e + off for e, off in ((0, 0.0), (-3, 1e6), (2, -7.5))])
    x32, tol = _screens(pts)
    exact = np.abs(pts[:, :, None] - pts[:, None, :]).max(axis=0)
    screened = np.abs(x32[:, :, None] - x32[:, None, :]).max(axis=0).astype(np.float64)
    err = np.abs(screened - exact).max()
    assert 0 < err <= tol
    assert tol < 1e-6 * np.abs(pts).max()  # and it is small enough to decide almost every pair


@pytest.mark.parametrize("estimator", [1, 2])
@pytest.mark.parametrize("noise", [1e-10, 0.0])
@pytest.mark.parametrize("layout", ["ties 1", "ties 3", "ties 9", "offset"])
def test_brute_path_is_exact_where_float32_cannot_separate_distances(layout: str, noise: float, estimator: int) -> None:
    # Quantised samples put many distances within float32 rounding of each radius and of
    # each other (the tie noise is 1e-10): the float32 order of the joint distances differs
    # from the exact one near the k-th (in 1 + 1 and 3 + 3 dimensions this needs the
    # candidates' margin), and the counts need the exact decisions. A 1e6 offset with unit
    # spread would leave float32 a quarter of the spacing without the centring. The O(n²)
    # reference breaks ties the same way.
    rng = np.random.default_rng(0 if layout == "offset" else 5)
    if layout.startswith("ties"):
        d = int(layout.split()[1])
        x = np.round(rng.standard_normal((700, d)) * 3)
        y = np.round(x * 0.5 + rng.standard_normal((700, d)) * 3)
    else:
        x = rng.standard_normal((600, 9)) + 1e6
        y = x * 2 - 3e5 + 0.1 * rng.standard_normal((600, 9))
    xs, ys = prepare_samples(x, y, noise=noise, seed=0)
    ours = mutual_information(x, y, k=5, estimator=estimator, noise=noise, algorithm="brute")
    assert ours == pytest.approx(naive_ksg(xs, ys, 5, estimator), abs=1e-12)
    if estimator == 1 or noise > 0:  # which of equally distant neighbours is kept is the tree's own
        assert ours == mutual_information(x, y, k=5, estimator=estimator, noise=noise, algorithm="kdtree")


def test_sklearn_tree_counts_equal_ckdtree_counts() -> None:
    # The KD-tree path counts with scikit-learn's KDTree (faster); scipy's inclusive radius
    # query gives the same numbers.
    from sklearn.neighbors import KDTree

    rng = np.random.default_rng(4)
    x = rng.standard_normal((2000, 3))
    r = np.nextafter(rng.uniform(0.05, 1.0, 2000), 0.0)
    a = cKDTree(x).query_ball_point(x, r=r, p=np.inf, return_length=True)
    b = KDTree(x, metric="chebyshev").query_radius(x, r, count_only=True)
    assert np.array_equal(a, b)


def test_symmetric() -> None:
    x, y = gaussian_pair(0.7, 2000, 1)
    y = np.column_stack([y, x * y])
    # without noise the counts swap exactly; with noise only the tie-breaking draws differ
    assert mutual_information(x, y, noise=0) == pytest.approx(mutual_information(y, x, noise=0), abs=1e-12)
    assert mutual_information(x, y) == pytest.approx(mutual_information(y, x), abs=1e-9)


def test_scale_and_shift_invariant() -> None:
    x, y = gaussian_pair(0.5, 2000, 2)
    base = mutual_information(x, y)
    assert mutual_information(1e-3 * x + 5.0, 40.0 * y) == pytest.approx(base, abs=1e-9)


def test_monotone_maps_approximately_invariant() -> None:
    # The true MI is invariant under monotone maps of each marginal; KSG only approximately
    # (exp and the cube distort the neighbourhoods): measured shift about 0.05 nats here.
    vals, mapped = [], []
    for s in range(3):
        x, y = gaussian_pair(0.7, 2000, s)
        vals.append(mutual_information(x, y))
        mapped.append(mutual_information(np.exp(x), y**3))
    exact = -0.5 * np.log(1 - 0.49)
    assert abs(np.mean(vals) - exact) < 0.03
    assert abs(np.mean(mapped) - np.mean(vals)) < 0.08


@pytest.mark.parametrize("d", [1, 3, 9])
def test_independent_is_near_zero(d: int) -> None:
    rng = np.random.default_rng(d)
    assert abs(mutual_information(rng.standard_normal((2000, d)), rng.standard_normal((2000, d)))) < 0.03


def test_deterministic_given_seed() -> None:
    x, y = gaussian_pair(0.5, 1000, 0)
    assert mutual_information(x, y, seed=3) == mutual_information(x, y, seed=3)


def test_grouped_sums_groups_and_matches_closed_form() -> None:
    # Three independent blocks (p, v, f), each 3 + 3 dims with per-axis correlation r: the
    # group estimates follow the closed form and "total" is their sum.
    rs = {"position": 0.7, "velocity": 0.4, "force": 0.0}
    n = 2000
    s = np.empty((n, 9))
    s_hat = np.empty((n, 9))
    exact = {}
    for g, (name, rho) in enumerate(rs.items()):
        x, y, exact[name] = block_gaussian(np.full(3, rho), n, 100 + g)
        s[:, 3 * g:3 * g + 3] = x
        s_hat[:, 3 * g:3 * g + 3] = y
    out = mutual_information_grouped(s, s_hat)
    assert set(out) == {"position", "velocity", "force", "total"}
    assert out["total"] == pytest.approx(out["position"] + out["velocity"] + out["force"], abs=1e-12)
    assert out["velocity"] == mutual_information(s[:, 3:6], s_hat[:, 3:6])
    assert abs(out["force"]) < 0.03
    # 6-D KSG at n = 2000 underestimates (measured: 1.01 -> 0.88, 0.26 -> 0.24): relative tolerance
    for name in ("position", "velocity"):
        assert out[name] == pytest.approx(exact[name], rel=0.15)
    assert out["position"] > out["velocity"] > out["force"]


def test_grouped_constant_group_names_it() -> None:
    rng = np.random.default_rng(0)
    s = rng.standard_normal((100, 9))
    s[:, 6:] = 0.0
    with pytest.raises(DataError, match="group 'force'.*constant"):
        mutual_information_grouped(s, s + rng.standard_normal((100, 9)))
    out = mutual_information_grouped(s, s + rng.standard_normal((100, 9)), groups={"position": slice(0, 3)})
    assert set(out) == {"position", "total"}


@pytest.mark.parametrize(
    "x, y, kwargs, error, match",
    [
        (np.zeros((50, 2)) + np.arange(50)[:, None], np.arange(40.0), {}, DataError, "same number of samples"),
        (np.arange(10.0), np.arange(10.0) ** 2, {}, DataError, "more than 11 samples"),
        (np.r_[np.arange(49.0), np.nan], np.arange(50.0), {}, DataError, r"x\[49, 0\] is nan"),
        (np.arange(50.0), np.ones(50), {}, DataError, "y column 0 is constant"),
        (np.arange(50.0), np.sin(np.arange(50.0)), {"k": 0}, ConfigError, "k"),
        (np.arange(50.0), np.sin(np.arange(50.0)), {"estimator": 3}, ConfigError, "estimator"),
        (np.arange(50.0), np.sin(np.arange(50.0)), {"algorithm": "ball"}, ConfigError, "algorithm"),
        (np.arange(50.0), np.sin(np.arange(50.0)), {"noise": -1.0}, ConfigError, "noise"),
        (np.zeros((50, 2, 2)), np.arange(50.0), {}, DataError, r"shape \(n,\) or \(n, d\)"),
    ],
)
def test_bad_input_is_a_clear_error(x, y, kwargs, error, match) -> None:
    with pytest.raises(error, match=match):
        mutual_information(x, y, **kwargs)
