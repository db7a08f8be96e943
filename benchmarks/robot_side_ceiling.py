"""How far can the robot side predict the operator's motion over a burst, and from what?

The robot-side goal (position ≤ 0.4 × hold at mean bursts 5 and 20) asks the robot to predict
the operator's voluntary motion 5–20 ms and more ahead. This measures, on loss-free closed-loop
runs of every simulated dataset (fitted on one seed, scored on another), a linear direct
predictor of the operator's position h rows after an anchor row a, against hold (the operator
row the robot held at a), from two inputs:

- **view**: the last ``--window`` rows the robot receiver held (delayed by the link and held
  between deadband updates: what any robot-side concealer has), and the robot's own force;
- **clean**: the operator's own last ``--window`` rows, one link delay before a (what the
  operator side has and could send with each update), and the robot's own force.

``--far`` adds the increments at lags beyond the window (a longer context at few more features).
Each is a scikit-learn ridge on standardised increments (regularisation by RidgeCV's efficient
leave-one-out on the training seed). Printed: RMSE / hold of the operator's position at h = 5
and 20, per dataset and their mean; ``--out`` writes the table as Markdown.

    PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/robot_side_ceiling.py --out benchmarks/results/robot_side_ceiling.md
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
from sklearn.linear_model import RidgeCV
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from lefo.conceal.loop import closed_loop_run
from lefo.sim import list_datasets

HORIZONS = (5, 20)
ALPHAS = tuple(10.0 ** np.arange(-4, 4))


def features(src: np.ndarray, own: np.ndarray, s: np.ndarray, window: int, far: tuple[int, ...] = ()) -> np.ndarray:
    """Position and velocity increments of ``src`` over the window ending at rows s (and at the
    lags ``far`` beyond it), its velocity at s, and the robot's own force at s (m, D)."""
    idx = s[:, None] - np.concatenate([np.arange(window), np.asarray(far, dtype=np.int64)])[None, :]
    inc = src[idx][:, :, 0:6] - src[s][:, None, 0:6]
    return np.concatenate([inc.reshape(len(s), -1), src[s][:, 3:6], own[s][:, 6:9]], axis=1)


def arrays(dataset: str, seed: int, window: int, delay: int, stride: int,
           far: tuple[int, ...] = ()) -> dict[str, np.ndarray]:
    run = closed_loop_run(dataset, None, seed=seed, loss="none")
    rec = run.receivers["robot"]
    view, true, own = rec.used, rec.true, run.trace.robot
    a = np.arange(600, len(true) - max(HORIZONS) - 1, stride)
    return {"xv": features(view, own, a, window, far), "xc": features(true, own, a - delay, window, far),
            "bv": view[a, 0:3], "bc": true[a - delay, 0:3], "true": true, "a": a}


def ratio(train: dict, test: dict, h: int, x: str, base: str) -> float:
    model = make_pipeline(StandardScaler(), RidgeCV(alphas=ALPHAS))
    model.fit(train[x], train["true"][train["a"] + h, 0:3] - train[base])
    pred = model.predict(test[x]) + test[base]
    y = test["true"][test["a"] + h, 0:3]
    return float(np.sqrt(np.mean((pred - y) ** 2)) / np.sqrt(np.mean((test["bv"] - y) ** 2)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--window", type=int, default=20, help="rows of history (default 20)")
    ap.add_argument("--delay", type=int, default=2, help="the forward link's delay in rows for 'clean' (default 2)")
    ap.add_argument("--stride", type=int, default=2, help="every stride-th anchor row (default 2)")
    ap.add_argument("--far", type=int, nargs="*", default=[], help="lags (rows) beyond the window whose increments "
                    "are features too, e.g. 25 30 40 50 60 80 100 125 (default none)")
    ap.add_argument("--out", type=Path, default=None, help="write the table as Markdown here")
    args = ap.parse_args()
    if any(not args.window <= f < 600 for f in args.far):
        ap.error(f"--far: lags must lie in [--window, 600) rows (the first anchor is row 600); got {args.far}")
    t0 = time.perf_counter()
    rows = []
    for name, _ in list_datasets():
        far = tuple(args.far)
        tr = arrays(name, 101, args.window, args.delay, args.stride, far)
        te = arrays(name, 102, args.window, args.delay, args.stride, far)
        r = [ratio(tr, te, h, x, b) for h in HORIZONS for x, b in (("xv", "bv"), ("xc", "bc"))]
        rows.append((name, r))
        print(f"{name:36s} h=5 view {r[0]:.2f} clean {r[1]:.2f} | h=20 view {r[2]:.2f} clean {r[3]:.2f}", flush=True)
    mean = np.mean([r for _, r in rows], axis=0)
    print(f"{'mean':36s} h=5 view {mean[0]:.2f} clean {mean[1]:.2f} | h=20 view {mean[2]:.2f} clean {mean[3]:.2f}"
          f"  ({time.perf_counter() - t0:.0f} s)")
    if args.out:
        lines = [f"<!-- PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/robot_side_ceiling.py --window {args.window} "
                 f"--delay {args.delay} --stride {args.stride}" + (f" --far {' '.join(map(str, args.far))}" if args.far else "") + " -->",
                 "Operator position h rows ahead, RMSE / hold's (the row the robot held), loss-free closed loop, "
                 "fitted on seed 101, scored on seed 102; ridge from the robot's view or from the operator's own "
                 "clean rows one link delay back.", "",
                 "| dataset | h = 5, view | h = 5, clean | h = 20, view | h = 20, clean |", "| --- | --- | --- | --- | --- |"]
        lines += [f"| {n} | " + " | ".join(f"{v:.2f}" for v in r) + " |" for n, r in rows]
        lines.append("| **mean** | " + " | ".join(f"**{v:.2f}**" for v in mean) + " |")
        args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
