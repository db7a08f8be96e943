"""The Kraskov–Stögbauer–Grassberger (KSG) k-nearest-neighbour mutual-information estimator.

The LeFo leader (human side) measures how much its prediction of the robot's next sample
tells about the actual one by their mutual information (paper, section 2.3, Eq. 19),
estimated with the KSG method: Chebyshev (max) norm, k = 11, digamma terms.

Two samples x (n, dx) and y (n, dy) form the joint points z_i = (x_i, y_i) with the norm
‖z_i − z_j‖∞ = max(‖x_i − x_j‖∞, ‖y_i − y_j‖∞) (the paper's Chebyshev norm definition).

Estimator 1 (KSG's Eq. 8, the scikit-learn estimator): ε_i is the distance from z_i to its
k-th nearest neighbour (self excluded); n_x(i) counts the points with ‖x_i − x_j‖∞ < ε_i
(strict) and n_y(i) likewise; then

    I = ψ(N) + ψ(k) − ⟨ψ(n_x + 1)⟩ − ⟨ψ(n_y + 1)⟩.

Estimator 2 (KSG's Eq. 9; the paper's "ψ(K) − 1/K"): ε_x(i), ε_y(i) are the x- and
y-extents of the rectangle spanned by z_i's k nearest neighbours; n_x(i) counts the points
with ‖x_i − x_j‖∞ ≤ ε_x(i) and n_y(i) likewise; then

    I = ψ(k) − 1/k + ψ(N) − ⟨ψ(n_x) + ψ(n_y)⟩.

Both are in nats. Each column is scaled to unit variance (the estimate is invariant to it,
the KD-tree is not) and tiny seeded noise breaks ties, exactly as scikit-learn's
``mutual_info_regression`` does, so the two agree on one-dimensional pairs. Unlike
scikit-learn the estimate is not clipped at zero: a slightly negative value is the honest
reading of independent samples, and a clip would bias averages.

Two exact ways to find ε and the counts, with identical results (tested): ``"kdtree"`` (the
joint k-NN with scipy's cKDTree, p = ∞; the marginal counts with one vectorised radius query
each, scikit-learn's KDTree ``query_radius(count_only=True)``, 2–5× faster here than
cKDTree's ``query_ball_point(return_length=True)`` and the same numbers), and ``"brute"``
(an exhaustive numba kernel, vectorised over the other points: in 9 + 9 dimensions a
KD-tree prunes almost nothing and the plain passes are several times faster; measured
about 0.4 s of CPU for n = 10 000, see ``benchmarks/bench_ksg.py``). ``"auto"`` picks by n
and dimension. Neither path loops over samples in Python.

The paper's Eq. 19 and :func:`mutual_information_grouped`: Eq. 19 writes one ψ(N), one
ψ(K) − 1/K and, for every sample, the sum ψ(n^f) + ψ(n^v) + ψ(n^p) of the marginal counts of
the force, velocity and position groups (Eqs. 16–18, from the distances of Eqs. 13–15).
Read literally that mixes the two-variable estimator with three groups and is not a
consistent estimator of any information quantity (the bivariate KSG-2 has two ψ(n) terms per
sample, the three-variable one has 2·ψ(N) and −2/K). We read it as the paper's grouping:
for each group g ∈ {position, velocity, force} the points z_i^g = (S_i^g, Ŝ_i^g) (Eq. 10,
3 + 3 dimensions) give I_g = I(S^g; Ŝ^g) by the estimator above, and the total is
Σ_g I_g, which is I(S; Ŝ) when the three (S^g, Ŝ^g) blocks are independent of each other
(mutual information adds over independent blocks). Each group's term carries its own
ψ(N) + ψ(K) [− 1/K], which is what Eq. 19 becomes when its digamma terms are summed per group.
"""

from __future__ import annotations

import logging
import os
from collections.abc import Mapping
from concurrent.futures import ThreadPoolExecutor
from numbers import Integral

