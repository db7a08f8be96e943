"""Does the game help? LeFo-direct against its MSE twin in the closed loop, over training seeds.

Per dataset: ridge-direct (the skip path) is fitted once per side on what each receiver held in
seed 0's loss-free closed-loop run (the sweep's rule, lefo.conceal.fitting); then for each
training seed s = 0 … S−1 both networks (``lefo-direct``: the game's utilities, ``mse-direct``:
MSE) are trained on the same parts from the same initialisation, and each pair of receivers
(the same method on both sides) runs in the closed loop at 10 % Gilbert–Elliott loss, mean
bursts 5 and 20, loop seeds 1 … L, beside hold/hold and ridge-direct/ridge-direct. Per training
seed: RMSE on the concealed rows over hold's per group, both sides, mean over datasets and
bursts; then the difference lefo-direct − mse-direct per seed, its mean, its standard
deviation over seeds and the mean's standard error (negative: the game is better).

    PYTHONPATH=src OMP_NUM_THREADS=1 nice -n 10 python benchmarks/ablation_direct_net.py --seeds 10
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from conceal_closed_loop import sq_errors
from lefo.conceal.kernel import hold_kernel
from lefo.conceal.loop import closed_loop_run, reference_run
from lefo.features import GROUPS, SIDES
from lefo.network.transport import TransportConfig
from lefo.predictors.direct import DirectRidge
from lefo.predictors.direct_net import DirectNet
from lefo.predictors.receiver import loop_parts
from lefo.windows import WindowSpec

BURSTS = (5, 20)
NETS = ("lefo", "mse")


def loop_errors(dataset: str, kernels: dict[str, object], loop_seeds: int, transport, refs) -> np.ndarray:
    """(burst, side, group) summed squared errors of one pair of kernels over the loop seeds."""
    out = np.zeros((len(BURSTS), len(SIDES), len(GROUPS)))
    for s in range(1, loop_seeds + 1):
        for bi, b in enumerate(BURSTS):
            run = closed_loop_run(dataset, kernels, seed=s, loss="gilbert_elliott", loss_rate=0.1,
                                  burst_mean=float(b), reference=refs[s], transport=transport)
            for si, side in enumerate(SIDES):
                out[bi, si] += sq_errors(run, side)
    return out


def ratio(err: np.ndarray, hold: np.ndarray) -> np.ndarray:
    return np.where(hold > 0, np.sqrt(err / np.where(hold > 0, hold, 1.0)), np.nan)


def evaluate(dataset: str, seeds: int, loop_seeds: int, horizons: int, transport) -> dict[str, np.ndarray]:
    """Ratios to hold (burst, side, group): ``ridge`` and per method (seed, burst, side, group)."""
    fit_ref = closed_loop_run(dataset, None, seed=0, loss="none", transport=transport)
    parts = {side: loop_parts(fit_ref, side) for side in SIDES}
    refs = {s: reference_run(dataset, seed=s, transport=transport) for s in range(1, loop_seeds + 1)}
    ridge = {side: DirectRidge(WindowSpec(side, 20), horizons=horizons).fit_parts(*parts[side]) for side in SIDES}
    hold = loop_errors(dataset, {side: hold_kernel(side) for side in SIDES}, loop_seeds, transport, refs)
    out = {"ridge": ratio(loop_errors(dataset, {s: ridge[s].kernel() for s in SIDES}, loop_seeds, transport, refs), hold)}
    for method in NETS:
        rows = []
        for seed in range(seeds):
            kernels = {side: DirectNet(WindowSpec(side, 20), method=method, horizons=horizons, seed=seed)
                       .fit_parts(*parts[side], skip=ridge[side]).kernel() for side in SIDES}
            rows.append(ratio(loop_errors(dataset, kernels, loop_seeds, transport, refs), hold))
        out[method] = np.stack(rows)
    return out


def fmt(v) -> str:
    return " / ".join("—" if np.isnan(x) else f"{x:.3f}" for x in v)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", default="tapping_max_stiffness_z,drag_max_stiffness_y,horizontal_movement_fast",
                    help="comma-separated datasets (default: three, ~4 min of CPU; all nine: ~13 min)")
    ap.add_argument("--seeds", type=int, default=10, help="training seeds per method")
    ap.add_argument("--loop-seeds", type=int, default=3, help="closed-loop runs per burst and trained pair")
    ap.add_argument("--horizons", type=int, default=20)
    ap.add_argument("--transport", default="ack:keepalive_ms=1")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    datasets = [d for d in args.datasets.split(",") if d]
    transport = TransportConfig.parse(args.transport)
    t0, cpu0 = time.perf_counter(), time.process_time()
    res = {}
    for ds in datasets:
        res[ds] = evaluate(ds, args.seeds, args.loop_seeds, args.horizons, transport)
        print(f"# {ds} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(f"closed loop, 10 % GE loss, mean bursts {BURSTS}, transport {args.transport}, loop seeds 1-{args.loop_seeds}, "
          f"H {args.horizons}, {args.seeds} training seeds; datasets {', '.join(datasets)}; RMSE on concealed rows / "
          "hold-hold's (position / velocity / force), mean over datasets and bursts; pair = the same method on both sides\n")
    print("| side | ridge-direct | lefo-direct (mean ± sd over seeds) | mse-direct (mean ± sd) | lefo − mse per seed: mean | sd | s.e. of mean |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for si, side in enumerate(SIDES):
        ridge = np.nanmean([res[d]["ridge"][:, si] for d in datasets], axis=(0, 1))
        per_seed = {m: np.nanmean(np.stack([res[d][m][:, :, si] for d in datasets]), axis=(0, 2)) for m in NETS}
        diff = per_seed["lefo"] - per_seed["mse"]  # (seeds, group)
        cells = [fmt(ridge)]
        for m in NETS:
            cells.append(" / ".join(f"{a:.3f} ± {b:.3f}" for a, b in zip(per_seed[m].mean(0), per_seed[m].std(0, ddof=1))))
        cells += [fmt(diff.mean(0)), fmt(diff.std(0, ddof=1)), fmt(diff.std(0, ddof=1) / np.sqrt(len(diff)))]
        print(f"| {side} | " + " | ".join(cells) + " |")
    print("\nper dataset (mean over seeds and bursts):\n")
    print("| dataset | side | ridge-direct | lefo-direct | mse-direct |")
    print("| --- | --- | --- | --- | --- |")
    for ds in datasets:
        for si, side in enumerate(SIDES):
            print(f"| {ds} | {side} | {fmt(np.nanmean(res[ds]['ridge'][:, si], axis=0))} | "
                  + " | ".join(fmt(np.nanmean(res[ds][m][:, :, si], axis=(0, 1))) for m in NETS) + " |")
    print(f"\n({time.perf_counter() - t0:.0f} s wall, {time.process_time() - cpu0:.0f} s CPU)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
