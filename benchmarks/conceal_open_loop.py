"""Open-loop concealment with the information boundary, for the predict helper's methods.

Until the closed loop (lefo.conceal) measures them, this is the yardstick of issue 11's
concealers: each dataset of lefo.sim (seed 0) is split chronologically (70/10/20); every
method is fitted on the training part (validation part for its ridge strength, shrinkage and
gates) and then run as a receiver over the test part, through the concealer protocol's three
compiled calls only (k_reset, k_observe, k_predict), with packet loss drawn on the remote
stream:

- robot side: during a loss run it sees none of its own samples (o = j);
- human side: its own position and velocity up to the concealed row (o = r), and as its own
  force the force its device displays, i.e. the concealment itself (never the true one);
- a concealed row is stored in the receiver's remote ring (later windows see it).

Loss: Bernoulli 10 % (mean burst 1) and Gilbert–Elliott 10 % with mean bursts 5 and 20, over
``--seeds`` loss seeds. Printed: RMSE on concealed rows over hold's, per dataset, side,
feature group and burst (hold runs in the same loop, on the same losses).

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/conceal_open_loop.py --methods ridge-direct
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numba as nb
import numpy as np

import lefo
from lefo.conceal.kernel import MAX_HORIZON, RING, hold_kernel, k_observe, k_predict, k_reset
from lefo.features import GROUPS, OTHER_SIDE, SIDES
from lefo.network.loss import bernoulli_loss, ge_parameters, gilbert_elliott_loss
from lefo.predictors.contact import ContactModel
from lefo.predictors.direct import DirectRidge
from lefo.predictors.reach import ReachModel
from lefo.windows import WindowSpec

#: The methods this harness fits by name (the registry's names; until lefo.registry lands).
METHODS = {"ridge-direct": {"human": DirectRidge, "robot": DirectRidge},
           "contact": {"human": ContactModel}, "reach": {"robot": ReachModel}}

BURSTS = (1, 5, 20)
RATE = 0.10
WARM = 64  # rows never lost at the start of the test part (history for every window)


@nb.njit(cache=True)
def run_receiver(kind, ip, fp, wp, st, sw, si, own_true, rem_true, lost, human, used):  # pragma: no cover
    """One receiver over a trace part: used (n, 9) the remote values it had at each row."""
    n = own_true.shape[0]
    own = np.zeros((RING, 9))
    rem = np.zeros((RING, 9))
    out = np.zeros(9)
    k_reset(kind, ip, fp, wp, st, sw, si)
    j = -1
    for t in range(n):
        tt = t % RING
        for f in range(9):
            own[tt, f] = own_true[t, f]
        if not lost[t] or j < 0:
            for f in range(9):
                rem[tt, f] = rem_true[t, f]
            j = t
            k_observe(kind, ip, fp, wp, st, sw, si, own, rem, j, t)
        else:
            o = t if human else j
            if t - j <= MAX_HORIZON:
                k_predict(kind, ip, fp, wp, st, sw, si, own, rem, j, o, t, out)
            for f in range(9):
                rem[tt, f] = out[f]
            if human:  # the device displays the concealed force: that is the own force now
                for f in range(6, 9):
                    own[tt, f] = out[f]
        for f in range(9):
            used[t, f] = rem[tt, f]


def loss_mask(n: int, burst: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    lost = bernoulli_loss(n, RATE, rng) if burst == 1 else gilbert_elliott_loss(n, *ge_parameters(RATE, burst), 0.0, 1.0, rng)
    lost[:WARM] = False
    return lost


def conceal_errors(kern, own, rem, lost) -> np.ndarray:
    """(3,) summed squared error per group on the lost rows, and the count."""
    st, sw, si = kern.buffers()
    used = np.zeros_like(rem)
    run_receiver(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, own, rem, lost, kern.side == "human", used)
    err = (used - rem)[lost] ** 2
    return np.array([err[:, g].sum() for g in GROUPS.values()]), int(lost.sum()) * 3


def evaluate(dataset: str, methods: list[str], seeds: int, window: int, horizons: int) -> dict:
    trace = lefo.simulate(dataset, seed=0)
    train, val, test = trace.split()
    res: dict = {}
    for side in SIDES:
        spec = WindowSpec(side, window)
        kernels = {"hold": hold_kernel(side)}
        for name in methods:
            if side in METHODS[name]:
                kernels[name] = METHODS[name][side](spec, horizons=horizons).fit(train, val).kernel()
        own, rem = test.side(side), test.side(OTHER_SIDE[side])
        for burst in BURSTS:
            sums = {name: np.zeros(3) for name in kernels}
            for s in range(seeds):
                lost = loss_mask(len(test), burst, 1000 * burst + s)
                for name, kern in kernels.items():
                    e, _ = conceal_errors(kern, own, rem, lost)
                    sums[name] += e
            for name in kernels:
                if name == "hold":
                    continue
                # a group hold conceals without error (free-air force: 0) has no ratio
                ratio = np.where(sums["hold"] > 0, np.sqrt(sums[name] / np.where(sums["hold"] > 0, sums["hold"], 1.0)), np.nan)
                res[(side, burst, name)] = ratio
    return res


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--methods", default="ridge-direct")
    ap.add_argument("--datasets", default=",".join(n for n, _ in lefo.list_datasets()))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--window", type=int, default=20)
    ap.add_argument("--horizons", type=int, default=64)
    ap.add_argument("--json", default=None, help="also write the ratios here")
    args = ap.parse_args(argv)
    methods = [m for m in args.methods.split(",") if m]
    datasets = [d for d in args.datasets.split(",") if d]
    table: dict = {}
    t0 = time.perf_counter()
    for ds in datasets:
        for key, ratio in evaluate(ds, methods, args.seeds, args.window, args.horizons).items():
            table[(ds, *key)] = ratio
        print(f"# {ds} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(f"open loop, {RATE:.0%} loss, {args.seeds} loss seeds, window {args.window}, H {args.horizons}; "
          "RMSE on concealed rows / hold's (position / velocity / force)\n")
    for name in methods:
        print(f"## {name}\n")
        print("| dataset | side | burst 1 | burst 5 | burst 20 |")
        print("| --- | --- | --- | --- | --- |")
        for side in SIDES:
            if not any((d, side, 1, name) in table for d in datasets):
                continue
            for ds in datasets + ["mean"]:
                cells = []
                for burst in BURSTS:
                    if ds == "mean":
                        r = np.nanmean([table[(d, side, burst, name)] for d in datasets], axis=0)
                    else:
                        r = table[(ds, side, burst, name)]
                    cells.append(" / ".join("—" if np.isnan(v) else f"{v:.2f}" for v in r))
                print(f"| {ds} | {side} | " + " | ".join(cells) + " |")
            worst = max(np.nanmax(table[(d, side, b, name)]) for d in datasets for b in BURSTS)
            print(f"| worst cell | {side} | {worst:.2f} | | |")
        print()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"|".join(map(str, k)): list(map(float, v)) for k, v in table.items()}, fh, indent=1)
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