import numpy as np
from scipy.spatial import cKDTree
from scipy.special import digamma

from .errors import ConfigError, DataError
from .features import GROUPS

__all__ = ["mutual_information", "mutual_information_grouped", "prepare_samples"]

logger = logging.getLogger(__name__)


def _as_2d(a: object, name: str) -> np.ndarray:
    arr = np.asarray(a, dtype=np.float64)
    if arr.ndim == 1:
        arr = arr[:, None]
    if arr.ndim != 2 or arr.shape[1] == 0:
        raise DataError(f"{name} must have shape (n,) or (n, d) with d >= 1; got shape {arr.shape}")
    return arr


def _check_columns(arr: np.ndarray, name: str) -> None:
    bad = ~np.isfinite(arr)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise DataError(
            f"{name}[{row}, {col}] is {float(arr[row, col])!r}; mutual information needs finite samples "
            "(drop the rows with NaN/inf from both arrays first)"
        )
    std = arr.std(axis=0)
    if (std == 0).any():
        col = int(np.flatnonzero(std == 0)[0])
        raise DataError(
            f"{name} column {col} is constant ({float(arr[0, col])!r} in all {arr.shape[0]} rows); "
            "mutual information with a constant is zero and the KSG scaling is undefined "
            "(leave the column out)"
        )


def _check_config(k: object, n: int, estimator: object, noise: object, workers: object) -> None:
    if not isinstance(k, Integral) or isinstance(k, bool) or k < 1:
        raise ConfigError(f"k (number of neighbours) must be an integer >= 1; got {k!r}")
    if n <= k:
        raise DataError(f"KSG with k = {k} needs more than {k} samples; got n = {n} (use more samples or a smaller k)")
    if estimator not in (1, 2):
        raise ConfigError(f"estimator must be 1 or 2 (KSG's first or second estimator); got {estimator!r}")
    if not isinstance(noise, (int, float, np.floating)) or not np.isfinite(noise) or noise < 0:
        raise ConfigError(f"noise must be a finite number >= 0 (relative tie-breaking noise); got {noise!r}")
    if not isinstance(workers, Integral) or (workers < 1 and workers != -1):
        raise ConfigError(f"workers must be an integer >= 1, or -1 for all cores; got {workers!r}")


def prepare_samples(x: object, y: object, *, noise: float = 1e-10, seed: int | None = 0) -> tuple[np.ndarray, np.ndarray]:
    """Validated (n, dx), (n, dy) copies scaled to unit variance with tie-breaking noise added.

    This is scikit-learn's procedure: every column is divided by its standard deviation
    (not centred: the estimate is translation invariant), then
    ``noise · max(1, mean|column|) · N(0, 1)`` is added, drawn from
    ``numpy.random.RandomState(seed)``, x's columns first, then y's.
    """
    xa = _as_2d(x, "x")
    ya = _as_2d(y, "y")
    if xa.shape[0] != ya.shape[0]:
        raise DataError(
            f"x and y must have the same number of samples (rows); got {xa.shape[0]} and {ya.shape[0]}"
        )
    _check_columns(xa, "x")
    _check_columns(ya, "y")
    rng = np.random.RandomState(seed) if noise > 0 else None
    out = []
    for arr in (xa, ya):
        arr = arr / arr.std(axis=0)
        if rng is not None:
            scale = np.maximum(1.0, np.mean(np.abs(arr), axis=0))
            arr = arr + noise * scale * rng.standard_normal(size=arr.shape)
        out.append(np.ascontiguousarray(arr))
    return out[0], out[1]


_CHUNK = 1024  # points per block of the distance passes: the block of `out` stays in L1 cache


