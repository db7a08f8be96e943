"""Benchmark: how fast the closed-loop simulator makes the nine datasets.

Prints, per dataset, the samples, the wall time of ``lefo.simulate`` (best of --repeat, after
a warm-up call that compiles the jitted loop or loads it from numba's cache, reported
separately), and simulated seconds per wall-clock second; then the total for all nine
(goal: under 10 s on a 2-core machine). As a baseline measured in the same run, the same
loop body runs interpreted by Python (numba's ``py_func``; the proxy and deadband helpers it
calls stay compiled) on the first second of one dataset, and the speed-up of the fully
compiled loop over it is printed.

    .venv/bin/python benchmarks/bench_simulator.py [--repeat 3] [--seed 0]
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")


def _loop_inputs(name: str, seed: int, duration: float) -> tuple:
    """Run once and capture the arguments the runner passes to the jitted loop."""
    import lefo.sim.runner as runner
    from lefo.sim import get_scenario

    captured = {}
    compiled = runner.closed_loop

    def spy(*args):
        captured["args"] = args
        return compiled(*args)

    runner.closed_loop = spy
    try:
        runner.run(get_scenario(name), seed, duration)
    finally:
        runner.closed_loop = compiled
    return captured["args"]


def _cold_start_s() -> float:
    """Seconds for a fresh process to import lefo.sim and simulate 0.1 s with an empty numba
    cache, i.e. including the compilation of every jitted function of the loop."""
    code = ("import time; t = time.perf_counter(); from lefo.sim import simulate; "
            "simulate('holding', duration=0.1); print(time.perf_counter() - t)")
    with tempfile.TemporaryDirectory() as cache:
        env = dict(os.environ, NUMBA_CACHE_DIR=cache)
        out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                             check=True)
    return float(out.stdout.strip().splitlines()[-1])


def _fresh_outputs(args: tuple) -> tuple:
    """The same loop arguments with zeroed output arrays (the last N_OUTPUTS)."""
    import numpy as np

    from lefo.sim.loop import N_OUTPUTS

    return (*args[:-N_OUTPUTS], *(np.zeros_like(a) for a in args[-N_OUTPUTS:]))


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=3, help="timed runs per dataset (best is kept)")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    from lefo.sim import DATASETS, simulate
    from lefo.sim.loop import closed_loop

    cold = _cold_start_s()
    t0 = time.perf_counter()
    simulate("holding", seed=args.seed, duration=0.1)
    first = time.perf_counter() - t0
    stats = closed_loop.stats
    how = "loaded from numba's cache" if stats.cache_hits and not stats.cache_misses else "compiled"
    print(f"numba compile (fresh process, empty cache, imports included): {cold:.2f} s")
    print(f"first call in this process (jitted loop {how}): {first:.2f} s")
    print()
    print(f"{'dataset':<34} {'samples':>7} {'wall s':>8} {'sim s / wall s':>15}")
    total_wall = 0.0
    total_sim = 0.0
    for name, scenario in DATASETS.items():
        best = float("inf")
        for _ in range(max(1, args.repeat)):
            t0 = time.perf_counter()
            trace = simulate(name, seed=args.seed)
            best = min(best, time.perf_counter() - t0)
        total_wall += best
        total_sim += trace.duration
        print(f"{name:<34} {len(trace):>7d} {best:>8.4f} {trace.duration / best:>15.0f}")
    print(f"{'all nine':<34} {int(round(total_sim * 1000)):>7d} {total_wall:>8.4f} "
          f"{total_sim / total_wall:>15.0f}   (goal: total < 10 s; "
          f"{'met' if total_wall < 10 else 'NOT met'})")

    # baseline in the same run: the identical loop interpreted by Python
    name = next(iter(DATASETS))
    loop_args = _loop_inputs(name, args.seed, 1.0)
    t0 = time.perf_counter()
    closed_loop(*_fresh_outputs(loop_args))
    jit_s = time.perf_counter() - t0
    t0 = time.perf_counter()
    closed_loop.py_func(*_fresh_outputs(loop_args))
    py_s = time.perf_counter() - t0
    print()
    print(f"baseline, 1 s of {name}, loop only: Python loop body {py_s:.3f} s, numba {jit_s * 1e3:.2f} ms "
          f"-> speed-up x{py_s / jit_s:.0f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
