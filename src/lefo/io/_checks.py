"""Checks shared by the readers: every failure names the file, the column and the row.

Rows are reported twice: as the 0-based data row (what ``Trace`` and numpy index) and as
the 1-based line of the file (what an editor shows), ``line = row + first_data_line``.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

import numpy as np
import pandas as pd

from ..errors import DataError

__all__ = ["quoted", "numeric_matrix", "check_finite", "check_increasing", "at_row"]


def at_row(row: int, first_data_line: int | None) -> str:
    """``"row 3 (line 5)"``, or ``"row 3"`` for files without lines (Parquet, npy)."""
    if first_data_line is None:
        return f"row {row}"
    return f"row {row} (line {row + first_data_line})"


def quoted(names: Sequence[str]) -> list[str]:
    """Column labels for messages: ``'human_force_x'``."""
    return [repr(str(n)) for n in names]


def numeric_matrix(frame: pd.DataFrame, where: str | os.PathLike, first_data_line: int | None,
                   labels: Sequence[str] | None = None) -> np.ndarray:
    """The frame as a float64 (n, k) array, or a :class:`DataError` at the first non-numeric cell.

    Cells that pandas already parsed as numbers pass through; a column that came back as
    text is coerced and its first cell that is neither a number nor empty is reported.
    ``labels`` name the columns in messages (default: the quoted column names).
    """
    labels = quoted(frame.columns) if labels is None else labels
    out = np.empty((len(frame), frame.shape[1]), dtype=np.float64)
    for j in range(frame.shape[1]):
        col = frame.iloc[:, j]
        if pd.api.types.is_bool_dtype(col.dtype) and len(col):
            raise DataError(f"{where}: column {labels[j]}, {at_row(0, first_data_line)}: found "
                            f"{col.iloc[0]!r}; expected a number, not a true/false column")
        if not pd.api.types.is_numeric_dtype(col.dtype):
            coerced = pd.to_numeric(col, errors="coerce")
            bad = coerced.isna().to_numpy() & col.notna().to_numpy()
            if bad.any():
                row = int(np.flatnonzero(bad)[0])
                raise DataError(
                    f"{where}: column {labels[j]}, {at_row(row, first_data_line)}: found "
                    f"{col.iloc[row]!r}; expected a number (fix or remove the cell)"
                )
            col = coerced
        out[:, j] = col.to_numpy(dtype=np.float64, na_value=np.nan)
    return out


def check_finite(values: np.ndarray, labels: Sequence[str], where: str | os.PathLike,
                 first_data_line: int | None, nan_text: str = "an empty cell or NaN") -> None:
    """Raise at the first NaN, empty or infinite cell of a (n, k) array; ``labels`` name its columns.

    ``nan_text`` describes a NaN in the message (in a table it may have been an empty cell).
    """
    bad = ~np.isfinite(values)
    if bad.any():
        row, col = (int(i) for i in np.argwhere(bad)[0])
        value = values[row, col]
        found = nan_text if np.isnan(value) else repr(float(value))
        raise DataError(
            f"{where}: column {labels[col]}, {at_row(row, first_data_line)}: found {found}; "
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