def _joint_distances(pt: np.ndarray, i: int, out: np.ndarray) -> None:
    """out[j] = max_c |pt[c, j] − pt[c, i]|: Chebyshev distances of point i to all (pt is (d, n))."""
    d, n = pt.shape
    for j0 in range(0, n, _CHUNK):
        j1 = min(n, j0 + _CHUNK)
        o = out[j0:j1]
        a = pt[0, i]
        row = pt[0, j0:j1]
        for j in range(j1 - j0):
            o[j] = abs(row[j] - a)
        for c in range(1, d):
            a = pt[c, i]
            row = pt[c, j0:j1]
            for j in range(j1 - j0):
                o[j] = max(o[j], abs(row[j] - a))


def _brute_counts(xt: np.ndarray, yt: np.ndarray, k: int, estimator: int, start: int, stop: int,
                  nx: np.ndarray, ny: np.ndarray) -> None:
    """KSG marginal counts of points start … stop-1 by exhaustive search (xt (dx, n), yt (dy, n)).

    Per point i: the x- and y-distances to every point (vectorised passes over j), the k
    smallest joint distances max(d_x, d_y) with j ≠ i kept in a sorted insertion buffer,
    then the counts. Same numbers as the KD-tree path, with no tree: in 9 + 9 dimensions a
    KD-tree prunes almost nothing and the plain passes are several times faster.
    """
    n = xt.shape[1]
    dx = np.empty(n)
    dy = np.empty(n)
    best = np.empty(k)
    best_j = np.empty(k, np.int64)
    for i in range(start, stop):
        _joint_distances(xt, i, dx)
        _joint_distances(yt, i, dy)
        best[:] = np.inf
        best_j[:] = -1
        worst = np.inf
        dy[i] = np.inf  # keeps the point itself out of its neighbours (restored below)
        for j in range(n):
            v = max(dx[j], dy[j])  # ‖z_i − z_j‖∞
            if v < worst:
                p = k - 1
                while p > 0 and best[p - 1] > v:
                    best[p] = best[p - 1]
                    best_j[p] = best_j[p - 1]
                    p -= 1
                best[p] = v
                best_j[p] = j
                worst = best[k - 1]
        dy[i] = 0.0
        cx = 0
        cy = 0
        if estimator == 1:
            # n_x(i) = #{j ≠ i: ‖x_i − x_j‖∞ < ε_i}, ε_i = the k-th joint distance
            for j in range(n):
                cx += dx[j] < worst
                cy += dy[j] < worst
            self_in = 1 if worst > 0 else 0
        else:
            # ε_x(i), ε_y(i): extents of the k neighbours; n_x(i) = #{j ≠ i: ‖x_i − x_j‖∞ ≤ ε_x(i)}
            ex = 0.0
            ey = 0.0
            for q in range(k):
                ex = max(ex, dx[best_j[q]])
                ey = max(ey, dy[best_j[q]])
            for j in range(n):
                cx += dx[j] <= ex
                cy += dy[j] <= ey
            self_in = 1
        nx[i] = cx - self_in
        ny[i] = cy - self_in


try:  # compiled when numba is present (it is a dependency); the same code runs as Python otherwise
    import numba

    _joint_distances = numba.njit(nogil=True, fastmath=True, cache=True)(_joint_distances)
    _brute_counts = numba.njit(nogil=True, cache=True)(_brute_counts)
    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is in requirements.txt
    _HAVE_NUMBA = False


