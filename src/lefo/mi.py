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

Two exact ways to find ε and the counts, with identical results wherever no two distances tie
(tested; the tie noise sees to that): ``"kdtree"`` (the
joint k-NN with scipy's cKDTree, p = ∞; the marginal counts with one vectorised radius query
each, scikit-learn's KDTree ``query_radius(count_only=True)``, 2–5× faster here than
cKDTree's ``query_ball_point(return_length=True)`` and the same numbers), and ``"brute"``
(an exhaustive numba kernel, vectorised over the other points: in 9 + 9 dimensions a
KD-tree prunes almost nothing and the plain passes are several times faster). The brute
kernel screens with float32 distances (eight per instruction) and decides every neighbour
and every count on the exact float64 distance wherever the screen's proven rounding bound
leaves a doubt, so it gives the float64 answer; about 0.21–0.28 s of CPU for n = 10 000 in
9 + 9 dimensions, see ``benchmarks/bench_ksg.py``. ``"auto"`` picks by n and dimension.
Neither path loops over samples in Python.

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
_BLOCK = 64  # points per block of the screening scans (a vectorised "any below?" per block)
_SUB = 8  # points per sub-block of a block that has one (one float32 vector)
_ULP32 = 2.0 ** -24  # unit roundoff of float32 (round to nearest)


def _screen_distances(pt: np.ndarray, i: int, out: np.ndarray) -> None:
    """out[j] = max_c |pt[c, j] − pt[c, i]| in float32 (pt is (d, n)); four coordinates per pass."""
    d, n = pt.shape
    for j0 in range(0, n, _CHUNK):
        j1 = min(n, j0 + _CHUNK)
        o = out[j0:j1]
        m = j1 - j0
        a0 = pt[0, i]
        r0 = pt[0, j0:j1]
        for j in range(m):
            o[j] = abs(r0[j] - a0)
        c = 1
        while c + 4 <= d:
            a0, a1, a2, a3 = pt[c, i], pt[c + 1, i], pt[c + 2, i], pt[c + 3, i]
            r0, r1, r2, r3 = pt[c, j0:j1], pt[c + 1, j0:j1], pt[c + 2, j0:j1], pt[c + 3, j0:j1]
            for j in range(m):
                o[j] = max(o[j], max(max(abs(r0[j] - a0), abs(r1[j] - a1)), max(abs(r2[j] - a2), abs(r3[j] - a3))))
            c += 4
        while c < d:
            a0 = pt[c, i]
            r0 = pt[c, j0:j1]
            for j in range(m):
                o[j] = max(o[j], abs(r0[j] - a0))
            c += 1


def _exact_distance(pt: np.ndarray, i: int, j: int) -> float:
    """max_c |pt[c, j] − pt[c, i]| in float64: the distance every count is decided on."""
    v = 0.0
    for c in range(pt.shape[0]):
        v = max(v, abs(pt[c, j] - pt[c, i]))
    return v


def _insert(best: np.ndarray, best_j: np.ndarray, v: float, j: int) -> float:
    """Insert (v, j) into the sorted buffer (after equal values: ties go to the lower index); the new worst."""
    p = best.shape[0] - 1
    while p > 0 and best[p - 1] > v:
        best[p] = best[p - 1]
        best_j[p] = best_j[p - 1]
        p -= 1
    best[p] = v
    best_j[p] = j
    return best[-1]


def _any_within(a: np.ndarray, b: np.ndarray, size: int, cut: np.float32) -> bool:
    """Whether max(a[t], b[t]) ≤ cut for some t < size (a fixed-size, vectorised test)."""
    hit = False
    for t in range(size):
        hit |= max(a[t], b[t]) <= cut
    return hit


def _band(radius: float, tol: float) -> tuple[np.float32, np.float32]:
    """float32 (lo, hi) around radius ± tol, widened past their own rounding (the band only grows).

    A screened distance below lo is inside radius for certain, above hi outside; the few in
    between (none, for most points) are decided on the exact distance (:func:`_settle`).
    """
    lo = radius - tol
    hi = radius + tol
    return np.float32(lo - 2.0 * _ULP32 * abs(lo)), np.float32(hi + 2.0 * _ULP32 * abs(hi))


def _screened_counts(dx: np.ndarray, dy: np.ndarray, lx: np.float32, hx: np.float32, ly: np.float32,
                     hy: np.float32) -> tuple[int, int, int, int]:
    """#{dx < lx}, #{dx ≤ hx}, #{dy < ly}, #{dy ≤ hy} in one pass.

    Summed as float32 ones and zeros per chunk (eight lanes per instruction; a chunk's sums are
    exact, far below 2²⁴), then as integers.
    """
    n = dx.shape[0]
    one = np.float32(1.0)
    zero = np.float32(0.0)
    bx = ux = by = uy = 0
    for j0 in range(0, n, _CHUNK):
        j1 = min(n, j0 + _CHUNK)
        a = dx[j0:j1]
        b = dy[j0:j1]
        sbx = sux = sby = suy = zero
        for t in range(j1 - j0):
            sbx += one if a[t] < lx else zero
            sux += one if a[t] <= hx else zero
            sby += one if b[t] < ly else zero
            suy += one if b[t] <= hy else zero
        bx += int(sbx)
        ux += int(sux)
        by += int(sby)
        uy += int(suy)
    return bx, ux, by, uy


def _settle(screen: np.ndarray, pt: np.ndarray, i: int, radius: float, lo: np.float32, hi: np.float32,
            strict: bool) -> int:
    """#{j: lo ≤ screen[j] ≤ hi and d(i, j) < radius (strict) or ≤ radius}, d exact."""
    n = screen.shape[0]
    full = n // _BLOCK * _BLOCK
    count = 0
    for j0 in range(0, n, _BLOCK):
        if j0 < full:
            hit = 0
            for j in range(j0, j0 + _BLOCK):
                hit += (screen[j] >= lo) & (screen[j] <= hi)
            if not hit:
                continue
        for j in range(j0, min(n, j0 + _BLOCK)):
            if lo <= screen[j] <= hi:
                e = _exact_distance(pt, i, j)
                count += (e < radius) if strict else (e <= radius)
    return count


def _settle_band(screen: np.ndarray, pt: np.ndarray, i: int, radius: float, lo: np.float32, hi: np.float32,
                 strict: bool, in_band: int, neighbours: np.ndarray) -> int:
    """The band's count; without a pass over all points when the band holds only neighbours.

    The radius is a distance to one of the k neighbours, so the band often holds just that
    neighbour: when as many of the k neighbours lie in the band as it holds points (in_band),
    they are all of them and their exact distances decide it; otherwise :func:`_settle` scans.
    """
    known = 0
    count = 0
    for q in range(neighbours.shape[0]):
        j = neighbours[q]
        if lo <= screen[j] <= hi:
            known += 1
            e = _exact_distance(pt, i, j)
            count += (e < radius) if strict else (e <= radius)
    if known == in_band:
        return count
    return _settle(screen, pt, i, radius, lo, hi, strict)


def _cut_above(v: float, tol: float) -> np.float32:
    """A float32 cut at least v + 2·tol (rounded up: the candidates only grow)."""
    c = np.float64(v) + 2.0 * tol
    return np.float32(c + 2.0 * _ULP32 * c)


def _seed_cut(dx: np.ndarray, dy: np.ndarray, neighbours: np.ndarray, tol: float) -> np.float32:
    """The cut from the previous point's k neighbours: k points within it bound w from above."""
    seed = np.float32(0.0)
    for q in range(neighbours.shape[0]):
        j = neighbours[q]
        seed = max(seed, max(dx[j], dy[j]))  # dy[i] = inf if i is one of them: no seed then
    return _cut_above(seed, tol)


def _screened_candidates(dx: np.ndarray, dy: np.ndarray, cut: np.float32, tol: float, cand: np.ndarray,
                         screen_best: np.ndarray, screen_j: np.ndarray) -> tuple[int, np.float32]:
    """Step 2 of :func:`_brute_counts`: (m, the final cut); cand[:m] holds, in index order, every
    j whose screened joint distance was within the running cut when the scan passed it."""
    n = dx.shape[0]
    full = n // _BLOCK * _BLOCK
    screen_best[:] = np.inf
    worst = screen_best[-1]
    m = 0
    for j0 in range(0, n, _BLOCK):
        j1 = min(n, j0 + _BLOCK)
        step = j1 - j0
        if j0 < full:  # one vectorised test per block, then per sub-block
            if not _any_within(dx[j0:j1], dy[j0:j1], _BLOCK, cut):
                continue
            step = _SUB
        for s0 in range(j0, j1, step):
            if step == _SUB and not _any_within(dx[s0:s0 + _SUB], dy[s0:s0 + _SUB], _SUB, cut):
                continue
            for j in range(s0, s0 + step):
                w = max(dx[j], dy[j])
                if w <= cut:
                    cand[m] = j
                    m += 1
                    if w < worst:
                        worst = _insert(screen_best, screen_j, w, j)
                        cut = min(cut, _cut_above(worst, tol))
    return m, cut


def _exact_neighbours(xt: np.ndarray, yt: np.ndarray, i: int, dx: np.ndarray, dy: np.ndarray, cand: np.ndarray,
                      m: int, cut: np.float32, best: np.ndarray, best_j: np.ndarray) -> float:
    """Step 3 of :func:`_brute_counts`: ε_i, and the k nearest in best_j, from the candidates
    within the final cut, on their exact joint distances in index order (ties to the lower index)."""
    best[:] = np.inf
    best_j[:] = -1
    eps = np.inf
    for q in range(m):
        j = cand[q]
        if max(dx[j], dy[j]) <= cut:
            e = max(_exact_distance(xt, i, j), _exact_distance(yt, i, j))
            if e < eps:
                eps = _insert(best, best_j, e, j)
    return eps


def _marginal_counts(xt: np.ndarray, yt: np.ndarray, i: int, dx: np.ndarray, dy: np.ndarray, eps: float,
                     neighbours: np.ndarray, estimator: int, tol_x: float, tol_y: float) -> tuple[int, int]:
    """Step 4 of :func:`_brute_counts`: (n_x(i), n_y(i)), on the screen in one pass and the bands
    radius ± tol decided exactly (the point itself is at distance 0 in both parts, and counted)."""
    if estimator == 1:
        # n_x(i) = #{j ≠ i: ‖x_i − x_j‖∞ < ε_i}, ε_i = the k-th joint distance
        rx = ry = eps
        strict = True
        self_in = 1 if eps > 0 else 0
    else:
        # ε_x(i), ε_y(i): extents of the k neighbours; n_x(i) = #{j ≠ i: ‖x_i − x_j‖∞ ≤ ε_x(i)}
        rx = 0.0
        ry = 0.0
        for q in range(neighbours.shape[0]):
            rx = max(rx, _exact_distance(xt, i, neighbours[q]))
            ry = max(ry, _exact_distance(yt, i, neighbours[q]))
        strict = False
        self_in = 1
    lx, hx = _band(rx, tol_x)
    ly, hy = _band(ry, tol_y)
    bx, ux, by, uy = _screened_counts(dx, dy, lx, hx, ly, hy)
    if ux > bx:
        bx += _settle_band(dx, xt, i, rx, lx, hx, strict, ux - bx, neighbours)
    if uy > by:
        by += _settle_band(dy, yt, i, ry, ly, hy, strict, uy - by, neighbours)
    return bx - self_in, by - self_in


def _brute_counts(xt: np.ndarray, yt: np.ndarray, x32: np.ndarray, y32: np.ndarray, tol_x: float, tol_y: float,
                  k: int, estimator: int, start: int, stop: int, nx: np.ndarray, ny: np.ndarray) -> None:
    """KSG marginal counts of points start … stop-1 by exhaustive search (xt (dx, n), yt (dy, n)).

    Exact, with a float32 screen: x32, y32 are the points (centred, cast to float32), and every
    screened distance is within tol_x (tol_y) of the exact float64 one (see :func:`_screens`).
    Per point i:

    1. the screened x- and y-distances to every point (vectorised passes over j, eight floats
       per instruction against four doubles); the screened joint distance is v = max(d_x, d_y);
    2. w, the k-th smallest v with j ≠ i (a sorted insertion buffer), and the candidates: every
       j with v ≤ w + 2·tol (tol = max(tol_x, tol_y)). The k points that give w are within
       w + tol exactly, so ε_i ≤ w + tol and every true neighbour screens at most w + 2·tol.
       One pass does both, against a running cut that only falls: blocks of 64 and then of 8
       points with no v within it are skipped by one vectorised test each. The cut starts at
       the previous point's k neighbours' largest v (+ 2·tol): k points within it bound w, and
       in a time series they are close, so few blocks are looked into;
    3. the candidates' exact joint distances, in index order through the same insertion
       buffer, give the k nearest neighbours and ε_i exactly (ties go to the lower index);
    4. both counts in one pass on the screen, and the band radius ± tol decided exactly.

    Same numbers as the KD-tree path, with no tree: in 9 + 9 dimensions a KD-tree prunes
    almost nothing and the plain passes are several times faster.
    """
    n = xt.shape[1]
    dx = np.empty(n, np.float32)
    dy = np.empty(n, np.float32)
    cand = np.empty(n, np.int64)  # candidates of one point, in index order
    screen_best = np.empty(k, np.float32)
    screen_j = np.empty(k, np.int64)
    best = np.empty(k)
    best_j = np.empty(k, np.int64)
    tol = max(tol_x, tol_y)
    for i in range(start, stop):
        _screen_distances(x32, i, dx)  # 1.
        _screen_distances(y32, i, dy)
        dy[i] = np.inf  # keeps the point itself out of its neighbours (restored below)
        cut = _seed_cut(dx, dy, best_j, tol) if i > start else np.float32(np.inf)
        m, cut = _screened_candidates(dx, dy, cut, tol, cand, screen_best, screen_j)  # 2.
        eps = _exact_neighbours(xt, yt, i, dx, dy, cand, m, cut, best, best_j)  # 3.
        dy[i] = 0.0
        nx[i], ny[i] = _marginal_counts(xt, yt, i, dx, dy, eps, best_j, estimator, tol_x, tol_y)  # 4.


# fast-math without "no NaNs / no infinities" (the buffers start at +inf): reassociation lets
# the reductions over j vectorise; the float64 decisions are exact operations either way.
_FAST = {"nsz", "arcp", "contract", "afn", "reassoc"}
try:  # compiled when numba is present (it is a dependency); the same code runs as Python otherwise
    import numba

    _screen_distances = numba.njit(nogil=True, fastmath=_FAST, cache=True)(_screen_distances)
    _exact_distance = numba.njit(nogil=True, cache=True)(_exact_distance)
    _insert = numba.njit(nogil=True, cache=True)(_insert)
    _band = numba.njit(nogil=True, cache=True)(_band)
    _screened_counts = numba.njit(nogil=True, fastmath=_FAST, cache=True)(_screened_counts)
    _any_within = numba.njit(nogil=True, fastmath=_FAST, cache=True)(_any_within)
    _settle = numba.njit(nogil=True, fastmath=_FAST, cache=True)(_settle)
    _settle_band = numba.njit(nogil=True, cache=True)(_settle_band)
    _cut_above = numba.njit(nogil=True, cache=True)(_cut_above)
    _seed_cut = numba.njit(nogil=True, cache=True)(_seed_cut)
    _screened_candidates = numba.njit(nogil=True, fastmath=_FAST, cache=True)(_screened_candidates)
    _exact_neighbours = numba.njit(nogil=True, cache=True)(_exact_neighbours)
    _marginal_counts = numba.njit(nogil=True, cache=True)(_marginal_counts)
    _brute_counts = numba.njit(nogil=True, fastmath=_FAST, cache=True)(_brute_counts)
    _HAVE_NUMBA = True
except ImportError:  # pragma: no cover - numba is in requirements.txt
    _HAVE_NUMBA = False


def _screens(pt: np.ndarray) -> tuple[np.ndarray, float]:
    """(float32 copy of the centred points (d, n), tol): |screened − exact distance| ≤ tol for every pair.

    Centring (on each coordinate's median) keeps the float32 values small whatever the offset;
    the distance is translation invariant. Error of a screened coordinate difference against
    the exact one: the centring's float64 rounding (≤ 2·2⁻⁵³·max|p|), the two float32 casts
    (≤ u·M each, u = 2⁻²⁴, M = max|centred|) and the float32 subtraction (≤ u·2M(1 + u)),
    so ≤ 4.01·u·M + 2⁻⁵²·max|p|; abs and max are exact. tol doubles that bound.
    """
    centred = pt - np.median(pt, axis=1, keepdims=True)
    m = float(np.abs(centred).max())
    a = float(np.abs(pt).max())
    tol = 2.0 * (4.01 * _ULP32 * m + 2.0 ** -52 * a) + 1e-300
    return np.ascontiguousarray(centred, dtype=np.float32), tol


def _counts_brute(xs: np.ndarray, ys: np.ndarray, k: int, estimator: int, workers: int) -> tuple[np.ndarray, np.ndarray]:
    n = xs.shape[0]
    xt = np.ascontiguousarray(xs.T)  # (dx, n): each coordinate contiguous for the passes over j
    yt = np.ascontiguousarray(ys.T)
    x32, tol_x = _screens(xt)
    y32, tol_y = _screens(yt)
    nx = np.empty(n, np.int64)
    ny = np.empty(n, np.int64)
    threads = (os.cpu_count() or 1) if workers == -1 else workers
    threads = max(1, min(threads, n // 256))
    run = (xt, yt, x32, y32, tol_x, tol_y, k, estimator)
    if threads == 1:
        _brute_counts(*run, 0, n, nx, ny)
    else:  # the kernel releases the GIL: split the points between threads
        bounds = np.linspace(0, n, threads + 1).astype(int)
        with ThreadPoolExecutor(threads) as pool:
            jobs = [pool.submit(_brute_counts, *run, int(a), int(b), nx, ny)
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
    if estimator == 1:
        # ε_i = 0 (k + 1 identical points, possible only without the tie noise): "< 0" counts
        # nothing, while the inclusive radius 0 would count the duplicates.
        nx[dist[:, k] == 0] = 0
        ny[dist[:, k] == 0] = 0
    return nx, ny


def _choose(algorithm: str, n: int, dims: int) -> str:
    """Pick the faster exact path (measured: the KD-tree wins in few dimensions at large n)."""
    if algorithm != "auto":
        return algorithm
    if not _HAVE_NUMBA:
        return "kdtree"
    # CPU seconds at n = 10 000 (benchmarks/bench_ksg.py): 9 + 9 dims brute 0.21-0.28, tree
    # 0.36-4.0 (data-dependent); 3 + 3 dims brute 0.13-0.18, tree 0.07-0.38 (a simulated trace's
    # groups favour the tree, Gaussians the brute kernel); n <= 3000: about equal or brute faster.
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
