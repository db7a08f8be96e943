"""Bounded CSV reading shared by the readers: chunks, a row limit, and located decode errors.

:func:`read_numeric_csv` reads a CSV ``CHUNK_ROWS`` rows at a time and turns each chunk into
floats at once (checked by the caller's ``check`` as it comes), so a damaged or sparse file
fails at its first bad chunk with the memory of one chunk, and a file of more than
``max_rows`` data rows is refused before its rows are held. Bytes that are not UTF-8 are a
:class:`~lefo.errors.DataError` naming the file, the byte offset and the line.
"""

from __future__ import annotations

import codecs
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import DataError

__all__ = ["CHUNK_ROWS", "read_numeric_csv", "decode_error", "read_first_line"]

#: Rows parsed at a time.
CHUNK_ROWS = 100_000


def decode_error(path: Path, exc: UnicodeDecodeError | None = None) -> DataError:
    """A DataError at the first byte of ``path`` that is not UTF-8 (found by decoding it in blocks)."""
    decoder = codecs.getincrementaldecoder("utf-8")()
    offset, lines = 0, 1
    with open(path, "rb") as fh:
        while True:
            block = fh.read(1 << 20)
            try:
                decoder.decode(block, final=not block)
            except UnicodeDecodeError as err:
                pos = max(0, err.start)
                lines += block[:pos].count(b"\n")
                bad = block[pos:pos + 1] or b"?"
                return DataError(f"{path}: byte {offset + pos} (line {lines}) is 0x{bad[0]:02x}, not UTF-8 text; "
                                 f"save the file as UTF-8 (e.g. `iconv -f latin1 -t utf-8`)")
            if not block:
                break
            lines += block.count(b"\n")
            offset += len(block)
    detail = f" ({exc})" if exc is not None else ""
    return DataError(f"{path}: not UTF-8 text{detail}; save the file as UTF-8")


def read_first_line(path: Path) -> str:
    """The file's first line as text (a located DataError on non-UTF-8 bytes)."""
    with open(path, "rb") as fh:
        raw = fh.readline(1 << 20)
    try:
        return raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        raise decode_error(path, exc) from None


def read_numeric_csv(path: Path, *, skiprows: int, header: int | None, max_rows: int,
                     convert: Callable[[pd.DataFrame, int], np.ndarray], what: str = "data rows",
                     empty: str = "no header row; expected a header line and data rows") -> tuple[list[str], np.ndarray]:
    """``(column names, float64 values)`` of a CSV, ``convert(chunk, row0)`` turning each chunk into floats.

    ``convert`` gets each chunk and the 0-based data row of its first row, validates it (its
    errors name rows as ``row0 + i``) and returns the (rows, k) values. More than
    ``max_rows`` rows is a DataError before they are all read; ``empty`` is the message for a
    file with nothing to parse.
    """
    if not isinstance(max_rows, int) or max_rows < 1:
        raise DataError(f"max_rows must be a positive integer; got {max_rows!r}")
    parts: list[np.ndarray] = []
    names: list[str] = []
    rows = 0
    try:
        reader = pd.read_csv(path, skiprows=skiprows, header=header, encoding="utf-8-sig",
                             skip_blank_lines=False, chunksize=CHUNK_ROWS)
        with reader:
            for chunk in reader:
                if not names:
                    names = [str(c).strip() for c in chunk.columns]
                if rows + len(chunk) > max_rows:
                    raise DataError(f"{path}: has more than {max_rows} {what} (the limit, max_rows); split the "
                                    f"recording, or raise max_rows if the memory is there "
                                    f"(~{19 * 8 * max_rows / 1e9:.1f} GB per limit as float64)")
                parts.append(convert(chunk, rows))
                rows += len(chunk)
    except UnicodeDecodeError as exc:
        raise decode_error(path, exc) from None
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: {empty}") from None
    except pd.errors.ParserError as exc:
        raise DataError(f"{path}: not a readable CSV ({str(exc).strip()})") from None
    if not parts:
        return names, np.empty((0, len(names)))
    return names, parts[0] if len(parts) == 1 else np.concatenate(parts)
