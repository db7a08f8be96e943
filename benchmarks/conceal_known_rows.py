"""The floor a receiver's ignorance sets under every concealer, closed loop, hold on both sides.

A row counts as concealed (:class:`lefo.conceal.run.ReceiverRun`) when the receiver concealed it
*or* held an older update than a loss-free channel would have given it. On the rows of the second
kind the receiver does not yet know a packet is missing (no later header has told it, and the
silence is shorter than the keep-alive slack), so it holds the last update as current and no
concealer is ever called. Printed per dataset, receiver and burst: the share of the scored
concealed rows the receiver did not know about, and the ratio to hold of a concealer that is
perfect on every row it knows about (its error there 0, hold's on the others):
sqrt(Σ_unknown e²_hold / Σ_all e²_hold) per group (position / velocity / force). No method can
go below it with this transport.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/conceal_known_rows.py --seeds 3
"""

from __future__ import annotations

import argparse
import time

import numpy as np

import lefo
from lefo.conceal.loop import DEFAULT_TRANSPORT, closed_loop_run, lossy_link
from lefo.features import GROUPS, SIDES
from lefo.network.transport import CURRENT, TransportConfig
from lefo.sim import get_scenario
from lefo.sim.runner import run

BURSTS = (1, 5, 20)
#: the direction each receiver receives
DIRECTION = {"human": "backward", "robot": "forward"}


def floor(dataset: str, seeds: int, burst: int, transport: TransportConfig) -> dict[str, tuple[float, np.ndarray]]:
    """Per receiver: (unknown share of the concealed rows, the floor per group)."""
    loss = "bernoulli" if burst == 1 else "gilbert_elliott"
    sums = {side: np.zeros((2, 3)) for side in SIDES}
    counts = {side: np.zeros(2) for side in SIDES}
    for s in range(1, seeds + 1):
        lr = closed_loop_run(dataset, None, seed=s, loss=loss, loss_rate=0.1, burst_mean=float(burst),
                             transport=transport)
        res = run(get_scenario(dataset), s, None, link=lossy_link(loss, 0.1, float(burst)), transport=transport)
        assert np.array_equal(res.trace.human, lr.trace.human)  # the same run, with its receiver states
        for side in SIDES:
            rec = lr.receivers[side]
            rows = rec.concealed & rec.scored
            unknown = rows & (getattr(res, f"state_{DIRECTION[side]}") == CURRENT)
            err = (rec.used - rec.true) ** 2
            for i, mask in enumerate((rows, unknown)):
                sums[side][i] += [err[mask][:, g].sum() for g in GROUPS.values()]
                counts[side][i] += mask.sum()
    out = {}
    for side in SIDES:
        total, unk = sums[side]
        out[side] = (counts[side][1] / max(counts[side][0], 1),
                     np.sqrt(np.divide(unk, total, out=np.full(3, np.nan), where=total > 0)))
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", default=",".join(n for n, _ in lefo.list_datasets()))
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--transport", default=DEFAULT_TRANSPORT.spec)
    args = ap.parse_args(argv)
    datasets = [d for d in args.datasets.split(",") if d]
    transport = TransportConfig.parse(args.transport)
    t0 = time.perf_counter()
    table = {(d, b): floor(d, args.seeds, b, transport) for d in datasets for b in BURSTS}
    print(f"closed loop, 10 % loss, transport {transport.spec}, seeds 1-{args.seeds}, hold on both sides: share of "
          "the scored concealed rows the receiver did not know were concealed, and the ratio to hold of a "
          "concealer perfect on every row it knew (position / velocity / force)\n")
    print("| dataset | receiver | burst 1 | burst 5 | burst 20 |")
    print("| --- | --- | --- | --- | --- |")

    def cell(share, ratio):
        return f"{share:.2f}: " + " / ".join("—" if np.isnan(v) else f"{v:.2f}" for v in ratio)

    for side in SIDES:
        for d in datasets:
            print(f"| {d} | {side} | " + " | ".join(cell(*table[(d, b)][side]) for b in BURSTS) + " |")
        means = [cell(np.mean([table[(d, b)][side][0] for d in datasets]),
                      np.nanmean([table[(d, b)][side][1] for d in datasets], axis=0)) for b in BURSTS]
        print(f"| mean | {side} | " + " | ".join(means) + " |")
    print(f"\n({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
