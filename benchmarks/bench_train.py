"""Training time of one LeFo pair on one simulated dataset at the default settings.

    .venv/bin/python benchmarks/bench_train.py [--dataset NAME] [--duration S] [--threads N]

Prints the wall time of ``train_pair`` (both players, the full game of Algorithm 1 at the
paper's defaults), the time per game iteration and per SGD step, and, as a baseline
measured in the same run, the time of one epoch of plain MSE training of the same two
networks (so the game's overhead — KSG on the validation part every iteration — is a ratio).
"""

from __future__ import annotations

import argparse
import dataclasses
import platform
import time

import torch


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", default="drag_max_stiffness_y")
    parser.add_argument("--duration", type=float, default=None, help="simulated seconds (default: the dataset's)")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    import lefo
    from lefo.model.train import TrainConfig, train_pair

    trace = lefo.simulate(args.dataset, seed=args.seed, duration=args.duration)
    cfg = TrainConfig()
    t0 = time.perf_counter()
    res = train_pair(trace, cfg, seed=args.seed)
    t_game = time.perf_counter() - t0
    iters = len(res.history["iteration"])
    train_windows = int(len(trace) * 0.7) - cfg.window
    steps_per_iter = 2 * (train_windows // cfg.batch_size) * cfg.leader_epochs

    base_cfg = dataclasses.replace(cfg, max_iterations=1)
    t0 = time.perf_counter()
    train_pair(trace, base_cfg, seed=args.seed, method="mse")
    t_base = time.perf_counter() - t0

    print(f"machine: {platform.processor() or platform.machine()}, torch {torch.__version__}, "
          f"{torch.get_num_threads()} thread(s)")
    print(f"dataset {args.dataset}: {len(trace)} samples ({trace.duration:.1f} s), {train_windows} training windows")
    print(f"LeFo pair (human 12 x 100, robot 8 x 100, batch {cfg.batch_size}): {t_game:.1f} s for {iters} game "
          f"iterations ({t_game / iters:.1f} s per iteration, ~{1e3 * t_game / (iters * steps_per_iter):.2f} ms per step "
          f"incl. evaluation); stopped: {res.history['stopped']}, best iteration {res.history['best_iteration']}")
    print(f"baseline, one MSE iteration of the same pair: {t_base:.1f} s; "
          f"LeFo iteration / MSE iteration = {t_game / iters / t_base:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
