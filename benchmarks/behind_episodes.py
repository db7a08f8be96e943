"""Are the robot receiver's loss runs memoryless? The chance that ``mirror``'s shadow weighs the
robot's concealment with, p = exp(−(r − s)/m) (:mod:`lefo.conceal.k_behind`), assumes that how long
an episode has lasted says nothing about how long it goes on.

For one dataset, loss rate and mean burst, closed-loop runs with hold on both receivers (the
sweep's transport) over ``--seeds`` seeds: the robot receiver's runs of concealed rows (its
episodes of being behind on the operator's stream), and for each elapsed length e the mean
remaining length of the runs that lasted longer than e. Memoryless: the same mean whatever e.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/behind_episodes.py --source tapping_max_stiffness_z --burst 20
"""

from __future__ import annotations

import argparse

import numpy as np

from lefo.conceal.loop import DEFAULT_TRANSPORT, closed_loop_run
from lefo.network.transport import TransportConfig
from lefo.sim import list_datasets

ELAPSED = (0, 5, 10, 20, 40, 60)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", choices=[n for n, _ in list_datasets()], default="tapping_max_stiffness_z")
    ap.add_argument("--rate", type=float, default=0.1, help="loss rate (default 0.1)")
    ap.add_argument("--burst", type=float, default=20.0, help="mean burst, > 1 (default 20)")
    ap.add_argument("--seeds", type=int, default=4, help="seeds 0 … N − 1 (default 4)")
    args = ap.parse_args()
    if not 0.0 < args.rate < 1.0 or args.burst <= 1.0 or args.seeds < 1:
        ap.error(f"--rate must lie in (0, 1), --burst be > 1 and --seeds >= 1; got {args.rate}, {args.burst}, {args.seeds}")
    lengths = np.concatenate([
        closed_loop_run(args.source, None, seed=seed, loss="gilbert_elliott", loss_rate=args.rate, burst_mean=args.burst,
                        transport=TransportConfig.parse(DEFAULT_TRANSPORT.spec)).receivers["robot"].loss_runs()[1]
        for seed in range(args.seeds)])
    print(f"{args.source}, {args.rate:.0%} loss, mean burst {args.burst:g}, {args.seeds} seeds: {lengths.size} runs, "
          f"mean length {lengths.mean():.1f} rows, median {np.median(lengths):.0f}")
    for e in ELAPSED:
        longer = lengths[lengths > e]
        rest = f"{np.mean(longer - e):.1f}" if longer.size else "-"
        print(f"  lasted more than {e:3d} rows: {longer.size:4d} runs, mean remaining {rest} rows")


if __name__ == "__main__":
    main()