def _counts_brute(xs: np.ndarray, ys: np.ndarray, k: int, estimator: int, workers: int) -> tuple[np.ndarray, np.ndarray]:
    n = xs.shape[0]
    xt = np.ascontiguousarray(xs.T)  # (dx, n): each coordinate contiguous for the passes over j
    yt = np.ascontiguousarray(ys.T)
    nx = np.empty(n, np.int64)
    ny = np.empty(n, np.int64)
    threads = (os.cpu_count() or 1) if workers == -1 else workers
    threads = max(1, min(threads, n // 256))
    if threads == 1:
        _brute_counts(xt, yt, k, estimator, 0, n, nx, ny)
    else:  # the kernel releases the GIL: split the points between threads
        bounds = np.linspace(0, n, threads + 1).astype(int)
        with ThreadPoolExecutor(threads) as pool:
            jobs = [pool.submit(_brute_counts, xt, yt, k, estimator, int(a), int(b), nx, ny)
                    for a, b in zip(bounds[:-1], bounds[1:])]
            for job in jobs:
                job.result()
    return nx, ny


def _counts_kdtree(xs: np.ndarray, ys: np.ndarray, k: int, estimator: int, workers: int) -> tuple[np.ndarray, np.ndarray]:
    z = np.hstack((xs, ys))  # (n, dx + dy) joint points, Chebyshev norm = max over both parts
    # k + 1 neighbours: the first is the point itself (distance 0; no duplicates after the noise).
    dist, idx = cKDTree(z).query(z, k=k + 1, p=np.inf, workers=workers)
    if estimator == 1:
        # ε_i: distance to the k-th neighbour, shrunk by one ulp so the inclusive ("≤") radius
        # count is KSG's strict "<": n_x(i) = #{j ≠ i: ‖x_i − x_j‖∞ < ε_i}.
        rx = ry = np.nextafter(dist[:, k], 0.0)
    else:
        # ε_x(i), ε_y(i) = the largest x- and y-distances among the k neighbours (counted with ≤)
        nb = idx[:, 1:]  # (n, k) neighbour indices, self dropped
        rx = np.abs(xs[nb] - xs[:, None, :]).max(axis=(1, 2))
        ry = np.abs(ys[nb] - ys[:, None, :]).max(axis=(1, 2))
    # Marginal counts, one vectorised radius query each (inclusive radius; minus the point itself).
    # scikit-learn's KDTree counts 2-5x faster than cKDTree.query_ball_point(return_length=True)
    # here, with identical counts (tested).
    from sklearn.neighbors import KDTree

    nx = KDTree(xs, metric="chebyshev").query_radius(xs, rx, count_only=True) - 1
    ny = KDTree(ys, metric="chebyshev").query_radius(ys, ry, count_only=True) - 1
    return nx, ny


def _choose(algorithm: str, n: int, dims: int) -> str:
    """Pick the faster exact path (measured: the KD-tree wins in few dimensions at large n)."""
    if algorithm != "auto":
        return algorithm
    if not _HAVE_NUMBA:
        return "kdtree"
    # CPU seconds at n = 10 000 (benchmarks/bench_ksg.py): 9 + 9 dims brute 0.38, tree 0.34-3.0
    # (data-dependent); 3 × (3 + 3) dims brute 0.49-0.55, tree 0.27-0.50; n <= 3000: brute
    # several times faster in any dimension.
    if dims >= 8 or n <= 3000:
        return "brute"
    return "kdtree"


def _ksg(xs: np.ndarray, ys: np.ndarray, k: int, estimator: int, workers: int, algorithm: str = "auto") -> float:
    """KSG estimate (nats) of prepared samples."""
    n = xs.shape[0]
    path = _choose(algorithm, n, xs.shape[1] + ys.shape[1])
    counts = _counts_brute if path == "brute" else _counts_kdtree
    nx, ny = counts(xs, ys, k, estimator, workers)
    if estimator == 1:
        # KSG Eq. 8: I = ψ(N) + ψ(k) − ⟨ψ(n_x + 1)⟩ − ⟨ψ(n_y + 1)⟩
        return float(digamma(n) + digamma(k) - np.mean(digamma(nx + 1.0)) - np.mean(digamma(ny + 1.0)))
    # KSG Eq. 9 (the paper's Eq. 19 correction ψ(K) − 1/K): I = ψ(k) − 1/k + ψ(N) − ⟨ψ(n_x) + ψ(n_y)⟩
    return float(digamma(k) - 1.0 / k + digamma(n) - np.mean(digamma(nx) + digamma(ny)))


def mutual_information(
    x: object,
    y: object,
    k: int = 11,
    *,
    estimator: int = 1,
    noise: float = 1e-10,
    seed: int | None = 0,
    workers: int = 1,
    algorithm: str = "auto",
) -> float:
    """KSG estimate of the mutual information I(x; y) in nats.

    Args:
        x: (n,) or (n, dx) samples of the first variable (e.g. the actual signal).
        y: (n,) or (n, dy) samples of the second (e.g. the predicted signal), row-aligned with x.
        k: number of nearest neighbours (the paper uses 11).
        estimator: 1 for KSG's first estimator (scikit-learn's), 2 for the second (the one
            whose ψ(K) − 1/K correction the paper's Eq. 19 writes).
        noise: relative size of the tie-breaking noise added after scaling (0: none).
        seed: seed of that noise (``numpy.random.RandomState``), as scikit-learn's random_state.
        workers: threads for the neighbour searches (-1: all cores).
        algorithm: ``"brute"`` (exhaustive, compiled with numba: fastest in many dimensions),
            ``"kdtree"`` (scipy cKDTree k-NN, scikit-learn KDTree counts: fastest in few
            dimensions at large n) or ``"auto"`` (picks by n and dx + dy). Both are exact and
            give the same counts (tested).

    Returns:
        The estimate; not clipped at zero (independent samples give values near 0 of either sign).

    Raises:
        DataError: shapes differ, n <= k, non-finite values, or a constant column.
        ConfigError: k, estimator, noise or workers out of range.
    """
    n = np.shape(x)[0] if np.ndim(x) else 0
    _check_config(k, n, estimator, noise, workers)
    if algorithm not in ("auto", "brute", "kdtree"):
        raise ConfigError(f"algorithm must be 'auto', 'brute' or 'kdtree'; got {algorithm!r}")
    xs, ys = prepare_samples(x, y, noise=float(noise), seed=seed)
    return _ksg(xs, ys, int(k), int(estimator), int(workers), algorithm)


def mutual_information_grouped(
    s: object,
    s_hat: object,
    k: int = 11,
    groups: Mapping[str, slice] = GROUPS,
    *,
    estimator: int = 1,
    noise: float = 1e-10,
    seed: int | None = 0,
    workers: int = 1,
    algorithm: str = "auto",
) -> dict[str, float]:
    """The paper's grouped mutual information (Eq. 19): I(S^g; Ŝ^g) per feature group, and their sum.

    Args:
        s: (n, 9) actual signal (columns position xyz, velocity xyz, force xyz).
        s_hat: (n, 9) predicted signal, row-aligned with ``s``.
        k, estimator, noise, seed, workers, algorithm: as in :func:`mutual_information`.
        groups: group name -> column slice (default: position / velocity / force).

    Returns:
        ``{group: I_g (nats) for each group, "total": Σ_g I_g}``. See the module docstring
        for how this maps onto Eq. 19. A group whose columns are constant in ``s`` or
        ``s_hat`` (e.g. force in free air) raises :class:`DataError`: leave it out of
        ``groups``.
    """
    sa = _as_2d(s, "s")
    sh = _as_2d(s_hat, "s_hat")
    if sa.shape != sh.shape:
        raise DataError(f"s and s_hat must have the same shape; got {sa.shape} and {sh.shape}")
    if "total" in groups:
        raise ConfigError("a group may not be named 'total' (that key holds the sum)")
    out: dict[str, float] = {}
    for name, cols in groups.items():
        part_s, part_h = sa[:, cols], sh[:, cols]
        if part_s.ndim != 2 or part_s.shape[1] == 0:
            raise ConfigError(f"group {name!r} selects no columns of the {sa.shape[1]} given ({cols!r})")
        try:
            out[name] = mutual_information(
                part_s, part_h, k, estimator=estimator, noise=noise, seed=seed, workers=workers,
                algorithm=algorithm,
            )
        except DataError as err:
            raise DataError(f"group {name!r}: {err}") from None
    out["total"] = float(sum(out.values()))
    logger.debug("grouped KSG MI (k=%d, estimator %d): %s", k, estimator, out)
    return out
