"""Benchmark of the KSG estimator at n = 10 000 with 9 + 9 dimensions, on one core.

Usage: ``.venv/bin/python benchmarks/bench_ksg.py [--n 10000] [--repeats 3] [--no-kdtree]``

Prints, for three cases (a simulated trace's human features against their hold prediction,
y = x + noise, independent Gaussians), the time of the exhaustive compiled path
(``algorithm="brute"``, what ``"auto"`` picks in 18 dimensions) and of the KD-tree path, the
estimate (both paths must agree exactly), and the ratio to scikit-learn's
``mutual_info_regression`` on one one-dimensional pair of the same n, measured in the same
run. Goals: under 0.3 s (mission), under 0.5 s (issue 3), judged on CPU time (the wall time
on a shared machine includes waiting for the core; both are printed). Timings are medians
of the repeats after a warm-up call (the first call compiles the kernel; its time is printed).
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "NUMBA_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import statistics  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402

GOAL_S = 0.3
ISSUE_GOAL_S = 0.5


def _time(fn, repeats: int) -> tuple[float, float, float]:
    """(median wall seconds, median CPU seconds of this process, last value) of ``repeats`` calls.

    On a shared machine the wall time includes waiting for the core; the CPU time is what
    one uncontended core would take (the kernel runs on one thread).
    """
    wall, cpu, value = [], [], float("nan")
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        value = fn()
        wall.append(time.perf_counter() - t0)
        cpu.append(time.process_time() - c0)
    return statistics.median(wall), statistics.median(cpu), value


def _cases(n: int) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    import lefo

    rng = np.random.default_rng(0)
    trace = lefo.simulate("drag_max_stiffness_y", seed=0, duration=(n + 2000) / 1000.0)
    s = trace.human[1001:1001 + n]
    hold = trace.human[1000:1000 + n]  # the hold baseline's prediction of s
    x = rng.standard_normal((n, 9)) @ rng.standard_normal((9, 9)) * 0.3
    return {
        "simulated human side vs hold prediction": (s, hold),
        "y = x + noise (prediction vs truth)": (x, x + 0.1 * rng.standard_normal((n, 9))),
        "independent Gaussians": (rng.standard_normal((n, 9)), rng.standard_normal((n, 9))),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--n", type=int, default=10000, help="samples (default 10000)")
    parser.add_argument("--k", type=int, default=11, help="neighbours (default 11, the paper's)")
    parser.add_argument("--repeats", type=int, default=3, help="timed calls per case (median)")
    parser.add_argument("--no-kdtree", action="store_true", help="skip the (slow in 18-D) KD-tree path")
    args = parser.parse_args(argv)

    from sklearn.feature_selection import mutual_info_regression

    from lefo.mi import mutual_information, mutual_information_grouped

    n, k = args.n, args.k
    print(f"KSG benchmark: n = {n}, k = {k}, one thread (cpu_count = {os.cpu_count()}, "
          f"load average {os.getloadavg()[0]:.2f})")
    cases = _cases(n)

    # scikit-learn reference: one 1-D pair of the same length
    x1, y1 = cases["y = x + noise (prediction vs truth)"]
    x1, y1 = x1[:, 0], y1[:, 0]
    _, t_sk, v_sk = _time(lambda: mutual_info_regression(x1[:, None], y1, n_neighbors=k, random_state=0)[0],
                          args.repeats)
    _, t_1d, v_1d = _time(lambda: mutual_information(x1, y1, k), args.repeats)
    print(f"reference, 1-D pair (CPU time): scikit-learn {t_sk * 1e3:7.1f} ms (I = {v_sk:.6f});"
          f" lefo {t_1d * 1e3:7.1f} ms (I = {v_1d:.6f}), ratio {t_1d / t_sk:.2f}")

    t0 = time.perf_counter()
    mutual_information(*cases["independent Gaussians"], k, algorithm="brute")
    print(f"first call (compiles the kernel unless cached): {time.perf_counter() - t0:.2f} s")

    print(f"\n{'case (9 + 9 dims)':42s} {'brute wall':>10s} {'brute CPU':>10s} {'kdtree CPU':>10s} "
          f"{'I (nats)':>9s} {'CPU / sklearn 1-D':>18s}  goal (CPU)")
    worst = 0.0
    for name, (x, y) in cases.items():
        w_b, t_b, v_b = _time(lambda: mutual_information(x, y, k, algorithm="brute"), args.repeats)
        worst = max(worst, t_b)
        if args.no_kdtree:
            kd = "-"
        else:
            _, t_k, v_k = _time(lambda: mutual_information(x, y, k, algorithm="kdtree"), 1)
            if v_k != v_b:
                print(f"  MISMATCH: kdtree {v_k!r} != brute {v_b!r}")
                return 1
            kd = f"{t_k:10.3f}"
        ok = "ok" if t_b < GOAL_S else ("issue goal only" if t_b < ISSUE_GOAL_S else "MISSED")
        print(f"{name:42s} {w_b:10.3f} {t_b:10.3f} {kd:>10s} {v_b:9.4f} {t_b / t_sk:17.1f}x  {ok}")

    s, hold = cases["simulated human side vs hold prediction"]
    _, t_g, v_g = _time(lambda: mutual_information_grouped(s, hold, k), args.repeats)
    print(f"\ngrouped (Eq. 19: position, velocity, force, 3 + 3 each): {t_g:.3f} s CPU, "
          + ", ".join(f"{g} {v:.3f}" for g, v in v_g.items()))
    print(f"\nslowest 9 + 9 case: {worst:.3f} s CPU against the goals {GOAL_S} s (mission) and {ISSUE_GOAL_S} s (issue)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
