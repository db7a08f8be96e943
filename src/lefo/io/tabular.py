"""Traces in our own layout: CSV and Parquet with columns ``time``, ``human_*``, ``robot_*``.

Columns (any order on reading, this order on writing): ``time`` (s), then
``human_position_x … human_force_z`` and ``robot_position_x … robot_force_z``
(:func:`lefo.features.columns`).

Metadata (name, sample_rate_hz, seed, params):

- **CSV**: an optional first line ``# lefo: {json}``. Files without it (a plain CSV
  exported by someone else) are read too: the name is the file stem and the sample rate
  the ``sample_rate_hz`` argument.
- **Parquet**: the schema's key-value metadata under the key ``lefo`` (the same JSON).

Floats are written with Python's shortest round-trip repr, so write → read is exact.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import IO

import numpy as np
import pandas as pd

from ..errors import DataError
from ..features import TIME_COLUMN, columns, side_columns
from ..trace import Trace
from .._files import atomic_file
from ._checks import ReadOptions, check_finite, check_gaps, check_increasing, check_plausible, numeric_matrix, quoted
from ._csv import read_first_line, read_numeric_csv
from ._meta import metadata_json, parse_metadata

__all__ = ["CSV_META_PREFIX", "PARQUET_META_KEY", "read_csv_trace", "write_csv_trace",
           "read_parquet_trace", "write_parquet_trace"]

log = logging.getLogger(__name__)

#: First line of a lefo CSV: this prefix, then the metadata JSON.
CSV_META_PREFIX = "# lefo: "
#: Parquet schema metadata key holding the metadata JSON.
PARQUET_META_KEY = b"lefo"


def _require_file(path: Path) -> None:
    if not path.exists():
        raise DataError(f"{path}: no such file (check the path)")
    if not path.is_file():
        raise DataError(f"{path}: expected a file, found a folder")
    if path.stat().st_size == 0:
        raise DataError(f"{path}: the file is empty; expected a header row "
                        f"({', '.join(columns()[:2])}, …) and data rows")


def _is_number(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def _select_columns(frame: pd.DataFrame, path: Path) -> pd.DataFrame:
    """Our layout's 19 columns in order; an error lists any missing or unknown ones."""
    frame.columns = [str(c).strip() for c in frame.columns]
    expected = columns()
    found = list(frame.columns)
    missing = [c for c in expected if c not in found]
    extra = [c for c in found if c not in expected]
    if missing or extra:
        parts = []
        if missing:
            parts.append(f"missing column(s) {', '.join(missing)}")
        if extra:
            parts.append(f"unknown column(s) {', '.join(repr(c) for c in extra)}")
        hint = ""
        if found and all(_is_number(c) for c in found):
            hint = (" The first line holds numbers: the file has no header row (add the line "
                    f"{','.join(expected[:3])},… so the first sample is not taken for it).")
        elif found and found[0].lower() == "timestamp":
            hint = (" This looks like a file of the recorded archive: name it *Client.csv or "
                    "*Server.csv beside its partner and read that.")
        raise DataError(
            f"{path}: {'; '.join(parts)}. Expected exactly the columns {TIME_COLUMN}, "
            f"human_position_x … human_force_z, robot_position_x … robot_force_z.{hint}"
        )
    return frame[expected]


def _trace_from_values(values: np.ndarray, path: Path, meta: dict | None, sample_rate_hz: float,
                       first_data_line: int | None, options: ReadOptions) -> Trace:
    labels = quoted(columns())
    check_finite(values, labels, path, first_data_line)
    check_increasing(values[:, 0], repr(TIME_COLUMN), path, first_data_line)
    if values.shape[0] > 1:
        period = float(np.median(np.diff(values[:, 0])))
        check_gaps(values[:, 0], period, options.max_gap_samples, repr(TIME_COLUMN), path, first_data_line)
    if options.value_limits is not None:
        n = len(side_columns("human"))
        for k in range(2):  # human columns 1..9, robot 10..18
            check_plausible(values[:, 1 + k * n:1 + (k + 1) * n], labels[1 + k * n:1 + (k + 1) * n], path,
                            first_data_line, options.value_limits)
    if meta is None:
        meta = {"name": path.stem, "sample_rate_hz": float(sample_rate_hz), "seed": None, "params": {}}
        if values.shape[0] > 1:
            dt = float(np.median(np.diff(values[:, 0])))
            if abs(dt * sample_rate_hz - 1.0) > 0.01:
                log.warning("%s: median time step %.6g s does not match sample_rate_hz=%g",
                            path, dt, sample_rate_hz)
    n_h = len(side_columns("human"))
    return Trace(time=values[:, 0], human=values[:, 1:1 + n_h], robot=values[:, 1 + n_h:], **meta)


