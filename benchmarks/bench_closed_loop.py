"""Benchmark: the closed loop with concealers compiled in, against the bare simulator loop.

One dataset (tapping_max_stiffness_z at its default length) at 10 % Gilbert–Elliott loss, mean
burst 20, with the default transport; every receiver conceals with the named kernel on both
sides. Prints the wall time of the jitted loop (best of --repeat, after a warm-up that compiles or
loads it) and its ratio to the bare loop (plain deadband, hold, no loss) measured in the same run,
and the simulated seconds per wall-clock second. The learned concealer is LeFo's network at the
paper's size (12 / 8 hidden layers of 100 ReLU units; random weights: the cost does not depend on
what it learned), run by the lean kernel; lefo's concealers (``ridge-direct`` on both sides, and
the best pair ``mirror`` / ``reach``) are fitted as the sweep fits them, on what each receiver held
in a loss-free run of another seed, and read the senders' logs the loop keeps (``k_sent``);
``mirror`` carries its shadow of ``reach`` (:func:`lefo.conceal.shadow.pair_kernels`), as in
:func:`~lefo.conceal.loop.closed_loop_run`.

    .venv/bin/python benchmarks/bench_closed_loop.py [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import torch  # noqa: E402

from lefo.conceal.fitting import fit_on_loop  # noqa: E402
from lefo.conceal.loop import DEFAULT_TRANSPORT, closed_loop_run, lossy_link  # noqa: E402
from lefo.conceal.shadow import pair_kernels  # noqa: E402
from lefo.model.nets import build_network  # noqa: E402
from lefo.model.normalise import Normaliser  # noqa: E402
from lefo.model.predictor import LefoPredictor  # noqa: E402
from lefo.predictors.baselines import HoldLast  # noqa: E402
from lefo.predictors.var import VARPredictor  # noqa: E402
from lefo.sim import get_scenario, simulate  # noqa: E402
from lefo.sim.runner import run  # noqa: E402
from lefo.windows import WindowSpec  # noqa: E402

DATASET = "tapping_max_stiffness_z"


def _lefo(side: str, train) -> LefoPredictor:
    torch.manual_seed(0)
    spec = WindowSpec(side)
    norm = Normaliser.fit(spec.build(train.human, train.robot), spec, target="residual")
    net = build_network(spec.input_dim, 9 if side == "human" else 18, 12 if side == "human" else 8, 100, 0.0)
    return LefoPredictor(spec, net.eval(), norm)


def _best(fn, repeat: int) -> float:
    fn()  # warm-up: compile or load from numba's cache
    best = float("inf")
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeat", type=int, default=5)
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    train = simulate(DATASET, seed=100).split()[0]
    kernels = {
        "hold": {s: HoldLast(WindowSpec(s)).kernel() for s in ("human", "robot")},
        "var": {s: VARPredictor(WindowSpec(s), order=3).fit(train).kernel() for s in ("human", "robot")},
        "lefo (lean)": {s: _lefo(s, train).kernel() for s in ("human", "robot")},
    }
    ref = closed_loop_run(DATASET, None, seed=100, loss="none")  # what each receiver held, loss-free
    kernels["ridge-direct"] = {s: fit_on_loop("ridge-direct", s, ref) for s in ("human", "robot")}
    kernels["mirror / reach, no shadow"] = {"human": fit_on_loop("mirror", "human", ref),
                                            "robot": fit_on_loop("reach", "robot", ref)}
    kernels["mirror / reach"] = pair_kernels(kernels["mirror / reach, no shadow"])  # as closed_loop_run pairs them
    scenario = get_scenario(DATASET)
    link = lossy_link("gilbert_elliott", 0.1, 20.0)
    bare = _best(lambda: run(scenario, 0), args.repeat)
    sim_s = simulate(DATASET, seed=0).duration
    print(f"{DATASET}, {sim_s:.1f} s, 10 % GE loss, mean burst 20, transport {DEFAULT_TRANSPORT.scheme}")
    print(f"{'loop':<28} {'wall ms':>8} {'x bare':>7} {'sim s / wall s':>15}")
    print(f"{'bare (plain, hold, no loss)':<28} {bare * 1e3:>8.2f} {1.0:>7.2f} {sim_s / bare:>15.0f}")
    for name, ks in kernels.items():
        t = _best(lambda: run(scenario, 0, link=link, transport=DEFAULT_TRANSPORT, kernels=ks), args.repeat)
        print(f"{name:<28} {t * 1e3:>8.2f} {t / bare:>7.2f} {sim_s / t:>15.0f}")
    full = _best(lambda: closed_loop_run(DATASET, kernels["lefo (lean)"], seed=0, burst_mean=20.0), args.repeat)
    print(f"{'closed_loop_run, lefo':<28} {full * 1e3:>8.2f} {full / bare:>7.2f} {sim_s / full:>15.0f}"
          "   (lossy run + loss-free reference + scoring arrays)")
    conc = closed_loop_run(DATASET, kernels["lefo (lean)"], seed=0, burst_mean=20.0)
    print(f"concealed ticks in that run: human side {int(np.count_nonzero(conc.receivers['human'].concealed))}, "
          f"robot side {int(np.count_nonzero(conc.receivers['robot'].concealed))}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
