"""Real-time commands: ``bench``, ``conceal``, ``conceal-sweep``, ``teleop``."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from typing import Any

from ._mapping import add_map_option
from ._args import int_in

__all__ = ["register"]


def _add_source(p: argparse.ArgumentParser) -> None:
    src = p.add_mutually_exclusive_group()
    src.add_argument("--dataset", help="simulate this dataset (see lefo datasets)")
    src.add_argument("--trace", help="read this trace file")
    p.add_argument("--sim-seed", type=int, default=0, help="simulator seed for --dataset (default 0)")
    p.add_argument("--sim-duration", type=float, default=None,
                   help="simulated seconds for --dataset (default: the dataset's)")
    add_map_option(p)


def _add_loss(p: argparse.ArgumentParser, loss_default: float) -> None:
    p.add_argument("--loss", type=float, default=loss_default, help=f"packet loss rate, a fraction (default {loss_default})")
    p.add_argument("--burst", type=float, default=1.0,
                   help="mean loss-burst length in packets: 1 = Bernoulli, > 1 = Gilbert-Elliott (default 1)")
    p.add_argument("--delay", type=float, default=0.0, help="one-way delay, ms (default 0)")
    p.add_argument("--jitter", type=float, default=0.0, help="mean extra uniform jitter, ms (default 0)")
    p.add_argument("--seed", type=int, default=0, help="channel seed (default 0)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")


def _add_guard(p: argparse.ArgumentParser) -> None:
    p.add_argument("--guard", type=float, default=0.5,
                   help="clip every method's change from the newest real row to the changes met in training, "
                        "widened by this fraction of their range (default 0.5; hold is never changed)")
    p.add_argument("--no-guard", dest="guard", action="store_const", const=None, help="no guard")


def _trace(args: argparse.Namespace, checkpoint: str | None) -> Any:
    from ..errors import ConfigError
    from ..realtime.methods import runs_trace
    from ..runs import load_source

    if args.dataset or args.trace:
        return load_source(args.dataset, args.trace, args.sim_seed, args.sim_duration, mapping=args.map)[0]
    trace = runs_trace(checkpoint) if checkpoint else None
    if trace is None:
        raise ConfigError("give --dataset NAME or --trace FILE (the checkpoint folder keeps no trace)")
    return trace


def _bench(args: argparse.Namespace) -> int:
    from ..realtime.bench import run_bench

    result = run_bench(args.checkpoint, repeats=args.repeats, seed=args.seed)
    print(json.dumps(result.to_json(), indent=2) if args.json else result.to_text())
    return 0


def _conceal_methods(args: argparse.Namespace) -> list[Any]:
    """The methods of ``lefo conceal`` for :func:`lefo.api.conceal`: registry names, and the
    checkpoint's networks as the fitted estimators :func:`lefo.api.load` gives."""
    from .. import registry
    from ..api import load
    from ..errors import ConfigError

    pair = load(args.checkpoint) if args.checkpoint else None
    network = pair["human"].name if pair else None
    if args.methods is None:  # every baseline, and the checkpoint's network
        names = ([network] if network else []) + list(registry.baseline_names())
        if pair is None:
            print("lefo conceal: no --checkpoint, so the trained networks are left out", file=sys.stderr)
    else:
        names = list(registry.parse_methods(args.methods))
    items: list[Any] = []
    for m in names:
        if m not in registry.checkpoint_names():
            items.append(m)
        elif pair is None:
            raise ConfigError(f"method {m!r} needs a checkpoint (--checkpoint DIR)")
        elif m != network:
            raise ConfigError(f"--checkpoint {args.checkpoint} holds {network!r} networks, not {m!r}")
        else:
            items.append(pair)
    return items


def _boundary(items: list[str]) -> Any:
    from ..conceal.replay import DEFAULT_BOUNDARY, Boundary
    from ..errors import ConfigError

    sides = {"human": DEFAULT_BOUNDARY.human, "robot": DEFAULT_BOUNDARY.robot}
    for item in items:
        side, eq, groups = item.partition("=")
        if side not in sides or not eq:
            raise ConfigError(f"--hide {item!r}: expected human=GROUPS or robot=GROUPS (GROUPS: a comma-separated "
                              "list of position, velocity, force, or none)")
        sides[side] = tuple(g for g in groups.split(",") if g and g != "none")
    return Boundary(**sides)


