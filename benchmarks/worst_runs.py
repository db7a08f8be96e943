"""Which loss runs carry a closed-loop cell's concealment error, and what the other side was doing.

One sweep cell (dataset, seed, loss rate, mean burst; the sweep's transport, fits and guard), run
with a method and with hold on both receivers. For one receiver (``--side``), its concealed rows
are cut into runs (consecutive concealed rows) and each run is listed with its share of the cell's
squared error on one feature group (``--group``), its length, the share of its rows (and the two
before it) on which the *other* receiver was concealing too, the method's RMSE there against
hold's in the same run, and the largest true value's magnitude. ``--rows A B`` also prints the
rows A … B (every third): both receivers' states, the true and the used rows of that group, and,
for the operator side, the robot's position (z), the operator's (its goal) and the robot
receiver's concealment of it.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/worst_runs.py --source tapping_max_stiffness_z --seed 6 --burst 20
"""

from __future__ import annotations

import argparse

import numpy as np

from lefo.conceal.loop import DEFAULT_TRANSPORT
from lefo.conceal.sweep import SweepCell
from lefo.features import GROUPS
from lefo.realtime.sweep import closed_loop_runner
from lefo.sim import list_datasets


def main() -> None:
    names = [n for n, _ in list_datasets()]
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--source", choices=names, required=True)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rate", type=float, default=0.1, help="loss rate (default 0.1)")
    ap.add_argument("--burst", type=float, default=20.0, help="mean burst (default 20)")
    ap.add_argument("--method", default="mirror/reach", help="method, as the sweep names it (default mirror/reach)")
    ap.add_argument("--side", choices=("human", "robot"), default="human", help="the receiver (default human)")
    ap.add_argument("--group", choices=list(GROUPS), default="force", help="feature group (default force)")
    ap.add_argument("--top", type=int, default=8, help="runs listed (default 8)")
    ap.add_argument("--rows", type=int, nargs=2, metavar=("A", "B"), help="also print rows A … B")
    args = ap.parse_args()
    if not 0.0 < args.rate < 1.0 or args.burst < 1.0 or args.top < 1:
        ap.error(f"--rate must lie in (0, 1), --burst be >= 1 and --top >= 1; got {args.rate}, {args.burst}, {args.top}")
    cell = SweepCell(mode="closed-loop", source=args.source, seed=args.seed, rate=args.rate, burst=args.burst,
                     transport=DEFAULT_TRANSPORT.spec, methods=("hold", args.method))
    runs = {m: closed_loop_runner(cell, m) for m in ("hold", args.method)}
    cols = GROUPS[args.group]
    other = "robot" if args.side == "human" else "human"
    err = {}
    for m, run in runs.items():
        rec = run.receivers[args.side]
        err[m] = ((rec.used - rec.true)[:, cols] ** 2).sum(1)
        rows = rec.concealed & rec.scored
        print(f"{m}: {int(rows.sum())} concealed rows, {args.group} RMSE {np.sqrt(err[m][rows].mean()):.4f}")
    run = runs[args.method]
    rec, rec_o = run.receivers[args.side], run.receivers[other]
    idx = np.flatnonzero(rec.concealed & rec.scored)
    if idx.size == 0:
        return
    starts, lengths = rec.loss_runs()
    first = int(idx[0])  # the scored rows: those after the warm-up
    total = err[args.method][idx].sum()
    listed = []
    for s, e in zip(np.maximum(starts, first), starts + lengths - 1):
        if e < s:
            continue
        sl = slice(s, e + 1)
        listed.append((err[args.method][sl].sum() / total, s, e - s + 1, rec_o.concealed[max(s - 2, 0):e + 1].mean(),
                       np.sqrt(err[args.method][sl].mean()), np.sqrt(err["hold"][sl].mean()),
                       np.abs(rec.true[sl][:, cols]).max()))
    listed.sort(reverse=True)
    print(f"runs of {args.side}'s concealed rows by their share of {args.method}'s squared {args.group} error:")
    for share, s, n, both, rmse, hold, top in listed[:args.top]:
        print(f"  share {share:.2f}  rows {s}-{s + n - 1} ({n})  {other} concealing on {both:.2f} of them  "
              f"RMSE {rmse:.3f} (hold {hold:.3f})  largest |true| {top:.2f}")
    if args.rows:
        a, b = args.rows
        tr, rr = run.trace, run.receivers["robot"]
        for t in range(max(a, 0), min(b, len(rec)), 3):
            line = (f"  {t}: {args.side} {'C' if rec.concealed[t] else '-'} {other} {'C' if rec_o.concealed[t] else '-'}  "
                    f"true {np.round(rec.true[t, cols], 3)} used {np.round(rec.used[t, cols], 3)}")
            if args.side == "human":
                line += (f"  robot z {tr.robot[t, 2]:.4f} operator z {tr.human[t, 2]:.4f} "
                         f"robot's concealment z {rr.used[t, 2]:.4f}")
            print(line)


if __name__ == "__main__":
    main()
