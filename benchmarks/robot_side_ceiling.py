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

- **forecast** (``--forecast``): the view, plus what the operator side could put in each update
  it sends: its own forecast of its position k rows after the update's slot, k in
  :data:`FORECAST_K`, from its clean window there (a ridge fitted on the training seed's clean
  rows), and the update's age in rows. The robot reads it from the update it holds.

- **period** (``--period``): the view, plus the last cycle as a template: the received position's
  increments from row a − T to a − T + h and to a − T + h/2 + 1, T the period of the received
  velocity (its autocorrelation's peak over 0.2–2 s on the training seed).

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
#: Rows after an update's slot at which ``--forecast`` has the operator side forecast itself.
FORECAST_K = (2, 5, 10, 20, 40)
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
            "bv": view[a, 0:3], "bc": true[a - delay, 0:3], "true": true, "a": a, "view": view, "own": own}


def held_slots(view: np.ndarray, true: np.ndarray, a: np.ndarray) -> np.ndarray:
    """The slot of the operator row the robot held at each row a (loss-free: the newest update
    that arrived, an operator row exactly; the human rows carry the displayed force, so a match
    is that row)."""
    u = np.empty(len(a), dtype=np.int64)
    for m, t in enumerate(a):
        s = t - 1
        while not np.array_equal(true[s], view[t]):
            s -= 1
        u[m] = s
    return u


def add_forecast(train: dict, test: dict, window: int) -> None:
    """``xf``: the view's features, the operator's own forecast at the held update's slot
    (positions k rows on, k in FORECAST_K, a ridge per k on the training seed's clean rows) and
    the update's age."""
    true, own = train["true"], train["own"]
    s = np.arange(600, len(true) - max(FORECAST_K) - 1, 2)
    xs = features(true, own, s, window)
    models = [make_pipeline(StandardScaler(), RidgeCV(alphas=ALPHAS)).fit(xs, true[s + k, 0:3] - true[s, 0:3])
              for k in FORECAST_K]
    for d in (train, test):
        u = held_slots(d["view"], d["true"], d["a"])
        xu = features(d["true"], d["own"], u, window)
        d["xf"] = np.concatenate([d["xv"]] + [m.predict(xu) for m in models] + [(d["a"] - u)[:, None]], axis=1)


def period_rows(view: np.ndarray, lo: int = 200, hi: int = 2000) -> tuple[int, float]:
    """(T, r): the lag in [lo, hi) rows where the received velocity's autocorrelation peaks."""
    v = view[:, 3:6] - view[:, 3:6].mean(0)
    ac = np.array([np.sum(v[t:] * v[:-t]) for t in range(lo, hi)]) / np.sum(v * v)
    return lo + int(np.argmax(ac)), float(ac.max())


def add_period(train: dict, test: dict, h: int, period: int) -> None:
    """``xp``: the view's features and the last cycle's position increments, as a template of
    the h rows to come."""
    for d in (train, test):
        a, v = d["a"], d["view"]
        b = a - period
        tmpl = [v[b + k, 0:3] - v[b, 0:3] for k in (h, h // 2 + 1)]
        d["xp"] = np.concatenate([d["xv"]] + tmpl, axis=1)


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
    ap.add_argument("--forecast", action="store_true", help="also the view plus the operator's own forecast "
                    "carried by each update (the 'forecast' columns)")
    ap.add_argument("--period", action="store_true", help="also the view plus the last cycle as a template "
                    "(the 'period' columns)")
    ap.add_argument("--out", type=Path, default=None, help="write the table as Markdown here")
    args = ap.parse_args()
    if any(not args.window <= f < 600 for f in args.far):
        ap.error(f"--far: lags must lie in [--window, 600) rows (the first anchor is row 600); got {args.far}")
    t0 = time.perf_counter()
    rows = []
    names = ("view", "clean") + (("forecast",) if args.forecast else ()) + (("period",) if args.period else ())
    columns = [f"h = {h}, {n}" for h in HORIZONS for n in names]
    for name, _ in list_datasets():
        far = tuple(args.far)
        tr = arrays(name, 101, args.window, args.delay, args.stride, far)
        te = arrays(name, 102, args.window, args.delay, args.stride, far)
        inputs = [("xv", "bv"), ("xc", "bc")]
        if args.forecast:
            add_forecast(tr, te, args.window)
            inputs.append(("xf", "bv"))
        r = []
        if args.period:
            period, peak = period_rows(tr["view"])
            print(f"{name}: period {period} rows (autocorrelation {peak:.2f})", flush=True)
        for h in HORIZONS:
            r += [ratio(tr, te, h, x, b) for x, b in inputs]
            if args.period:
                add_period(tr, te, h, period)
                r.append(ratio(tr, te, h, "xp", "bv"))
        rows.append((name, r))
        print(f"{name:36s} " + " | ".join(f"{c} {v:.3f}" for c, v in zip(columns, r)), flush=True)
    mean = np.mean([r for _, r in rows], axis=0)
    print(f"{'mean':36s} " + " | ".join(f"{c} {v:.3f}" for c, v in zip(columns, mean))
          + f"  ({time.perf_counter() - t0:.0f} s)")
    if args.out:
        lines = [f"<!-- PYTHONPATH=src OMP_NUM_THREADS=1 python benchmarks/robot_side_ceiling.py --window {args.window} "
                 f"--delay {args.delay} --stride {args.stride}" + (f" --far {' '.join(map(str, args.far))}" if args.far else "")
                 + (" --forecast" if args.forecast else "") + (" --period" if args.period else "") + " -->",
                 "Operator position h rows ahead, RMSE / hold's (the row the robot held), loss-free closed loop, "
                 "fitted on seed 101, scored on seed 102; ridge from the robot's view or from the operator's own "
                 "clean rows one link delay back" + ("; forecast: the view plus the operator's own forecast "
                 f"at k = {', '.join(map(str, FORECAST_K))} rows after each update's slot, carried by the update"
                 if args.forecast else "") + ("; period: the view plus the last cycle's increments (T rows "
                 "back, T the received velocity's autocorrelation peak)" if args.period else "") + ".", "",
                 "| dataset | " + " | ".join(columns) + " |", "| --- " * (len(columns) + 1) + "|"]
        lines += [f"| {n} | " + " | ".join(f"{v:.2f}" for v in r) + " |" for n, r in rows]
        lines.append("| **mean** | " + " | ".join(f"**{v:.2f}**" for v in mean) + " |")
        args.out.write_text("\n".join(lines) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