def _conceal(args: argparse.Namespace) -> int:
    from ..api import conceal

    methods = _conceal_methods(args)
    source = args.dataset or _trace(args, args.checkpoint)  # simulated: closed loop; recorded: the boundary replay
    result = conceal(source, methods, loss=args.loss, burst=args.burst, seed=args.seed,
                     duration=args.sim_duration if args.dataset else None,
                     transport=args.transport if args.dataset else None, boundary=_boundary(args.hide),
                     guard=args.guard, allow_fitted=True)  # a checkpoint may be replayed on any trace
    session = result.session
    if args.json:
        print(json.dumps(result.to_json(), indent=2, allow_nan=False))
    else:
        print(session.to_markdown())
        for method, run in session.runs.items():
            tx = ", ".join(f"{d}: {t['packets']} packets, {t['lost']} lost" for d, t in run.transport.items())
            print(f"{method}: {tx}")
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from ..conceal.loop import DEFAULT_TRANSPORT
    from ..conceal.sweep import run_sweep
    from ..conceal.sweep_report import write_sweep
    from ..conceal.sweep_tables import goal_lines
    from ..conceal.sweep_transport import transport_goal_lines
    from ..realtime.sweep import full_config, quick_config, runner_for, usable_methods

    mode = "replay" if args.trace else "closed-loop"
    sources = tuple(args.trace or args.datasets or ()) or None
    transports = tuple(args.transports.split())
    make = quick_config if args.quick else full_config
    kw = {} if args.quick else {"seeds": args.seeds}
    base = dataclasses.replace(make(mode, sources, transports=transports, guard=args.guard, **kw), mapping=args.map)
    transports = base.transports  # a replay has no deadband transport
    methods, notes = usable_methods(mode, base.sources[0], None if args.methods is None else tuple(
        args.methods.replace(",", " ").split()), args.guard, mapping=args.map)
    config = dataclasses.replace(base, methods=methods, rates=tuple(args.rates) if args.rates else base.rates,
                                 bursts=tuple(args.bursts) if args.bursts else base.bursts,
                                 duration_s=args.duration if args.duration is not None else base.duration_s)
    for note in notes:
        print(f"lefo conceal-sweep: {note}", file=sys.stderr)

    def progress(i: int, n: int, cell: Any) -> None:
        if not args.quiet and (i == n or i % max(1, n // 20) == 0):
            print(f"{i}/{n} cells ({cell.source}, seed {cell.seed}, {cell.rate:.0%} / {cell.burst:g}, {cell.transport})",
                  file=sys.stderr, flush=True)

    result = run_sweep(config, runner_for(mode), jobs=args.jobs, progress=progress)
    parts = ["lefo", "conceal-sweep", *(["--quick"] if args.quick else []), "--out", args.out, "--jobs", str(args.jobs)]
    for flag, given in (("--datasets", args.datasets), ("--trace", args.trace), ("--map", args.map and [args.map]),
                        ("--rates", args.rates), ("--bursts", args.bursts)):
        if given:
            parts += [flag, *map(str, given)]
    if args.methods is not None:
        parts += ["--methods", args.methods]
    if not args.quick:
        parts += ["--seeds", str(args.seeds)]
    parts += [*(["--transports", args.transports] if mode == "closed-loop" else []), *(["--no-guard"] if args.guard is None else ["--guard", str(args.guard)])]
    if args.duration is not None:
        parts += ["--duration", str(args.duration)]
    note = (f"Made by `{' '.join(shlex.quote(p) for p in parts)}` in {result.wall_s:.0f} s "
            f"({args.jobs} worker processes).")
    default = DEFAULT_TRANSPORT.spec if DEFAULT_TRANSPORT.spec in transports else transports[-1]
    paths = write_sweep(result, args.out, note=note, default_transport=default)
    if args.json:
        print(json.dumps({"mode": mode, "wall_s": result.wall_s, "files": {k: str(v) for k, v in paths.items()}}))
    else:
        print(f"concealment sweep ({mode}): {len(result.rows)} rows in {result.wall_s:.1f} s")
        for tr in transports:
            print("\n".join(goal_lines(result, tr)))
        print("\n".join(transport_goal_lines(result, default)))
        print("wrote " + ", ".join(str(p) for p in paths.values()))
    return 0


def _teleop(args: argparse.Namespace) -> int:
    from ..errors import ConfigError
    from ..realtime.methods import lean_models
    from ..realtime.teleop import TeleopConfig, format_report, run_teleop

    if args.closed_loop and not args.dataset:
        raise ConfigError("--closed-loop runs the simulator's operator and environment: give --dataset NAME "
                          "(a recorded --trace can only be replayed)")
    trace, start = None, 0
    if not args.closed_loop:
        trace = _trace(args, args.checkpoint)
        start = args.start_row
        if start is None:  # the test part, unless the session is longer than it
            start = trace.split_indices()[1]
            if start + int(args.session * 1000) > len(trace):
                start = max(0, len(trace) - int(args.session * 1000))
    config = TeleopConfig(duration_s=args.session, mode="closed-loop" if args.closed_loop else "replay",
                          dataset=args.dataset, sim_seed=args.sim_seed, start_row=start, loss_rate=args.loss,
                          burst_mean=args.burst, delay_ms=args.delay, jitter_ms=args.jitter, duplicate=args.duplicate,
                          seed=args.seed, method=args.method, boundary=_boundary(args.hide),
                          **({"transport": args.transport} if args.transport else {}),
                          bind=args.bind, period_us=args.period_us, guard=args.guard, key_file=args.key_file,
                          authenticate=not args.no_auth)
    models = lean_models(args.checkpoint) if args.checkpoint else {}
    report = run_teleop(trace, models, config)
    print(json.dumps(report, indent=2) if args.json else format_report(report))
    if report.get("interrupted"):
        return 130
    if not report["complete"]:
        print("lefo teleop: the session did not complete: " + "; ".join(report["problems"]), file=sys.stderr)
        return 1
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    """The real-time commands: bench, conceal, conceal-sweep, teleop."""
    _register_bench(sub)
    _register_conceal(sub)
    _register_sweep(sub)
    _register_teleop(sub)


def _register_bench(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="per-prediction latency: lean streaming path vs PyTorch eager",
                       description="Per-prediction latency, batch 1, one thread, of both networks through the "
                                   "streaming path, the bare lean kernel, NumPy, onnxruntime and PyTorch eager.")
    p.add_argument("--checkpoint", help="time this checkpoint's networks (default: freshly initialised default-size ones)")
    p.add_argument("--repeats", type=int_in(10, 10_000_000), default=20000, help="timed calls per path (default 20000)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", action="store_true")
    p.set_defaults(func=_bench)


def _register_conceal(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("conceal", help="loss concealment of both receivers, every method, against hold",
                       description="A simulated --dataset runs in closed loop (the losses inside the 1 kHz loop, "
                                   "the concealment displayed and followed, a loss-free reference beside); a "
                                   "--trace file is replayed with an information boundary (own samples that depend "
                                   "on the lost stream are hidden during a loss run). Prints each method's RMSE "
                                   "on the concealed rows and its ratio to hold's; the output names the mode.")
    _add_source(p)
    p.add_argument("--checkpoint", help="LeFo checkpoint (a runs folder, a run-XX folder, or human/ + robot/)")
    p.add_argument("--loss", type=float, default=0.1, help="packet loss rate, a fraction (default 0.1)")
    p.add_argument("--burst", type=float, default=5.0,
                   help="mean loss-burst length in packets: 1 = Bernoulli, > 1 = Gilbert-Elliott (default 5)")
    p.add_argument("--seed", type=int, default=0, help="simulation and channel seed (default 0)")
    p.add_argument("--methods", default=None,
                   help="comma-separated names from the method registry (lefo and mse come from --checkpoint; "
                        "default: every method, the network if a checkpoint is given; hold is always included)")
    p.add_argument("--transport", default=None,
                   help="closed loop: the deadband transport, scheme[:key=ms,...] with scheme plain, refresh, "
                        "model or ack (default: the closed loop's, ack:keepalive_ms=1)")
    p.add_argument("--hide", action="append", default=[], metavar="SIDE=GROUPS",
                   help="replay: own feature groups a receiver may not see during a loss run, e.g. "
                        "human=force (the default) or robot=none (repeatable)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    _add_guard(p)
    p.set_defaults(func=_conceal)


def _register_sweep(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("conceal-sweep", help="concealment over loss rates x mean bursts x datasets x seeds: tables + figures",
                       description="Every method conceals both receivers over a grid of loss rates, mean bursts, "
                                   "datasets and seeds: in the simulator's closed loop (datasets) or in the replay "
                                   "of recorded traces with the information boundary (--trace). Writes sweep.md, "
                                   "sweep.json, sweep.csv, loops.csv and figures; prints issue 11's goals as PASS/FAIL.")
    src = p.add_mutually_exclusive_group()
    src.add_argument("--datasets", nargs="+", help="simulated datasets, closed loop (default: all nine)")
    src.add_argument("--trace", nargs="+", help="recorded trace files, replay with the information boundary")
    add_map_option(p)
    p.add_argument("--out", required=True, help="folder for the sweep's files")
    p.add_argument("--quick", action="store_true",
                   help="the small grid of make run: 10%% loss, mean bursts 5 and 20, one seed, 4 s runs, four "
                        "datasets (tapping, tap-and-hold, drag, free air) unless --datasets")
    p.add_argument("--rates", type=float, nargs="+", help="loss rates, fractions (default 0.01 0.05 0.10 0.20)")
    p.add_argument("--bursts", type=float, nargs="+", help="mean loss bursts, packets (default 1 5 20)")
    p.add_argument("--seeds", type=int, default=10, help="seeds 0 .. N-1 per dataset (default 10; --quick: 1)")
    p.add_argument("--methods", default=None,
                   help="comma-separated registered methods, or HUMAN/ROBOT pairs such as contact/reach (default: "
                        "every one that conceals in a running system; a one-sided one paired with hold)")
    p.add_argument("--transports", default="plain ack:keepalive_ms=1",
                   help="closed loop: deadband transports, space-separated scheme[:key=ms,...] (plain, refresh, "
                        "model, ack; default: plain and the closed loop's default, ack with a keep-alive on every "
                        "silent tick); issue 15's goals are checked for the default or else the last. A replay "
                        "sends every sample")
    p.add_argument("--duration", type=float, default=None, help="simulated seconds per run (default: the dataset's)")
    p.add_argument("--jobs", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument("--json", action="store_true", help="print the files written as JSON")
    _add_guard(p)
    p.set_defaults(func=_sweep)


def _register_teleop(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("teleop", help="a live 1 kHz session: operator and remote processes over UDP",
                       description="Operator (human side) and remote (robot side) endpoints as two processes "
                                   "exchanging UDP datagrams at 1 kHz through the deadband transport, with a seeded "
                                   "impairment stage; both conceal with the method's kernel, fitted here. "
                                   "--closed-loop runs the simulator's operator and device in one process and the "
                                   "environment in the other; otherwise each replays its side of a trace behind the "
                                   "information boundary. The output names the mode.")
    p.add_argument("--checkpoint", help="LeFo checkpoint (needed for --method lefo or mse)")
    _add_source(p)
    p.add_argument("--closed-loop", action="store_true",
                   help="run the simulator's loop across the two processes (needs --dataset; the session lasts "
                        "--duration simulated seconds from the start)")
    p.add_argument("--duration", dest="session", type=float, default=10.0, help="session length, s (default 10)")
    p.add_argument("--start-row", type=int_in(0, 10**12), default=None,
                   help="replay: first trace row replayed (default: the test part)")
    p.add_argument("--loss", type=float, default=0.0, help="packet loss rate, a fraction (default 0)")
    p.add_argument("--burst", type=float, default=1.0,
                   help="mean loss-burst length in packets: 1 = Bernoulli, > 1 = Gilbert-Elliott (default 1)")
    p.add_argument("--delay", type=float, default=None, help="one-way delay, ms (default: the simulator's, 1)")
    p.add_argument("--jitter", type=float, default=None,
                   help="mean extra uniform jitter, ms (default: the simulator's, 0.5)")
    p.add_argument("--seed", type=int, default=0, help="replay: channel seed (default 0; closed loop: from --sim-seed)")
    p.add_argument("--duplicate", type=float, default=0.0, help="probability a packet is sent twice (default 0)")
    p.add_argument("--method", default="lefo",
                   help="any registered method, as lefo conceal --methods names them (default lefo, which needs "
                        "--checkpoint); fitted here as lefo conceal fits it, run in each endpoint as a kernel")
    p.add_argument("--transport", default=None,
                   help="the deadband transport, scheme[:key=ms,...] with scheme plain, refresh, model or ack "
                        "(default: the closed loop's, ack:keepalive_ms=1)")
    p.add_argument("--hide", action="append", default=[], metavar="SIDE=GROUPS",
                   help="replay: own feature groups a receiver may not see while concealing, e.g. human=force "
                        "(the default) or robot=none (repeatable)")
    p.add_argument("--period-us", type=int_in(100, 100_000), default=1000,
                   help="wall-clock tick, µs (default 1000; the simulated step stays 1 ms)")
    p.add_argument("--bind", default="127.0.0.1", help="address both endpoints bind (default loopback)")
    p.add_argument("--key-file", default=None,
                   help="session key, hex (default: $LEFO_SESSION_KEY, else a fresh random key per session)")
    p.add_argument("--no-auth", action="store_true",
                   help="send untagged datagrams (loopback only; every datagram is HMAC-SHA-256 tagged by default)")
    p.add_argument("--json", action="store_true", help="print the result as JSON")
    _add_guard(p)
    p.set_defaults(func=_teleop)