def read_csv_trace(path: str | os.PathLike, *, sample_rate_hz: float = 1000.0,
                   options: ReadOptions | None = None) -> Trace:
    """Read a CSV in our layout (with or without the ``# lefo:`` metadata line).

    Read in chunks and checked as it comes (see :class:`~lefo.io.ReadOptions`: row limit,
    gaps, plausible values); bytes that are not UTF-8 are an error naming the byte and line.
    """
    options = options or ReadOptions()
    path = Path(path)
    _require_file(path)
    first = read_first_line(path)
    meta = None
    skip = 0
    if first.startswith(CSV_META_PREFIX):
        meta = parse_metadata(first[len(CSV_META_PREFIX):].strip(), f"{path} line 1")
        skip = 1
    first_data_line = skip + 2  # 1-based: [metadata], header, then data

    def convert(chunk: pd.DataFrame, row0: int) -> np.ndarray:  # checked as it comes: a bad file fails early
        values = numeric_matrix(_select_columns(chunk, path), path, first_data_line, row0=row0)
        check_finite(values, quoted(columns()), path, first_data_line, row0=row0)
        return values

    empty = f"no header row after the metadata line; expected the columns {', '.join(columns()[:2])}, … and data rows"
    _, values = read_numeric_csv(path, skiprows=skip, header=0, max_rows=options.max_rows, convert=convert,
                                 empty=empty)
    if values.shape[0] == 0:
        raise DataError(f"{path}: has a header but no data rows; expected at least one sample")
    return _trace_from_values(values, path, meta, sample_rate_hz, first_data_line, options)


def _frame(trace: Trace) -> pd.DataFrame:
    data = np.column_stack([trace.time, trace.human, trace.robot])  # (n, 19)
    return pd.DataFrame(data, columns=columns())


def _serialise_csv(trace: Trace, fh: IO[str]) -> None:
    fh.write(CSV_META_PREFIX + metadata_json(trace) + "\n")
    _frame(trace).to_csv(fh, index=False, lineterminator="\n")


def write_csv_trace(trace: Trace, path: str | os.PathLike) -> Path:
    """Write ``trace`` as CSV (metadata line first), atomically. Returns the path."""
    path = Path(path)
    with atomic_file(path, "w") as fh:
        _serialise_csv(trace, fh)
    log.debug("wrote %s (%d rows)", path, len(trace))
    return path


def read_parquet_trace(path: str | os.PathLike, *, sample_rate_hz: float = 1000.0,
                       options: ReadOptions | None = None) -> Trace:
    """Read a Parquet file in our layout (metadata from the ``lefo`` schema key if present).

    The row count in the file's footer is checked against ``options.max_rows`` before the
    columns are read; date/time columns are refused.
    """
    import pyarrow as pa
    import pyarrow.parquet as pq

    options = options or ReadOptions()
    path = Path(path)
    _require_file(path)
    try:
        rows = pq.ParquetFile(path).metadata.num_rows
        if rows > options.max_rows:
            raise DataError(f"{path}: has {rows} rows, more than max_rows={options.max_rows}; split the "
                            f"recording, or raise max_rows if the memory is there")
        table = pq.read_table(path)
    except (pa.ArrowException, OSError) as exc:
        raise DataError(f"{path}: not a readable Parquet file ({exc})") from None
    schema_meta = table.schema.metadata or {}
    meta = None
    if PARQUET_META_KEY in schema_meta:
        meta = parse_metadata(schema_meta[PARQUET_META_KEY].decode("utf-8", "replace"), path)
    if table.num_rows == 0:
        raise DataError(f"{path}: has columns but no rows; expected at least one sample")
    frame = _select_columns(table.to_pandas(), path)
    values = numeric_matrix(frame, path, None)
    return _trace_from_values(values, path, meta, sample_rate_hz, None, options)


def _serialise_parquet(trace: Trace, fh: IO[bytes]) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    data = np.column_stack([trace.time, trace.human, trace.robot])  # (n, 19)
    table = pa.table({name: data[:, j] for j, name in enumerate(columns())})
    table = table.replace_schema_metadata({PARQUET_META_KEY: metadata_json(trace).encode("utf-8")})
    pq.write_table(table, fh)


def write_parquet_trace(trace: Trace, path: str | os.PathLike) -> Path:
    """Write ``trace`` as Parquet (metadata in the schema), atomically. Returns the path."""
    path = Path(path)
    with atomic_file(path, "wb") as fh:
        _serialise_parquet(trace, fh)
    log.debug("wrote %s (%d rows)", path, len(trace))
    return path
