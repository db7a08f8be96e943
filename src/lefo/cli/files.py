"""``lefo info FILE`` and ``lefo convert IN OUT``: look at and convert trace files."""

from __future__ import annotations

import argparse

from ._mapping import add_map_option

__all__ = ["register"]

_FORMATS = ("CSV, Parquet, an npy folder (human.npy, robot.npy) or STEM_human.npy pair, "
            "or an archive *Client.csv / *Server.csv pair")


def _add_read_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--client-side", choices=("human", "robot"), default="human",
                   help="archive recordings: the side of the *Client.csv file (default: human)")
    p.add_argument("--sample-rate-hz", type=float, default=None,
                   help="archive resampling grid / npy time axis without time.npy / the working rate of a "
                        "--map recording (default: 1000, or the mapping's rate)")
    add_map_option(p)


def _read(path: str, args: argparse.Namespace):
    from ..io import read_trace
    from ..io.mapped import read_mapped

    if args.map:
        return read_mapped(path, args.map, rate_hz=args.sample_rate_hz)
    return read_trace(path, sample_rate_hz=args.sample_rate_hz or 1000.0, client_side=args.client_side)


def register(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser("info", help="summarise a trace file",
                              description=f"Print a trace's size, timing and value ranges. Reads {_FORMATS}.")
    p.add_argument("file", help="trace file or folder")
    _add_read_options(p)
    p.set_defaults(func=_info)

    p = subparsers.add_parser("convert", help="convert a trace between file formats",
                              description=f"Read IN ({_FORMATS}) and write OUT by its suffix: "
                                          ".csv, .parquet, or a folder path without a suffix (npy). "
                                          "The write is atomic.")
    p.add_argument("input", metavar="IN", help="trace file or folder to read")
    p.add_argument("output", metavar="OUT", help="file to write (.csv, .parquet) or npy folder")
    _add_read_options(p)
    p.set_defaults(func=_convert)


def _info(args: argparse.Namespace) -> int:
    import numpy as np

    from ..features import FEATURES, SIDES, UNITS

    trace = _read(args.file, args)
    dt = np.diff(trace.time)
    print(f"name            {trace.name}")
    print(f"samples         {len(trace)}")
    print(f"time            {trace.time[0]:.6f} … {trace.time[-1]:.6f} s")
    print(f"sample rate     {trace.sample_rate_hz:g} Hz"
          + (f" (median step {np.median(dt) * 1e3:.4g} ms)" if dt.size else ""))
    print(f"seed            {trace.seed}")
    for key in sorted(trace.params):
        value = trace.params[key]
        if isinstance(value, (str, int, float, bool)) or value is None:
            print(f"param {key:<20s}{value}")
    _print_layout(trace)
    print(f"{'feature':<16s}" + "".join(f"{s + ' min':>13s}{s + ' max':>13s}" for s in SIDES))
    for j, feature in enumerate(FEATURES):
        unit = UNITS[feature.split("_")[0]]
        row = "".join("       absent       absent" if not trace.present_mask(s)[j] else
                      f"{trace.side(s)[:, j].min():13.5g}{trace.side(s)[:, j].max():13.5g}" for s in SIDES)
        print(f"{feature + ' (' + unit + ')':<16s}" + row)
    return 0


def _print_layout(trace) -> None:
    """Original rate, absent features, trials and split of a mapped recording."""
    res = trace.params.get("resampling")
    if isinstance(res, dict) and "source_rate_hz" in res:
        rates = res.get("source_rates_hz") or [res["source_rate_hz"]]
        print(f"original rate   {', '.join(f'{r:.6g}' for r in rates)} Hz -> {trace.sample_rate_hz:g} Hz "
              f"({', '.join(f'{g}: {r}' for g, r in res.get('rules', {}).items())})")
    for side in ("human", "robot"):
        mask = trace.present_mask(side)
        if not mask.all():
            from ..features import FEATURES

            print(f"absent ({side:5s}) {', '.join(f for f, p in zip(FEATURES, mask) if not p)}")
    segments = trace.params.get("segments")
    if segments:
        split = trace.params.get("split", {})
        print(f"trials          {trace.params.get('trials')} ({split.get('mode')} split, rows "
              f"{trace.split_indices()[0]} / {trace.split_indices()[1]} / {len(trace)})")
        conditions: dict[str, set] = {}
        for seg in segments:
            conditions.setdefault(seg["condition"], set()).add(seg["trial"])
        for cond, trials in sorted(conditions.items()):
            parts = sorted({seg["part"] for seg in segments if seg["condition"] == cond})
            print(f"condition       {cond}: {len(trials)} trial(s), in {', '.join(parts)}")


def _convert(args: argparse.Namespace) -> int:
    from ..io import write_trace

    trace = _read(args.input, args)
    out = write_trace(trace, args.output)
    print(f"wrote {out} ({len(trace)} samples, {trace.duration:.3f} s)")
    return 0
