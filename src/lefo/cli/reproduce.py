"""``lefo reproduce``: the paper's experiments end to end, cached and resumable, and their report."""

from __future__ import annotations

import argparse
import logging
import os
import sys
import time

from .. import registry
from .._optional import require_extra
from ._mapping import add_map_option
from ._args import int_in

__all__ = ["register"]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "reproduce",
        help="run the paper's experiments (all datasets, baselines, bound, concealment) and write a report",
        description="Train LeFo on both sides --runs times per dataset beside the baselines and the MSE ablation, "
                    "evaluate on the chronological test part, time inference, verify the Taylor bound, sweep the "
                    "bound's parameter space and loss concealment; write OUT/report.html, report.md, results.csv "
                    "and results.json. Every cell is cached under OUT/cache by its configuration's hash: run the "
                    "same command again to resume; a changed setting recomputes only what it touches.",
    )
    p.add_argument("--data", metavar="DIR", help="read traces from DIR (the recorded archive's layout, or CSV / "
                                                  "Parquet / npy files) instead of simulating the seven datasets")
    add_map_option(p)
    p.add_argument("--runs", type=int_in(1, 1000), default=None,
                   help="trainings per method and dataset, 1-1000 (default 10; 3 with --quick)")
    p.add_argument("--quick", action="store_true", help="a few runs and short trainings, all datasets and figures "
                                                         "(under 10 minutes on 2 cores)")
    p.add_argument("--out", default="results", metavar="DIR", help="output folder (default: results)")
    p.add_argument("--jobs", type=int_in(1, 1024), default=os.cpu_count() or 1,
                   help="local worker processes, 1-1024 (default: the number of cores)")
    p.add_argument("--backend", choices=("local", "ray"), default="local",
                   help="local processes, or one Ray task per cell")
    p.add_argument("--address", default=None, metavar="ADDR",
                   help="Ray cluster address (default / 'local': start a local Ray; 'auto': the running cluster)")
    p.add_argument("--datasets", nargs="+", metavar="NAME", help="only these datasets (default: the paper's seven)")
    p.add_argument("--methods", nargs="+", default=None, metavar="NAME", choices=registry.two_sided_names(),
                   help="methods to compare, from the registry: " + ", ".join(registry.two_sided_names()) + " (default: " + ", ".join(registry.one_step_names()) + "; the one-sided concealers contact and reach are compared by lefo conceal / conceal-sweep)"
                        + " (default: all; lefo is required)")
    p.add_argument("--seed", type=int, default=0, help="base seed of simulation and training (default 0)")
    p.add_argument("--dry-run", action="store_true", help="print the grid (cells cached / to compute) and stop")
    p.add_argument("--quiet", action="store_true", help="no progress bars (the log file is still written)")
    p.set_defaults(func=_run)


def _command_line(args: argparse.Namespace) -> str:
    parts = ["lefo reproduce"]
    if args.data:
        parts.append(f"--data {args.data}")
    if args.map:
        parts.append(f"--map {args.map}")
    if args.quick:
        parts.append("--quick")
    if args.runs is not None:
        parts.append(f"--runs {args.runs}")
    if args.datasets:
        parts.append("--datasets " + " ".join(args.datasets))
    if args.methods:
        parts.append("--methods " + " ".join(args.methods))
    if args.seed:
        parts.append(f"--seed {args.seed}")
    parts.append(f"--out {args.out}")
    if args.backend != "local":
        parts.append(f"--backend {args.backend}" + (f" --address {args.address}" if args.address else ""))
    return " ".join(parts)


def _dry_run(cells: list, args: argparse.Namespace) -> int:
    """Print the grid: per kind, cells cached / to compute; then every recompute that is not a first run, and why."""
    from ..reproduce.cache import Cache
    from ..reproduce.grid import collect
    from ..reproduce.runner import cache_status

    grid = collect(cells)
    status = cache_status(grid, Cache(os.path.join(args.out, "cache")))
    kinds: dict[str, list[int]] = {}
    for key, c in grid.items():
        kinds.setdefault(c.kind.name, [0, 0])[status[key] is None] += 1
    for kind, (todo, cached) in sorted(kinds.items()):
        print(f"{kind:12s} {todo + cached:5d} cells, {cached:5d} cached")
    redo = [(grid[k], r) for k, r in status.items() if r is not None and r != "not computed yet"]
    for cell, reason in redo:
        print(f"would recompute {cell.kind.name}/{cell.key} ({cell.label}): {reason}")
    done = sum(r is None for r in status.values())
    est = sum(grid[k].kind.cost_s for k, r in status.items() if r is not None) / max(1, args.jobs)
    print(f"{len(grid)} cells, {done} cached, {len(redo)} to recompute; about {est / 60:.0f} min with --jobs "
          f"{args.jobs} (cell costs measured on a 2-core machine; a loaded machine takes longer)")
    return 0


def _run(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..reproduce.assemble import assemble, machine_info
    from ..reproduce.plan import build_plan, full_settings, quick_settings
    from ..reproduce.report import write_report
    from ..reproduce.runner import check_out, run_grid
    from ..reproduce.sources import data_sources, simulated_sources
    from ..reproduce.published import DATASETS

    t0 = time.perf_counter()
    check_out(args.out)
    if args.backend == "ray":  # say which extra to install before planning anything
        require_extra("ray", "the Ray backend (lefo reproduce --backend ray)")
    changes = {"seed": args.seed}
    if args.methods:
        changes["methods"] = tuple(args.methods)
    if args.runs is not None:
        changes["runs"] = args.runs
    notes: list[str] = []
    if args.data:
        sources, notes = data_sources(args.data, args.map)
        names = tuple(args.datasets) if args.datasets else tuple(sources)
        missing = [n for n in names if n not in sources]
        if missing:
            raise ConfigError(f"--datasets {' '.join(missing)}: not found under {args.data}; found: {', '.join(sources)}")
        changes.update(datasets=names, data=str(args.data))
    else:
        if args.map:
            raise ConfigError("--map reads the recordings of --data DIR; give --data too")
        names = tuple(args.datasets) if args.datasets else DATASETS
        sources = simulated_sources(names, args.seed, None)
        changes["datasets"] = names
    settings = (quick_settings if args.quick else full_settings)(**changes)
    plan = build_plan(settings, sources)
    cells = plan.cells()
    if args.dry_run:
        return _dry_run(cells, args)
    # the bars own stderr: the console shows warnings only; everything goes to OUT/reproduce.log
    if not args.verbose:
        for h in logging.getLogger().handlers:
            h.setLevel(logging.WARNING)
    run = run_grid(cells, args.out, jobs=args.jobs, backend=args.backend, address=args.address,
                   progress=not args.quiet)
    wall = time.perf_counter() - t0
    data = assemble(plan, run, command=_command_line(args), wall_s=wall, machine=machine_info(args.jobs, args.backend),
                    notes=notes)
    paths = write_report(data, args.out)
    wall = time.perf_counter() - t0
    print(f"lefo reproduce: {len(run.cells)} cells ({len(run.computed)} computed, {len(run.cached)} cached, "
          f"{len(run.failed)} failed, {len(run.skipped)} skipped)")
    for key, err in run.failed.items():
        print(f"  failed: {run.cells[key].label}: {err}", file=sys.stderr)
    print(f"report: {paths['html']}  (also {paths['md'].name}, {paths['csv'].name}, {paths['json'].name})")
    print(f"wall-clock time: {wall:.1f} s ({wall / 60:.1f} min)")
    return 0 if run.ok else 1
