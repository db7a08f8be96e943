"""Closed-loop concealment of the predict helper's methods (lefo.conceal.loop), ratios to hold.

Per dataset: the methods are fitted on seed 0's training / validation parts of a loss-free
closed-loop run, on what each receiver had there (its view of the remote rows: delayed, held
between deadband updates; targets the remote truth; ``--trace-fit``: on the trace's rows);
then closed-loop runs with seeds 1 … S (other operator intents and channels) at 10 % loss,
Bernoulli (mean burst 1) and Gilbert–Elliott with mean bursts 5 and 20, with ``--transport``
(default: acknowledgements plus a keep-alive on every silent tick, so a receiver knows when it
missed a packet; the project's default transport has no keep-alives and its receivers know of
a loss on a few percent of the lost ticks, so no concealer changes much there).
Each pair of receivers (human, robot) runs in the loop; hold/hold runs with the same seeds.
Printed: RMSE on the concealed, scored rows over hold's (position / velocity / force), per
dataset, side and burst, for each pair; the mean over datasets; the worst cell.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/conceal_closed_loop.py --seeds 10
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np

import lefo
from lefo.conceal.kernel import hold_kernel
from lefo.conceal.loop import closed_loop_run, reference_run
from lefo.features import GROUPS, SIDES
from lefo.network.transport import TransportConfig
from lefo.predictors.contact import ContactModel
from lefo.predictors.mirror import MirrorModel
from lefo.predictors.reach import ReachModel
from lefo.predictors.receiver import ReceiverPart, loop_parts
from lefo.windows import WindowSpec

BURSTS = (1, 5, 20)
PAIRS = (("ridge-direct", "ridge-direct"), ("contact", "ridge-direct"), ("contact", "reach"), ("mirror", "ridge-direct"),
         ("mirror", "reach"), ("hold", "ridge-direct"))
#: The human side's model-based concealers (each embeds a ridge-direct fitted the same way).
HUMAN_MODELS = {"contact": ContactModel, "mirror": MirrorModel}


def parse_pairs(text: str) -> tuple[tuple[str, str], ...]:
    """``human:robot,human:robot`` → pairs; each name one this benchmark fits."""
    known = {"human": ("hold", "ridge-direct", *HUMAN_MODELS), "robot": ("hold", "ridge-direct", "reach")}
    pairs = []
    for item in (x for x in text.split(",") if x):
        h, sep, r = item.partition(":")
        if not sep or h not in known["human"] or r not in known["robot"]:
            raise SystemExit(f"--pairs: {item!r} is not human:robot with human one of {known['human']} and robot "
                             f"one of {known['robot']} (e.g. --pairs mirror:ridge-direct,contact:reach)")
        pairs.append((h, r))
    if not pairs:
        raise SystemExit("--pairs: give at least one human:robot pair (e.g. mirror:ridge-direct)")
    return tuple(pairs)


def fit_kernels(dataset: str, horizons: int, view: bool, transport, pairs=PAIRS) -> dict[str, dict[str, object]]:
    if view:  # what each receiver had in seed 0's loss-free closed-loop run
        ref = closed_loop_run(dataset, None, seed=0, loss="none", transport=transport)
        (ht, hv), (rt, rv) = loop_parts(ref, "human"), loop_parts(ref, "robot")
    else:  # the trace's rows (replay semantics)
        train, val, _ = lefo.simulate(dataset, seed=0).split()
        (ht, hv), (rt, rv) = [(ReceiverPart.from_trace(train, s), ReceiverPart.from_trace(val, s)) for s in SIDES]
    wanted = {h for h, _ in pairs} & set(HUMAN_MODELS) or {"contact"}  # one of them also gives ridge-direct
    models = {name: HUMAN_MODELS[name](WindowSpec("human", 20), horizons=horizons).fit_parts(ht, hv) for name in wanted}
    reach = ReachModel(WindowSpec("robot", 20), horizons=horizons).fit_parts(rt, rv)
    human = {"hold": hold_kernel("human"), "ridge-direct": next(iter(models.values())).direct_.kernel()}
    human.update({name: m.kernel() for name, m in models.items()})
    return {"human": human,
            "robot": {"hold": hold_kernel("robot"), "ridge-direct": reach.direct_.kernel(), "reach": reach.kernel()}}


def sq_errors(run, side: str) -> np.ndarray:
    rec = run.receivers[side]
    rows = rec.concealed & rec.scored
    err = (rec.used - rec.true)[rows] ** 2
    return np.array([err[:, g].sum() for g in GROUPS.values()])


def evaluate(dataset: str, seeds: int, horizons: int, view: bool, transport, chosen=PAIRS) -> dict:
    kernels = fit_kernels(dataset, horizons, view, transport, chosen)
    pairs = (("hold", "hold"),) + tuple(chosen)
    sums = {(p, b, side): np.zeros(3) for p in pairs for b in BURSTS for side in SIDES}
    for s in range(1, seeds + 1):
        ref = reference_run(dataset, seed=s, transport=transport)
        for b in BURSTS:
            loss = "bernoulli" if b == 1 else "gilbert_elliott"
            for p in pairs:
                ks = {"human": kernels["human"][p[0]], "robot": kernels["robot"][p[1]]}
                run = closed_loop_run(dataset, ks, seed=s, loss=loss, loss_rate=0.1, burst_mean=float(b), reference=ref,
                                      transport=transport)
                for side in SIDES:
                    sums[(p, b, side)] += sq_errors(run, side)
    out = {}
    for p in chosen:
        for b in BURSTS:
            for side in SIDES:
                hold = sums[(("hold", "hold"), b, side)]
                out[(p, b, side)] = np.where(hold > 0, np.sqrt(sums[(p, b, side)] / np.where(hold > 0, hold, 1)), np.nan)
    return out


def fmt(r) -> str:
    return " / ".join("—" if np.isnan(v) else f"{v:.2f}" for v in r)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--datasets", default=",".join(n for n, _ in lefo.list_datasets()))
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--horizons", type=int, default=64)
    ap.add_argument("--json", default=None)
    ap.add_argument("--transport", default="ack:keepalive_ms=1",
                    help="both directions' transport (lefo.network.transport; keep-alives let a receiver "
                         "know it missed a packet: without them it rarely conceals at all)")
    ap.add_argument("--pairs", default=",".join(f"{h}:{r}" for h, r in PAIRS),
                    help="the (human receiver:robot receiver) pairs to run, comma-separated (hold:hold always runs "
                         "as the yardstick); default: %(default)s")
    ap.add_argument("--trace-fit", action="store_true",
                    help="fit on the trace's rows instead of what the receivers had in a loss-free loop")
    args = ap.parse_args(argv)
    datasets = [d for d in args.datasets.split(",") if d]
    transport = TransportConfig.parse(args.transport)
    pairs = parse_pairs(args.pairs)
    table, t0 = {}, time.perf_counter()
    for ds in datasets:
        for k, v in evaluate(ds, args.seeds, args.horizons, not args.trace_fit, transport, pairs).items():
            table[(ds, *k)] = v
        print(f"# {ds} done ({time.perf_counter() - t0:.0f} s)", file=sys.stderr, flush=True)
    print(f"closed loop, 10 % loss, transport {args.transport}, seeds 1-{args.seeds}, H {args.horizons}, fitted on seed 0; RMSE on concealed "
          "rows / hold-hold's (position / velocity / force); pair = (human receiver, robot receiver)\n")
    for p in pairs:
        print(f"## human {p[0]}, robot {p[1]}\n")
        print("| dataset | side | burst 1 | burst 5 | burst 20 |")
        print("| --- | --- | --- | --- | --- |")
        for side in SIDES:
            for ds in datasets + ["mean"]:
                cells = [fmt(np.nanmean([table[(d, p, b, side)] for d in datasets], axis=0) if ds == "mean"
                             else table[(ds, p, b, side)]) for b in BURSTS]
                print(f"| {ds} | {side} | " + " | ".join(cells) + " |")
            worst = max(np.nanmax(table[(d, p, b, side)]) for d in datasets for b in BURSTS)
            print(f"| worst cell | {side} | {worst:.2f} | | |")
        print()
    if args.json:
        with open(args.json, "w") as fh:
            json.dump({"|".join(map(str, (k[0], *k[1], *k[2:]))): list(map(float, v)) for k, v in table.items()}, fh,
                      indent=1)
    print(f"({time.perf_counter() - t0:.0f} s)")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
