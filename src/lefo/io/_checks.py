"""Checks shared by the readers: every failure names the file, the column and the row.

Rows are reported twice: as the 0-based data row (what ``Trace`` and numpy index) and as
the 1-based line of the file (what an editor shows), ``line = row + first_data_line``.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..errors import DataError

__all__ = ["quoted", "numeric_matrix", "check_finite", "check_increasing", "at_row", "check_plausible",
           "check_gaps", "VALUE_LIMITS", "MAX_GAP_SAMPLES", "MAX_ROWS", "TIME_UNITS", "infer_time_unit", "ReadOptions"]

#: Largest plausible magnitude per feature group in lefo's units (position m, velocity m/s,
#: force N): far beyond any haptic device or robot arm, so only a unit error or a damaged
#: file reaches it. Readers take ``value_limits`` (None: no check).
VALUE_LIMITS: dict[str, float] = {"position": 100.0, "velocity": 1000.0, "force": 100_000.0}
#: A step between samples longer than this many sample periods is a gap (readers: ``max_gap_samples``).
MAX_GAP_SAMPLES = 5.0
#: Timestamp units and their length in µs; the archive's is µs.
TIME_UNITS: dict[str, float] = {"s": 1e6, "ms": 1e3, "us": 1.0, "ns": 1e-3}
#: Default limit on a file's data rows (and on a resampled trace): 10 million, 2.8 h at 1 kHz.
MAX_ROWS = 10_000_000


@dataclass(frozen=True)
class ReadOptions:
    """What the readers check, and how strictly (every reader takes one; the defaults are safe).

    max_rows: most data rows a file (or a resampled archive recording) may have.
    max_gap_samples: a step longer than this many sample periods is an error naming the row;
        None reads across gaps (then :func:`lefo.io.split_at_gaps` cuts the trace there).
    value_limits: feature group → largest plausible |value| in lefo's units (m, m/s, N);
        None: no check.
    timestamp_unit: the archive's timestamp unit ("s", "ms", "us", "ns"); None infers it
        from the spacing (and refuses two sides that disagree).
    """

    max_rows: int = MAX_ROWS
    max_gap_samples: float | None = MAX_GAP_SAMPLES
    value_limits: Mapping[str, float] | None = field(default_factory=lambda: dict(VALUE_LIMITS))
    timestamp_unit: str | None = None

    def __post_init__(self) -> None:
        if not isinstance(self.max_rows, int) or isinstance(self.max_rows, bool) or self.max_rows < 1:
            raise DataError(f"max_rows must be a positive integer; got {self.max_rows!r}")
        if self.max_gap_samples is not None and not (float(self.max_gap_samples) >= 1.0):
            raise DataError(f"max_gap_samples must be >= 1 sample period or None; got {self.max_gap_samples!r}")
        if self.value_limits is not None:
            missing = {"position", "velocity", "force"} - set(self.value_limits)
            if missing or not all(float(v) > 0 for v in self.value_limits.values()):
                raise DataError(f"value_limits needs positive limits for position, velocity and force; "
                                f"got {dict(self.value_limits)!r}")
        if self.timestamp_unit is not None and self.timestamp_unit not in TIME_UNITS:
            raise DataError(f"timestamp_unit must be one of {', '.join(TIME_UNITS)} or None (infer); "
                            f"got {self.timestamp_unit!r}")


def _first(mask: np.ndarray) -> tuple[int, int]:
    """(row, column) of the first True of a 2-D mask (without listing every True)."""
    row = int(np.argmax(mask.any(axis=1)))
    return row, int(np.argmax(mask[row]))


def at_row(row: int, first_data_line: int | None) -> str:
    """``"row 3 (line 5)"``, or ``"row 3"`` for files without lines (Parquet, npy)."""
    if first_data_line is None:
        return f"row {row}"
    return f"row {row} (line {row + first_data_line})"


def quoted(names: Sequence[str]) -> list[str]:
    """Column labels for messages: ``'human_force_x'``."""
    return [repr(str(n)) for n in names]


def numeric_matrix(frame: pd.DataFrame, where: str | os.PathLike, first_data_line: int | None,
                   labels: Sequence[str] | None = None, row0: int = 0) -> np.ndarray:
    """The frame as a float64 (n, k) array, or a :class:`DataError` at the first non-numeric cell.

    Cells that pandas already parsed as numbers pass through; a column that came back as
    text is coerced and its first cell that is neither a number nor empty is reported.
    ``labels`` name the columns in messages (default: the quoted column names); ``row0`` is
    the data row of the frame's first row (a chunk of a longer file). Date and time columns
    (datetime64, timedelta64) are refused: their numbers would be nanoseconds, not seconds.
    """
    labels = quoted(frame.columns) if labels is None else labels
    out = np.empty((len(frame), frame.shape[1]), dtype=np.float64)
    for j in range(frame.shape[1]):
        col = frame.iloc[:, j]
        if pd.api.types.is_bool_dtype(col.dtype) and len(col):
            raise DataError(f"{where}: column {labels[j]}, {at_row(row0, first_data_line)}: found "
                            f"{col.iloc[0]!r}; expected a number, not a true/false column")
        if (pd.api.types.is_datetime64_any_dtype(col.dtype) or pd.api.types.is_timedelta64_dtype(col.dtype)
                or isinstance(col.dtype, pd.PeriodDtype)):
            raise DataError(f"{where}: column {labels[j]} holds dates or durations ({col.dtype}); expected "
                            f"plain numbers (time in seconds from the start: convert it, e.g. "
                            f"(t - t[0]).dt.total_seconds())")
        if not pd.api.types.is_numeric_dtype(col.dtype):
            coerced = pd.to_numeric(col, errors="coerce")
            bad = coerced.isna().to_numpy() & col.notna().to_numpy()
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise DataError(
                    f"{where}: column {labels[j]}, {at_row(row0 + row, first_data_line)}: found "
                    f"{col.iloc[row]!r}; expected a number (fix or remove the cell)"
                )
            col = coerced
        out[:, j] = col.to_numpy(dtype=np.float64, na_value=np.nan)
    return out


def check_finite(values: np.ndarray, labels: Sequence[str], where: str | os.PathLike,
                 first_data_line: int | None, nan_text: str = "an empty cell or NaN", row0: int = 0) -> None:
    """Raise at the first NaN, empty or infinite cell of a (n, k) array; ``labels`` name its columns.

    ``nan_text`` describes a NaN in the message (in a table it may have been an empty cell).
    """
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = _first(bad)
        value = values[row, col]
        found = nan_text if np.isnan(value) else repr(float(value))
        raise DataError(
            f"{where}: column {labels[col]}, {at_row(row0 + row, first_data_line)}: found {found}; "
            "expected a finite number (drop or interpolate the sample)"
        )


def check_increasing(time: np.ndarray, label: str, where: str | os.PathLike,
                     first_data_line: int | None, unit: str = "s") -> None:
    """Raise at the first timestamp that does not exceed the one before it."""
    if time.shape[0] < 2:
        return

    def fmt(v: float) -> str:
        v = float(v)
        return str(int(v)) if unit == "µs" and v.is_integer() else repr(v)

    step = np.diff(time)
    bad = step <= 0
    if bad.any():
        row = int(np.flatnonzero(bad)[0]) + 1
        kind = "a duplicate of" if step[row - 1] == 0 else "earlier than"
        raise DataError(
            f"{where}: column {label}, {at_row(row, first_data_line)}: timestamp "
            f"{fmt(time[row])} {unit} is {kind} the previous one ({fmt(time[row - 1])} {unit}); "
            "expected strictly increasing timestamps (remove duplicate or out-of-order rows)"
        )


def check_plausible(values: np.ndarray, labels: Sequence[str], where: str | os.PathLike,
                    first_data_line: int | None, limits: Mapping[str, float] | None = None) -> None:
    """Raise at the first sample of a (n, 9) side whose magnitude exceeds its group's limit.

    ``limits``: group → largest |value| (default :data:`VALUE_LIMITS`); columns 0–2 are
    position (m), 3–5 velocity (m/s), 6–8 force (N).
    """
    limits = VALUE_LIMITS if limits is None else limits
    units = {"position": "m", "velocity": "m/s", "force": "N"}
    for g, (group, limit) in enumerate((k, limits[k]) for k in ("position", "velocity", "force")):
        block = np.abs(values[:, 3 * g:3 * g + 3])
        bad = block > limit
        if bad.any():
            row, col = _first(bad)
            raise DataError(
                f"{where}: column {labels[3 * g + col]}, {at_row(row, first_data_line)}: found "
                f"{float(values[row, 3 * g + col])!r}, beyond ±{limit:g} {units[group]} (no {group} of a haptic "
                f"device or robot is that large: check the file's units); pass value_limits to change the limit")


def check_gaps(time: np.ndarray, period: float, max_gap_samples: float | None, label: str,
               where: str | os.PathLike, first_data_line: int | None, unit: str = "s") -> None:
    """Raise at the first step longer than ``max_gap_samples`` sample periods (None: no check)."""
    if max_gap_samples is None or time.shape[0] < 2:
        return
    step = np.diff(time)
    bad = step > max_gap_samples * period
    if bad.any():
        row = int(np.flatnonzero(bad)[0]) + 1
        raise DataError(
            f"{where}: column {label}, {at_row(row, first_data_line)}: a gap of {float(step[row - 1]):.6g} {unit} "
            f"({float(step[row - 1]) / period:.1f} sample periods of {period:.6g} {unit}) after the sample at "
            f"{float(time[row - 1]):.6g} {unit}; expected steps of at most {max_gap_samples:g} periods. Cut the "
            f"recording at the gap (lefo.io.split_at_gaps after reading with max_gap_samples=None), or raise "
            f"max_gap_samples")


def infer_time_unit(stamps: np.ndarray, where: str | os.PathLike) -> tuple[str, float]:
    """``(unit, median step)`` of timestamps from their spacing: the unit whose median step is 20 µs–20 ms.

    Haptic recordings sample at 50 Hz–20 kHz, so the median step names the unit: s
    (2e-5 … 0.02), ms (0.02 … 20), µs (20 … 2e4), ns (2e4 … 2e7).
    """
    if stamps.shape[0] < 2:
        return "us", float("nan")
    dt = float(np.median(np.diff(stamps)))
    for unit, scale in TIME_UNITS.items():
        if 20.0 <= dt * scale < 20_000.0:
            return unit, dt
    raise DataError(f"{where}: the median timestamp step is {dt:.6g}; in s, ms, µs or ns that is no sampling "
                    f"rate between 50 Hz and 50 kHz. Expected one timestamp per sample (give timestamp_unit "
                    f"to read it anyway)")
