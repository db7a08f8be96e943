"""``lefo bound`` (the Taylor bound along a trace, Fig. 3) and ``lefo bound-sweep`` (Fig. 4)."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from ._args import float_in, int_in

__all__ = ["register"]


def _add_source(p: argparse.ArgumentParser, name: str) -> None:
    src = p.add_mutually_exclusive_group(required=True)
    src.add_argument("--dataset", help="simulated dataset name (see `lefo datasets`), e.g. drag_max_stiffness_y"
                     + ("; 'all' runs every dataset" if name == "bound" else ""))
    src.add_argument("--trace", help="trace file or folder (any format `lefo info` reads)")
    p.add_argument("--duration", type=float_in(0, 86400, low_open=True), default=None, help="simulated trace length in s (default: the dataset's)")
    p.add_argument("--data-seed", type=int, default=0, help="seed of the simulated trace (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of the network initialisation and minibatches (default 0)")
    p.add_argument("--out", type=Path, default=None, help="folder for the JSON results and PNG figures")
    p.add_argument("--json", action="store_true", help="print the results as JSON on stdout instead of a summary")
    p.add_argument("--dpi", type=int, default=90, help="PNG resolution (default 90)")


def _add_training(p: argparse.ArgumentParser) -> None:
    p.add_argument("--iterations", type=int, default=None, help="game iterations of the initial training "
                   "(TrainConfig.max_iterations; default: the paper-setting default)")
    p.add_argument("--train-steps", type=int, default=None,
                   help="cap on minibatches per epoch of the initial training (default: whole training part)")
    p.add_argument("--depth", type=int_in(1, 256), default=None, help="override both networks' hidden layers (tests, quick looks)")
    p.add_argument("--width", type=int_in(1, 8192), default=None, help="override the units per hidden layer")
    p.add_argument("--window", type=int_in(1, 1000), default=None, help="override the window of past samples (default 10)")


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "bound", help="verify the Taylor-expansion bound along a trace (paper Fig. 3)",
        description="Train each side on the trace's training part (or load --checkpoint), then update it "
                    "online segment by segment along the rest of the trace; at every step compare the actual "
                    "loss change L = L_{n-1}(θ_n) − L_{n-1}(θ_{n-1}) with ½ΔθᵀHΔθ, the bound ½λ_max‖Δθ‖² and "
                    "the first-order term Δθᵀ∇L.")
    _add_source(p, "bound")
    p.add_argument("--side", choices=("human", "robot", "both"), default="both", help="which player (default both)")
    p.add_argument("--segment-len", type=int, default=250, help="samples per online segment S_n (default 250)")
    p.add_argument("--update-steps", type=int, default=10, help="optimiser steps per segment (default 10)")
    p.add_argument("--batch-size", type=int, default=None,
                   help="windows per online step (default: the training batch, 32; 0 = whole segment)")
    p.add_argument("--max-segments", type=int, default=40, help="update steps to verify at most (default 40)")
    p.add_argument("--checkpoint", action="append", default=[], metavar="DIR",
                   help="a trained side's checkpoint folder (repeat for both sides) instead of training")
    _add_training(p)
    p.set_defaults(func=_bound)

    p = subparsers.add_parser(
        "bound-sweep", help="the bound's parameter space over training settings (paper Fig. 4)",
        description="Train under each setting (with / without dropout, learning-rate decay values, initial "
                    "learning rates, batch sizes) on segment S_{n-1}, then on S_n, and plot (λ_max, ‖Δθ‖²) "
                    "coloured by the measured L. The trainings run in parallel processes.")
    _add_source(p, "bound-sweep")
    p.add_argument("--side", choices=("human", "robot"), default="human", help="which player (default human)")
    p.add_argument("--jobs", type=int_in(1, 1024), default=2, help="parallel training processes (default 2)")
    p.add_argument("--segment-len", type=int, default=2000, help="samples in each of S_{n-1}, S_n (default 2000)")
    p.add_argument("--epochs", type=int, default=3, help="epochs on each segment per setting (default 3)")
    p.add_argument("--settings", type=int, default=None, help="use only the first N default settings")
    _add_training(p)
    p.set_defaults(func=_sweep)


def _load(args: argparse.Namespace):
    from ..runs import load_source

    trace, _ = load_source(args.dataset, args.trace, sim_seed=args.data_seed, duration_s=args.duration)
    return trace


def _train_config(args: argparse.Namespace):
    import dataclasses

    from ..model.train import TrainConfig

    over = {}
    if args.iterations is not None:
        over["max_iterations"] = args.iterations
    if args.train_steps is not None:
        over["max_steps_per_epoch"] = args.train_steps
    if args.depth is not None:
        over["human_depth"] = over["robot_depth"] = args.depth
    if args.width is not None:
        over["width"] = args.width
    if args.window is not None:
        over["window"] = args.window
    return dataclasses.replace(TrainConfig(), **over)


def _write_json(path: Path, data: dict) -> None:
    from .._files import atomic_file

    with atomic_file(path, "w") as fh:
        json.dump(data, fh, indent=1, allow_nan=True)
        fh.write("\n")


def _bound(args: argparse.Namespace) -> int:
    import torch

    from ..errors import ConfigError
    from ..model.checkpoint import load_checkpoint

    torch.set_num_threads(1)
    loaded = {}
    for folder in args.checkpoint:
        pred = load_checkpoint(folder)
        loaded[pred.side] = pred
    sides = ("human", "robot") if args.side == "both" else (args.side,)
    missing = [s for s in sides if args.checkpoint and s not in loaded]
    if missing:
        raise ConfigError(f"--checkpoint gave {sorted(loaded)} but --side needs {list(sides)}; add the {missing} "
                          "side's checkpoint folder or choose --side")
    if args.dataset == "all":
        if loaded:
            raise ConfigError("--dataset all trains every dataset's players; it cannot take --checkpoint")
        from ..sim import list_datasets, simulate

        traces = (simulate(name, seed=args.data_seed, duration=args.duration) for name, _ in list_datasets())
    else:
        traces = iter([_load(args)])
    payloads = {}
    rows = []
    for trace in traces:
        results = _bound_one(trace, args, sides, loaded)
        payloads[trace.name] = {"trace": trace.name, "sides": {s: r.to_json() for s, r in results.items()}}
        rows += [(trace.name, side, r) for side, r in results.items()]
    if args.json:
        json.dump(payloads if args.dataset == "all" else next(iter(payloads.values())), sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print(f"Taylor bound L ≤ ½ λ_max ‖Δθ‖² (segments of {args.segment_len} samples, {args.update_steps} updates each)")
    print(f"{'trace':<34} {'side':<6} {'steps':>5} {'held':>5} {'fraction':>8} {'L>0':>4} {'held':>4} "
          f"{'1st-order':>9} {'higher':>6} {'median λ_max':>12} {'λ conv.':>7} {'HVP/step':>8}")
    for name, side, r in rows:
        s = r.summary()
        grew = r.actual > 0
        print(f"{name:<34} {side:<6} {s['steps']:>5d} {int(r.holds.sum()):>5d} {100 * s['fraction_held']:>7.1f}% "
              f"{int(grew.sum()):>4d} {int(r.holds[grew].sum()):>4d} "
              f"{s['reasons']['first-order']:>9d} {s['reasons']['higher-order']:>6d} "
              f"{s['lambda_max_median']:>12.4g} {100 * s['lambda_converged_fraction']:>6.0f}% {s['mean_hvp_per_step']:>8.1f}")
    print("held: steps with L ≤ bound; L>0 / held: the steps where the old segment's loss grew, and of those the "
          "held ones; 1st-order / higher: failed steps by the omitted term that carried the excess")
    if args.out is not None:
        print(f"wrote bound_<trace>.json and bound_verification_<trace>.png to {args.out}")
    return 0


def _bound_one(trace, args: argparse.Namespace, sides: tuple[str, ...], loaded: dict) -> dict:
    from ..bound.figures import plot_verification
    from ..bound.online import OnlineConfig
    from ..bound.verify import verify_bound

    cfg = _train_config(args)
    batch = cfg.batch_size if args.batch_size is None else (None if args.batch_size == 0 else args.batch_size)
    results = {}
    for side in sides:
        online = OnlineConfig.from_train(cfg, segment_len=args.segment_len, update_steps=args.update_steps,
                                         batch_size=batch, seed=args.seed)
        if not args.json:
            print(f"{trace.name}, {side} side: {'loaded' if side in loaded else 'training'}, then at most "
                  f"{args.max_segments} online steps …", file=sys.stderr)
        results[side] = verify_bound(trace, predictor=loaded.get(side), side=side, online=online, train_config=cfg,
                                     seed=args.seed, max_segments=args.max_segments)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        stem = trace.name.replace("/", "_")
        _write_json(args.out / f"bound_{stem}.json",
                    {"trace": trace.name, "sides": {s: r.to_json() for s, r in results.items()}})
        plot_verification(results, args.out / f"bound_verification_{stem}.png", dpi=args.dpi)
    return results


def _sweep(args: argparse.Namespace) -> int:
    import torch

    from ..bound.figures import plot_parameter_space
    from ..bound.sweep import default_settings, run_sweep

    torch.set_num_threads(1)
    trace = _load(args)
    settings = default_settings(epochs=args.epochs)
    if args.settings is not None:
        settings = settings[: max(args.settings, 1)]

    def progress(done: int, total: int) -> None:
        if not args.json:
            print(f"  {done}/{total} trainings done", file=sys.stderr)

    result = run_sweep(trace, settings, jobs=args.jobs, side=args.side, segment_len=args.segment_len,
                       base=_train_config(args), seed=args.seed, progress=progress)
    if args.out is not None:
        args.out.mkdir(parents=True, exist_ok=True)
        stem = trace.name.replace("/", "_")
        _write_json(args.out / f"bound_sweep_{stem}.json", result.to_json())
        plot_parameter_space(result, args.out / f"bound_parameter_space_{stem}.png", dpi=args.dpi)
    if args.json:
        json.dump(result.to_json(), sys.stdout, indent=1)
        sys.stdout.write("\n")
        return 0
    print(f"bound parameter space on {trace.name}, {args.side} side: {len(result.points)} trainings in "
          f"{result.seconds:.1f} s with {args.jobs} job(s)")
    print(f"{'setting':<34} {'λ_max':>10} {'‖Δθ‖²':>10} {'L':>11} {'½ΔθᵀHΔθ':>11} {'bound':>10} {'held':>5}")
    for p in result.points:
        if "error" in p:
            print(f"{p['name']:<34} training diverged: {p['error']}")
            continue
        print(f"{p['name']:<34} {p['lambda_max']:>10.4g} {p['step_sq']:>10.4g} {p['actual']:>11.4g} "
              f"{p['second_order']:>11.4g} {p['bound']:>10.4g} {'yes' if p['holds'] else 'NO':>5}")
    done = [p for p in result.points if "error" not in p]
    print(f"bound held for {sum(p['holds'] for p in done)} of {len(done)} completed trainings"
          + (f" ({len(result.failed)} diverged)" if result.failed else ""))
    return 0
