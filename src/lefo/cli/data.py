"""``lefo datasets``, ``lefo simulate`` and ``lefo plot``: the simulated datasets and their figures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ._args import float_in

__all__ = ["register"]


def register(subparsers: argparse._SubParsersAction) -> None:
    d = subparsers.add_parser("datasets", help="list the simulated datasets",
                              description="List the nine simulated datasets with a one-line description.")
    d.set_defaults(func=_datasets)

    s = subparsers.add_parser(
        "simulate", help="simulate datasets and write them as trace files",
        description="Run the closed-loop teleoperation simulator (1 kHz) for one dataset or all, "
                    "write DIR/NAME.csv (or .parquet) and print a summary table.")
    s.add_argument("name", metavar="NAME|all", help="dataset name (see `lefo datasets`) or 'all'")
    s.add_argument("--seed", type=int, default=0, help="simulation seed (default 0)")
    s.add_argument("--duration", type=float_in(0, 86400, low_open=True), default=None, metavar="SECONDS",
                   help="length in s (default: each dataset's own, 8-12 s)")
    s.add_argument("--out", default="out/datasets", metavar="DIR", help="output folder (default out/datasets)")
    s.add_argument("--format", choices=("csv", "parquet"), default="csv", help="file format (default csv)")
    s.add_argument("--plots", default=None, metavar="PLOT_DIR",
                   help="also draw each trace into PLOT_DIR/NAME.png (as `lefo plot` does)")
    s.set_defaults(func=_simulate)

    p = subparsers.add_parser(
        "plot", help="plot a trace file (position, velocity, force of both sides)",
        description="Draw both sides' position, velocity and force over time (x, y, z columns), "
                    "human solid, robot dashed, contact phases shaded.")
    p.add_argument("trace", metavar="TRACE_FILE", help="trace file (csv, parquet, npy, archive pair)")
    p.add_argument("--out", required=True, metavar="FILE.png", help="image file to write (.png, .pdf, .svg)")
    p.add_argument("--dpi", type=int, default=80, help="resolution (default 80)")
    p.add_argument("--title", default=None, help="figure title (default: trace name and size)")
    p.set_defaults(func=_plot)


def _datasets(args: argparse.Namespace) -> int:
    from ..sim import DATASETS

    width = max(len(name) for name in DATASETS)
    print(f"{'dataset':<{width}}  {'default':>7}  description")
    for name, scenario in DATASETS.items():
        print(f"{name:<{width}}  {scenario.default_duration_s:>6.1f}s  {scenario.description}")
    return 0


def _simulate(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..io import write_trace
    from ..sim import DATASETS, get_scenario, simulate

    names = list(DATASETS) if args.name == "all" else [get_scenario(args.name).name]
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} exists and is not a folder; give a folder path")
    out.mkdir(parents=True, exist_ok=True)
    plots = Path(args.plots) if args.plots else None
    if plots is not None:
        if plots.exists() and not plots.is_dir():
            raise ConfigError(f"--plots {plots} exists and is not a folder; give a folder path")
        plots.mkdir(parents=True, exist_ok=True)
    header = (f"{'dataset':<34} {'samples':>7} {'dur s':>6} {'|F|max H':>8} {'|F|max R':>8} "
              f"{'contact':>7} {'fwd red.':>8} {'bwd red.':>8}  file")
    for i, name in enumerate(names):
        trace = simulate(name, seed=args.seed, duration=args.duration)
        if i == 0:  # after the first run, so that a bad --seed/--duration prints only the error
            print(header)
            print("-" * len(header))
        path = write_trace(trace, out / f"{name}.{args.format}")
        if plots is not None:
            from ..plotting import plot_trace

            plot_trace(trace, plots / f"{name}.png")
        st = trace.params["stats"]
        print(f"{name:<34} {len(trace):>7d} {trace.duration:>6.2f} {st['max_force_n']['human']:>7.2f}N "
              f"{st['max_force_n']['robot']:>7.2f}N {100 * st['contact_fraction']:>6.1f}% "
              f"{100 * st['packet_rate_reduction']['forward']:>7.1f}% "
              f"{100 * st['packet_rate_reduction']['backward']:>7.1f}%  {path}")
        sys.stdout.flush()
    print("fwd/bwd red.: deadband packet-rate reduction, human->robot (position+velocity) and "
          "robot->human (force)")
    return 0


def _plot(args: argparse.Namespace) -> int:
    from ..io import read_trace
    from ..plotting import plot_trace

    trace = read_trace(args.trace)
    path = plot_trace(trace, args.out, title=args.title, dpi=args.dpi)
    print(f"wrote {path}")
    return 0
