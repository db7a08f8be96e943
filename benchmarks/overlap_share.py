"""Where does a closed-loop concealer's error come from: rows where only this side's stream was
lost, or rows where the other direction was lost too?

In the closed loop each side's rows depend on what it received from the other. A robot row the
operator side conceals shows the robot following the operator's stream; while the robot's
receiver is itself concealing that stream (a forward loss overlapping the backward one), the
robot follows its own concealment of the operator instead, which no operator-side model sees.
Where the forward loss began first, an acknowledgement can have told the operator side (the
``ack`` transport, ``mirror``'s behind rule); where the backward loss began first, nothing on the
operator side can know. The same holds the other way round for the robot side (the human row's
force is what the operator's device displays: the operator side's concealment while it conceals).

For each dataset, mean burst and seed at 10 % loss this runs the sweep's own closed-loop cells
(:func:`lefo.realtime.sweep.closed_loop_runner`, the fits of the sweep) with ``--method`` and with
hold, and splits each side's concealed rows into

- **single**: the other side's receiver held real rows over the link's lag (``--lag`` rows);
- **other first**: the other direction's loss run began at least ``--lag`` rows before this
  side's (an acknowledgement can have said so);
- **this first**: it did not (nothing this side receives can have said so).

Printed, per side and group: the share of concealed rows and of the method's squared error in
each class, the RMSE over hold's in each class and over all rows (pooled over seeds and the
listed datasets; the sweep's own table means per-seed ratios, so its numbers differ a little),
and the ratio with the overlapping rows left out: how far the method gets where only its own
stream is lost. ``--out`` writes the tables as Markdown.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/overlap_share.py --jobs 2 \\
        --out benchmarks/results/overlap_share.md
"""

from __future__ import annotations

import argparse
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

from lefo.conceal.sweep import BASELINE, SweepCell
from lefo.features import GROUPS, OTHER_SIDE, SIDES
from lefo.realtime import sweep as rs
from lefo.sim import list_datasets

CLASSES = ("single", "other first", "this first")
TRANSPORT = "ack:keepalive_ms=1"


def run_starts(horizon: np.ndarray) -> np.ndarray:
    """For each row, the first row of the loss run it is in (−1 where it is not concealed), from a
    receiver's ``horizon`` (k = 1, 2, … inside a loss run, 0 elsewhere: :class:`~lefo.conceal.run.ReceiverRun`)."""
    return np.where(horizon > 0, np.arange(len(horizon)) - horizon + 1, -1)


def classify(this: np.ndarray, other: np.ndarray, lag: int) -> np.ndarray:
    """0 single, 1 other first, 2 this first, for every row (meaningful where ``this`` conceals),
    from the two receivers' ``horizon`` arrays.

    ``other`` counts at row t when it conceals at any of rows t − lag … t; its loss run is the
    latest of those rows' runs."""
    n = len(this)
    near = np.zeros(n, dtype=bool)
    other_start = np.full(n, -1)
    starts = run_starts(other)
    for back in range(lag + 1):
        near[back:] |= other[:n - back] > 0
        other_start[back:] = np.maximum(other_start[back:], starts[:n - back])
    out = np.where(other_start + lag <= run_starts(this), 1, 2)
    return np.where(near, out, 0)


def dataset_sums(dataset: str, method: str, bursts: tuple[float, ...], seeds: int, lag: int) -> dict:
    """Squared errors and row counts per (burst, side, group, class), for the method and hold."""
    sums: dict = {}
    for burst in bursts:
        for seed in range(seeds):
            cell = SweepCell("closed-loop", dataset, seed, 0.10, burst, TRANSPORT, (BASELINE, method), guard=0.5)
            runs = {m: rs.closed_loop_runner(cell, m) for m in (BASELINE, method)}
            for side in SIDES:
                for m, run in runs.items():
                    rec, other = run.receivers[side], run.receivers[OTHER_SIDE[side]]
                    cls = classify(rec.horizon, other.horizon, lag)
                    rows = rec.concealed & rec.scored
                    for group, cols in GROUPS.items():
                        se = ((rec.used[:, cols] - rec.true[:, cols]) ** 2).sum(axis=1)
                        for k in range(len(CLASSES)):
                            mask = rows & (cls == k)
                            acc = sums.setdefault((burst, side, group, k, m), [0.0, 0])
                            acc[0] += float(se[mask].sum())
                            acc[1] += int(mask.sum())
    return sums


