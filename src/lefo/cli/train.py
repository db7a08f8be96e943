"""``lefo train`` and ``lefo evaluate``: train LeFo pairs over seeds, then score them on the
test part against every baseline."""

from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

from .. import registry
from ._mapping import add_map_option
from ..errors import ConfigError
from ._args import float_in, int_in

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "train", help="train both LeFo players N times (seeds S … S+N−1)",
        description="Train the human-side (leader) and robot-side (follower) networks with the "
                    "LeFo game (or plain MSE) on a simulated dataset or a trace file. Writes "
                    "DIR/run-XX/{human,robot}/ checkpoints, DIR/trace.parquet and DIR/manifest.json.")
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--dataset", help="simulated dataset name (see `lefo datasets`)")
    src.add_argument("--trace", help="trace file or folder (csv, parquet, npy, archive pair)")
    p.add_argument("--sim-seed", type=int, default=0, help="seed of the simulated dataset (default 0)")
    p.add_argument("--duration", type=float_in(0, 86400, low_open=True), default=None, help="simulated duration in s (default: the dataset's)")
    p.add_argument("--runs", type=int_in(1, 1000), default=1, help="number of training runs (seeds), 1-1000 (default 1)")
    p.add_argument("--seed", type=int, default=0, help="first training seed (default 0)")
    p.add_argument("--method", choices=registry.checkpoint_names(), default="lefo",
                   help="lefo: the game (KL follower, MI leader); mse: the ablation (default lefo)")
    p.add_argument("--epochs", type=int_in(1, 100_000), default=None, help="epochs per player move and game iteration")
    p.add_argument("--iterations", type=int_in(1, 1_000_000), default=None, help="max game iterations (Algorithm 1)")
    p.add_argument("--target", choices=("residual", "absolute"), default=None,
                   help="predict the increment over the last sample (residual) or the sample (absolute)")
    p.add_argument("--window", type=int_in(1, 1000), default=None, help="past samples per side (default 10)")
    p.add_argument("--lr", type=float, default=None, help="initial SGD learning rate (default 0.01)")
    p.add_argument("--no-leader-next", action="store_true",
                   help="ablation: the human side does not see its own next sample")
    p.add_argument("--tiny", action="store_true", help="2-layer networks of 16 units (smoke tests only)")
    p.add_argument("--threads", type=int_in(1, 1024), default=1, help="torch CPU threads (default 1)")
    p.add_argument("--out", default=None, help="output folder (default runs/<dataset>-<method>)")
    add_map_option(p)
    p.set_defaults(func=_train)

    e = subparsers.add_parser(
        "evaluate", help="score trained runs on the test part against every baseline",
        description="For every side, method and feature: mean ± std over the runs of LeFo accuracy, "
                    "range accuracy, NRMSE accuracy and RMSE (physical units) on the test part, with "
                    "every baseline of the registry built with the runs' window (and the mse ablation "
                    "from sibling folders).")
    e.add_argument("dirs", nargs="+", metavar="DIR", help="runs folder(s) made by `lefo train` on one trace")
    e.add_argument("--horizon", type=int_in(1, 10_000), default=1, help="samples ahead, rolling on own outputs (default 1)")
    e.add_argument("--json", default=None, metavar="FILE", help="also write the numbers as JSON")
    e.add_argument("--no-siblings", action="store_true", help="do not add runs folders beside DIR on the same trace")
    e.add_argument("--methods", nargs="+", default=None, metavar="NAME", choices=registry.two_sided_names(),
                   help="methods to score, from the registry: " + ", ".join(registry.two_sided_names()) + " (default: " + ", ".join(registry.one_step_names()) + "; the one-sided concealers contact and reach are compared by lefo conceal / conceal-sweep)"
                        + " (default: every trained method found and every baseline)")
    e.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    add_map_option(e)
    e.set_defaults(func=_evaluate)


def _config(args: argparse.Namespace):
    import dataclasses

    from ..model.config import TrainConfig

    cfg = TrainConfig()
    changes = {}
    if args.epochs is not None:
        changes.update(follower_epochs=args.epochs, leader_epochs=args.epochs)
    for arg, field in (("iterations", "max_iterations"), ("target", "target"), ("window", "window"), ("lr", "lr")):
        if getattr(args, arg) is not None:
            changes[field] = getattr(args, arg)
    if args.no_leader_next:
        changes["leader_sees_next"] = False
    if args.tiny:
        changes.update(human_depth=2, robot_depth=2, width=16, eval_samples=500)
    return dataclasses.replace(cfg, **changes)


def _train(args: argparse.Namespace) -> int:
    import torch
    from tqdm import tqdm

    from ..runs import load_source, train_runs

    torch.set_num_threads(max(1, args.threads))
    config = _config(args)
    trace, source = load_source(args.dataset, args.trace, args.sim_seed, args.duration, mapping=args.map,
                                window=config.window)
    out = Path(args.out or f"runs/{(args.dataset or Path(args.trace).stem)}-{args.method}")
    bars: list = []

    def progress(i: int, seed: int):
        for b in bars:
            b.close()
        bar = tqdm(total=config.max_iterations, desc=f"run {i + 1}/{args.runs} seed {seed}",
                   file=sys.stderr, unit="it", leave=True)
        bars[:] = [bar]

        def step(rec: dict) -> None:
            bar.set_postfix(L=f"{rec['L']:.3f}", I=f"{rec.get('I', float('nan')):.3f}",
                            KL=f"{rec.get('KL', float('nan')):.3f}")
            bar.update(1)
        return step

    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file; give a folder for the runs")
    created = not out.exists()
    try:
        train_runs(trace, source, out, runs=args.runs, seed=args.seed, method=args.method, config=config,
                   progress=progress)
    except BaseException:
        # the inputs failed (or the user stopped it) before any run was saved: leave nothing behind
        if created and not (out / "manifest.json").is_file():  # written once the first run is saved
            shutil.rmtree(out, ignore_errors=True)
        raise
    finally:
        for b in bars:
            b.close()
    print(f"trained {args.runs} {args.method} run(s) on {trace.name} ({len(trace)} samples) → {out}")
    return 0


def _evaluate(args: argparse.Namespace) -> int:
    import torch

    from ..evaluate import evaluate_runs

    torch.set_num_threads(max(1, args.threads))
    result = evaluate_runs(args.dirs, horizon=args.horizon, siblings=not args.no_siblings, methods=args.methods,
                           mapping=args.map)
    print(result.to_markdown())
    if args.json:
        result.write_json(args.json)
        print(f"wrote {args.json}")
    return 0
