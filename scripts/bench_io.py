"""Benchmark of trace file I/O: reading a 100 k-row archive pair, and our own formats.

    .venv/bin/python scripts/bench_io.py [--rows 100000] [--repeat 3]

Prints seconds per operation (best of ``--repeat``) and, for each reader, the ratio against
a baseline measured in the same run: pandas parsing the same files with nothing else
(no validation, alignment or resampling).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd

from lefo.io import read_archive_pair, read_trace, write_archive_recording, write_trace
from lefo.trace import Trace


def best(fn, repeat: int) -> float:
    times = []
    for _ in range(repeat):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return min(times)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--rows", type=int, default=100_000)
    parser.add_argument("--repeat", type=int, default=3)
    args = parser.parse_args(argv)
    n = args.rows
    rng = np.random.default_rng(0)
    t = np.arange(n) / 1000.0
    human = np.column_stack([np.sin(t[:, None] * [1.0, 2.0, 3.0]) * 0.01, rng.normal(size=(n, 6)) * 0.1])
    trace = Trace(t, human, np.round(human * 0.9, 6), name="bench")
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        client, server = write_archive_recording(trace, folder, "bench", jitter_us=100.0, seed=1)
        raw = best(lambda: (pd.read_csv(client), pd.read_csv(server)), args.repeat)
        full = best(lambda: read_archive_pair(client), args.repeat)
        print(f"archive pair, {n} rows per file ({(client.stat().st_size + server.stat().st_size) / 1e6:.1f} MB)")
        print(f"  pandas parse only (baseline)                     {raw:8.3f} s")
        print(f"  read_archive_pair (+ validate, align, resample)  {full:8.3f} s   ratio {full / raw:5.2f}")
        for suffix in (".csv", ".parquet", ""):
            path = folder / f"ours{suffix}"
            w = best(lambda: write_trace(trace, path), args.repeat)
            r = best(lambda: read_trace(path), args.repeat)
            if suffix == ".csv":
                base = best(lambda: pd.read_csv(path, skiprows=1), args.repeat)
            elif suffix == ".parquet":
                base = best(lambda: pd.read_parquet(path), args.repeat)
            else:
                base = best(lambda: [np.load(path / f) for f in ("human.npy", "robot.npy", "time.npy")], args.repeat)
            label = suffix or "npy folder"
            print(f"  {label:<10s} write {w:7.3f} s   read {r:7.3f} s   baseline read {base:7.3f} s   ratio {r / base:5.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
