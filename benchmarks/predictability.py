"""Why holding the last sample is so hard to beat one step ahead, measured on the simulated datasets.

For each dataset and side (test part, chronological split) it prints:
- zero: the fraction of one-step increments s[t] − s[t−1] that are exactly 0 (quantised
  device positions, deadband-held signals): on those samples hold is exactly right;
- LAD/hold MAE: a linear model of the increment fitted by least absolute deviations (the
  MAE-optimal linear predictor; the paper's accuracy is 1 − MAE / max|s| per feature) over
  hold's MAE. ≈ 1 means the median increment is 0 and hold is already MAE-optimal;
- ridge/hold RMSE: a least-squares linear model over hold's RMSE (what a squared-error
  predictor can gain), with the default link and with the link's jitter set to 0 (how much
  of the remaining error is the channel's random arrival time).

Usage: .venv/bin/python benchmarks/predictability.py [--window 10] [--datasets NAME ...]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from lefo.features import GROUPS
from lefo.network.channel import ChannelConfig
from lefo.sim import DATASETS, simulate_full
from lefo.sim.link import LinkParams
from lefo.windows import WindowSpec

PAPER = [n for n in DATASETS if n not in ("holding", "shearing")]


def features(spec: WindowSpec, part):
    win = spec.build(part.human, part.robot)
    last = win.last_target
    x = np.concatenate([(win.human - last[:, None]).reshape(len(win), -1),
                        (win.robot - last[:, None]).reshape(len(win), -1)], axis=1)
    return x, win.target - last, last, win.target


def fit_linear(x, y, l1: bool, seed: int = 0):
    mu, sd = x.mean(0), x.std(0) + 1e-12
    z = np.c_[(x - mu) / sd, np.ones(len(x))]
    if not l1:
        beta = np.linalg.solve(z.T @ z + 1e-3 * np.eye(z.shape[1]), z.T @ y)
        return lambda xt: np.c_[(xt - mu) / sd, np.ones(len(xt))] @ beta
    torch.manual_seed(seed)
    ysd = y.std(0) + 1e-12
    zt = torch.tensor(z, dtype=torch.float32)
    yt = torch.tensor(y / ysd, dtype=torch.float32)
    w = torch.zeros(z.shape[1], y.shape[1], requires_grad=True)
    opt = torch.optim.Adam([w], lr=1e-2)
    for _ in range(400):
        opt.zero_grad()
        loss = (zt @ w - yt).abs().mean()
        loss.backward()
        opt.step()
    wn = w.detach().numpy()
    return lambda xt: (np.c_[(xt - mu) / sd, np.ones(len(xt))] @ wn) * ysd


def ratio(a, b):
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(b > 0, a / b, np.nan)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--window", type=int, default=10)
    ap.add_argument("--datasets", nargs="*", default=PAPER)
    args = ap.parse_args()
    torch.set_num_threads(1)
    no_jitter = LinkParams(forward=ChannelConfig(delay_ms=1.0, jitter_ms=0.0),
                           backward=ChannelConfig(delay_ms=1.0, jitter_ms=0.0))
    t0 = time.perf_counter()
    print(f"window {args.window}; per group (position / velocity / force), mean over its features present")
    print(f"{'dataset':36s} {'side':6s} {'zero incr.':>18s} {'LAD/hold MAE':>18s} {'ridge/hold RMSE':>18s} {'… no jitter':>18s}")
    for name in args.datasets:
        traces = {"default": simulate_full(name, 0).trace, "nojitter": simulate_full(name, 0, link=no_jitter).trace}
        for side in ("human", "robot"):
            spec = WindowSpec(side, args.window)
            cols = {}
            for key, tr in traces.items():
                train, _, test = tr.split()
                x, y, _, _ = features(spec, train)
                xt, yt, last, tgt = features(spec, test)
                hold_mae = np.abs(yt).mean(0)
                hold_rmse = np.sqrt((yt ** 2).mean(0))
                ridge = fit_linear(x, y, l1=False)
                cols[f"{key}_ridge"] = ratio(np.sqrt(((ridge(xt) - yt) ** 2).mean(0)), hold_rmse)
                if key == "default":
                    cols["zero"] = (yt == 0).mean(0)
                    lad = fit_linear(x, y, l1=True)
                    cols["lad"] = ratio(np.abs(lad(xt) - yt).mean(0), hold_mae)

            def fmt(v):
                return " / ".join("  –  " if np.isnan(v[g]).all() else f"{np.nanmean(v[g]):5.2f}" for g in GROUPS.values())

            print(f"{name:36s} {side:6s} {fmt(cols['zero']):>18s} {fmt(cols['lad']):>18s} "
                  f"{fmt(cols['default_ridge']):>18s} {fmt(cols['nojitter_ridge']):>18s}")
    print(f"({time.perf_counter() - t0:.0f} s)")


if __name__ == "__main__":
    main()
