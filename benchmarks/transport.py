"""Measure the deadband transports in closed loop: phantoms, packet rates, the force the operator felt.

For each scheme (``--transport`` specs, plain first), each mean burst (1 = Bernoulli, else
Gilbert–Elliott) at ``--loss`` and each seed, one closed-loop run with hold on both sides
(:func:`lefo.conceal.loop.closed_loop_run`). Prints per scheme and burst: the longest phantom of
any run (ms the receiver showed a value the sender's deadband would have corrected, while the
channel was up), the data packets and all packets (data + header-only keep-alives / acks) relative
to the plain deadband's data packets in the same runs, the ticks at which a receiver knew its value
was stale or superseded, and the RMSE of the force displayed to the operator against the loss-free
reference (N, after the warm-up).

    .venv/bin/python benchmarks/transport.py [--datasets tapping_max_stiffness_z] [--seeds 3]
        [--transport plain refresh model ack ack:keepalive_ms=5]
"""

from __future__ import annotations

import argparse
import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from lefo.conceal.loop import closed_loop_run  # noqa: E402
from lefo.network.transport import TransportConfig  # noqa: E402


def _one(dataset: str, seed: int, burst: float, loss: float, cfg: TransportConfig) -> dict:
    r = closed_loop_run(dataset, None, seed=seed, loss="bernoulli" if burst == 1 else "gilbert_elliott",
                        loss_rate=loss, burst_mean=burst, transport=cfg)
    s = r.receivers["human"].scored
    felt = np.sqrt(np.mean((r.trace.human[s, 6:9] - r.reference.human[s, 6:9]) ** 2))
    d = r.transport.values()
    return {"phantom": max(x["phantom_max_ms"] for x in d), "data": sum(x["data_packets"] for x in d),
            "packets": sum(x["packets"] for x in d), "knew": sum(x["knew_ticks"] for x in d), "felt": felt}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--datasets", nargs="+", default=["tapping_max_stiffness_z"])
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--loss", type=float, default=0.1)
    parser.add_argument("--bursts", type=float, nargs="+", default=[1.0, 5.0, 20.0])
    parser.add_argument("--transport", nargs="+", default=["plain", "refresh", "model", "ack"])
    args = parser.parse_args(argv)
    specs = ["plain"] + [t for t in args.transport if t != "plain"]
    cfgs = {t: TransportConfig.parse(t) for t in specs}
    print(f"datasets {', '.join(args.datasets)}; seeds 0..{args.seeds - 1}; loss {args.loss:g}; hold on both sides")
    print(f"{'burst':>5} {'transport':<34} {'phantom max ms':>14} {'data / plain':>12} {'packets / plain':>15} "
          f"{'knew ticks':>10} {'felt force rmse N':>17}")
    for burst in args.bursts:
        plain_data = None
        for name, cfg in cfgs.items():
            rows = [_one(ds, seed, burst, args.loss, cfg) for ds in args.datasets for seed in range(args.seeds)]
            data = sum(r["data"] for r in rows)
            plain_data = plain_data or data
            print(f"{burst:>5g} {name:<34} {max(r['phantom'] for r in rows):>14.0f} {data / plain_data:>12.3f} "
                  f"{sum(r['packets'] for r in rows) / plain_data:>15.3f} {np.mean([r['knew'] for r in rows]):>10.0f} "
                  f"{np.mean([r['felt'] for r in rows]):>17.3f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
