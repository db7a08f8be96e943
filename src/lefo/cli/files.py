"""``lefo info FILE`` and ``lefo convert IN OUT``: look at and convert trace files."""

from __future__ import annotations

import argparse

__all__ = ["register"]

_FORMATS = ("CSV, Parquet, an npy folder (human.npy, robot.npy) or STEM_human.npy pair, "
            "or an archive *Client.csv / *Server.csv pair")


def _add_read_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--client-side", choices=("human", "robot"), default="human",
                   help="archive recordings: the side of the *Client.csv file (default: human)")
    p.add_argument("--sample-rate-hz", type=float, default=1000.0,
                   help="archive resampling grid / npy time axis without time.npy (default: 1000)")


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
    from ..io import read_trace

    trace = read_trace(args.file, sample_rate_hz=args.sample_rate_hz, client_side=args.client_side)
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
    print(f"{'feature':<16s}" + "".join(f"{s + ' min':>13s}{s + ' max':>13s}" for s in SIDES))
    for j, feature in enumerate(FEATURES):
        unit = UNITS[feature.split("_")[0]]
        row = "".join(f"{trace.side(s)[:, j].min():13.5g}{trace.side(s)[:, j].max():13.5g}" for s in SIDES)
        print(f"{feature + ' (' + unit + ')':<16s}" + row)
    return 0


def _convert(args: argparse.Namespace) -> int:
    from ..io import read_trace, write_trace

    trace = read_trace(args.input, sample_rate_hz=args.sample_rate_hz, client_side=args.client_side)
    out = write_trace(trace, args.output)
    print(f"wrote {out} ({len(trace)} samples, {trace.duration:.3f} s)")
    return 0
