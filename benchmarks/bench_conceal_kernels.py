"""Per-tick cost of the predict helper's concealers, beside hold and PyTorch eager, one thread.

Each method is fitted on a simulated dataset and its ConcealKernel runs as a receiver
(:func:`lefo.conceal.pydriver.receive`, the replay's boundary) over the test part with 10 %
Gilbert–Elliott loss (mean burst 20). Every tick is one compiled call timed alone from Python
with ``perf_counter_ns`` (so the Python → numba dispatch is included: a compiled receiver loop
pays less): ``observe`` on a received row, ``predict`` on a lost one. Each receiver is told
which of its own rows its side's sender sent in the simulated run (``k_sent``, the closed
loop's log: the forward deadband for the human side, the backward one for the robot side), so
the robot side's replica reads the log as in the loop.
Printed: median and p99 in µs (an observe may run a shadow prediction: ridge-direct's online
gate on the human side), the median of a run's first concealed row alone (where a
network or a segment fit runs once per run, the cost the p99 shows), and PyTorch eager's median (the paper's default-size network,
batch 1, ``no_grad``) over each method's median predict tick, measured in the same run.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/bench_conceal_kernels.py
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

import lefo
from lefo.conceal.kernel import hold_kernel
from lefo.conceal.pydriver import Timings, receive
from lefo.features import OTHER_SIDE
from lefo.model.nets import DEFAULT_DEPTH, build_network
from lefo.network.loss import ge_parameters, gilbert_elliott_loss
from lefo.predictors.contact import ContactModel
from lefo.predictors.direct import DirectRidge
from lefo.predictors.direct_net import DirectNet
from lefo.predictors.mirror import MirrorModel
from lefo.predictors.reach import ReachModel
from lefo.sim import simulate_full
from lefo.windows import WindowSpec

METHODS = {"human": {"ridge-direct": DirectRidge, "contact": ContactModel, "mirror": MirrorModel, "lefo-direct": DirectNet},
           "robot": {"ridge-direct": DirectRidge, "reach": ReachModel, "lefo-direct": DirectNet}}


def tick_times(kern, own_true, rem_true, lost, sent, passes: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(observe ns, predict ns, predict horizon) of every tick of ``passes`` runs over the rows (the reference
    Python receiver, :mod:`lefo.conceal.pydriver`, each compiled call timed alone)."""
    timings = Timings(time.perf_counter_ns)
    for _ in range(passes):
        receive(kern, own_true, rem_true, lost, timings, robot_sees_own=True, sent=sent)  # as the closed loop has them
    return np.array(timings.observe_ns), np.array(timings.predict_ns), np.array(timings.predict_h)


def torch_eager_ns(side: str, repeats: int) -> float:
    spec = WindowSpec(side)
    out_dim = 9 if side == "human" else 18
    net = build_network(spec.input_dim, out_dim, DEFAULT_DEPTH[side]).eval()
    x = torch.zeros(1, spec.input_dim)
    clock = time.perf_counter_ns
    ns = []
    with torch.no_grad():
        for i in range(repeats + 50):
            t0 = clock()
            net(x)
            if i >= 50:
                ns.append(clock() - t0)
    return float(np.median(ns))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="tapping_max_stiffness_z")
    ap.add_argument("--passes", type=int, default=5)
    ap.add_argument("--horizons", type=int, default=64)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    sim = simulate_full(args.dataset, seed=0)
    train, val, test = sim.trace.split()
    start = sim.trace.split_indices()[1]
    sent = {"human": sim.sent_forward[start:], "robot": sim.sent_backward[start:]}  # each side's own sender
    lost = gilbert_elliott_loss(len(test), *ge_parameters(0.1, 20), 0.0, 1.0, np.random.default_rng(0))
    lost[:64] = False
    print(f"{args.dataset}, test part {len(test)} rows, 10 % GE loss mean burst 20, {args.passes} passes, "
          f"H = {args.horizons}; µs per tick (one compiled call timed from Python); the senders' logs send "
          f"{sent['human'].mean():.0%} (forward) and {sent['robot'].mean():.0%} (backward) of the rows\n")
    print("| side | method | observe median | observe p99 | predict median | predict p99 | first row median | torch eager / predict |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- |")
    for side, methods in METHODS.items():
        own, rem = test.side(side), test.side(OTHER_SIDE[side])
        spec = WindowSpec(side, 20)
        kernels = {"hold": hold_kernel(side)}
        for name, cls in methods.items():
            kernels[name] = cls(spec, horizons=args.horizons).fit(train, val).kernel()
        eager = torch_eager_ns(side, 2000)
        for name, kern in kernels.items():
            tick_times(kern, own, rem, lost, sent[side], 1)  # compile / warm up
            obs, pre, h = tick_times(kern, own, rem, lost, sent[side], args.passes)
            print(f"| {side} | {name} | {np.median(obs) / 1e3:.2f} | {np.percentile(obs, 99) / 1e3:.2f} | {np.median(pre) / 1e3:.2f} | "
                  f"{np.percentile(pre, 99) / 1e3:.2f} | {np.median(pre[h == 1]) / 1e3:.2f} | {eager / np.median(pre):.0f} × |")
        print(f"| {side} | torch eager (paper's network, batch 1) | | | {eager / 1e3:.1f} | | | 1 × |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