def merged(parts: list[dict]) -> dict:
    out: dict = {}
    for part in parts:
        for key, (se, n) in part.items():
            acc = out.setdefault(key, [0.0, 0])
            acc[0] += se
            acc[1] += n
    return out


def _ratio(se_m: float, se_h: float) -> float:
    return se_m ** 0.5 / se_h ** 0.5 if se_h > 0 else float("nan")


def table(sums: dict, method: str, bursts: tuple[float, ...]) -> list[str]:
    lines = ["| burst | side | group | rows: single / other first / this first | method's squared error: "
             "single / other first / this first | RMSE / hold: single / other first / this first | all rows | "
             "single rows only |", "| --- | --- | --- | --- | --- | --- | --- | --- |"]
    for burst in bursts:
        for side in SIDES:
            for group in GROUPS:
                get = {(k, m): sums.get((burst, side, group, k, m), [0.0, 0]) for k in range(3) for m in (BASELINE, method)}
                n = np.array([get[(k, method)][1] for k in range(3)], dtype=float)
                se_m = np.array([get[(k, method)][0] for k in range(3)])
                se_h = np.array([get[(k, BASELINE)][0] for k in range(3)])
                if n.sum() == 0 or se_h.sum() == 0:
                    continue
                share_n = n / n.sum()
                share_e = se_m / se_m.sum() if se_m.sum() > 0 else np.zeros(3)
                per = [_ratio(se_m[k], se_h[k]) for k in range(3)]
                lines.append(f"| {burst:g} | {side} | {group} | " + " / ".join(f"{v:.2f}" for v in share_n)
                             + " | " + " / ".join(f"{v:.2f}" for v in share_e) + " | "
                             + " / ".join(f"{v:.2f}" for v in per)
                             + f" | {_ratio(se_m.sum(), se_h.sum()):.3f} | {_ratio(se_m[0], se_h[0]):.3f} |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--method", default="mirror/reach", help="HUMAN/ROBOT pair or one method (default mirror/reach)")
    ap.add_argument("--seeds", type=int, default=4, help="seeds 0 … N−1 (default 4)")
    ap.add_argument("--bursts", type=float, nargs="+", default=[5.0, 20.0], help="mean bursts (default 5 20)")
    ap.add_argument("--lag", type=int, default=2, help="rows of the link's lag (default 2)")
    ap.add_argument("--datasets", nargs="+", default=None, help="default: every simulated dataset")
    ap.add_argument("--jobs", type=int, default=1, help="worker processes, one dataset each (default 1)")
    ap.add_argument("--out", type=Path, default=None, help="write the table as Markdown here")
    ap.add_argument("--per-dataset", action="store_true", help="also print each dataset's table")
    args = ap.parse_args()
    datasets = args.datasets or [name for name, _ in list_datasets()]
    bursts = tuple(args.bursts)
    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=args.jobs) as pool:
        parts = list(pool.map(dataset_sums, datasets, [args.method] * len(datasets), [bursts] * len(datasets),
                              [args.seeds] * len(datasets), [args.lag] * len(datasets)))
    if args.per_dataset:
        for name, part in zip(datasets, parts):
            print(f"## {name}")
            print("\n".join(table(part, args.method, bursts)))
    lines = table(merged(parts), args.method, bursts)
    took = time.perf_counter() - t0
    print("\n".join(lines))
    print(f"({len(datasets)} datasets, {args.seeds} seeds, {took:.0f} s)")
    if args.out:
        head = [f"<!-- PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/overlap_share.py --method {args.method} "
                f"--seeds {args.seeds} --bursts {' '.join(f'{b:g}' for b in bursts)} --lag {args.lag} --jobs {args.jobs}"
                + (f" --datasets {' '.join(datasets)}" if args.datasets else "") + f" ({took:.0f} s) -->",
                f"Closed loop, 10 % loss, transport {TRANSPORT}, method {args.method} against hold in the same cells; "
                f"concealed rows pooled over {len(datasets)} datasets × {args.seeds} seeds. *single*: the other "
                "side's receiver held real rows over the link's lag; *other first*: the other direction's loss "
                "began first (an acknowledgement can have said so); *this first*: it did not.", ""]
        args.out.write_text("\n".join(head + lines) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
