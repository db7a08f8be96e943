"""Reading and writing traces: our layout (CSV, Parquet, npy) and the recorded archive's.

:func:`read_trace` decides by what the path is:

=========================================  ==============================================
path                                       read as
=========================================  ==============================================
``*Client.csv`` or ``*Server.csv``         an archive recording with its partner file
``*.csv``                                  our layout (:mod:`lefo.io.tabular`)
``*.parquet`` / ``*.pq``                   our layout in Parquet
``*.npy``, a folder of npy, an npy stem    one (T, 9) array per side (:mod:`lefo.io.arrays`)
a folder holding one Client/Server pair    that archive recording
=========================================  ==============================================

:func:`write_trace` writes by suffix: ``.csv``, ``.parquet`` (or ``.pq``), or no suffix for an
npy folder. Every write is atomic (temporary file in the same folder, then ``os.replace``).
Whole archive trees: :func:`read_archive`, :func:`list_archive`, :func:`iter_archive`.
Any other layout (columns, units, signs, rate, absent axes, many trials): a mapping file,
:func:`read_mapped` (:mod:`lefo.io.mapping`, :mod:`lefo.io.mapped`).
Other modules write their own outputs atomically with :func:`atomic_file` / :func:`atomic_files`.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

from ..errors import ConfigError, DataError
from ..trace import Trace
from .._files import atomic_file, atomic_files
from ._checks import MAX_GAP_SAMPLES, MAX_ROWS, VALUE_LIMITS, ReadOptions
from .archive import CLIENT_SUFFIX, SERVER_SUFFIX, read_archive_pair, write_archive_recording
from .archive_tree import (ARCHIVE_TASKS, ArchiveRecording, archive_task_name, dataset_name,
                           iter_archive, list_archive, read_archive)
from .arrays import read_npy_trace, write_npy_trace
from .mapped import read_mapped
from .mapping import read_mapping
from .gaps import split_at_gaps
from .tabular import read_csv_trace, read_parquet_trace, write_csv_trace, write_parquet_trace

__all__ = [
    "ARCHIVE_FIXTURE", "read_trace", "write_trace", "read_archive", "iter_archive", "list_archive",
    "read_archive_pair", "write_archive_recording", "ArchiveRecording", "ARCHIVE_TASKS",
    "dataset_name", "archive_task_name", "SUPPORTED", "atomic_file", "atomic_files",
    "TUE_1DOF", "read_mapped", "read_mapping",
    "ReadOptions", "MAX_ROWS", "MAX_GAP_SAMPLES", "VALUE_LIMITS", "split_at_gaps",
]

#: What :func:`read_trace` and :func:`write_trace` accept, for messages and ``--help``.
SUPPORTED = (".csv, .parquet (.pq), .npy (a folder with human.npy and robot.npy, or "
             "STEM_human.npy / STEM_robot.npy), an archive *Client.csv / *Server.csv pair")

_PARQUET = (".parquet", ".pq")

#: The small archive-layout fixture shipped with lefo (``Dataset/NoViscocity/…``); see its README.
ARCHIVE_FIXTURE = Path(__file__).resolve().parent.parent / "data" / "archive_fixture"
#: Real 2 kHz 1-DOF recordings shipped with lefo (MIT, see its README and LICENSE), with ``mapping.toml``.
TUE_1DOF = Path(__file__).resolve().parent.parent / "data" / "tue_1dof"


def _is_archive_name(path: Path) -> bool:
    return path.name.endswith(CLIENT_SUFFIX) or path.name.endswith(SERVER_SUFFIX)


def read_trace(path: str | os.PathLike, *, sample_rate_hz: float = 1000.0,
               client_side: str = "human", options: ReadOptions | None = None) -> Trace:
    """Read a trace from any supported file or folder (see the module docstring).

    Args:
        path: the file or folder.
        sample_rate_hz: the archive's resampling grid (Hz); the npy time axis when there is
            no ``time.npy``; the nominal rate of a plain CSV without lefo metadata.
        client_side: for archive recordings, the side of the Client file (``"human"``
            by default; ``"robot"`` swaps Client and Server).
        options: what is checked (row limit, gaps, plausible values, the archive's
            timestamp unit); :class:`ReadOptions` defaults when None.
    """
    if not (isinstance(sample_rate_hz, (int, float)) and math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise ConfigError(f"sample_rate_hz must be a positive number of Hz; got {sample_rate_hz!r}")
    if client_side not in ("human", "robot"):
        raise ConfigError(f"client_side must be 'human' or 'robot'; got {client_side!r}")
    path = Path(path)
    if path.is_dir():
        clients = sorted(path.glob(f"*{CLIENT_SUFFIX}"))
        npy = any((path / f"{side}.npy").is_file() or any(path.glob(f"*_{side}.npy"))
                  for side in ("human", "robot"))
        if npy:
            return read_npy_trace(path, sample_rate_hz=sample_rate_hz, options=options)
        if len(clients) == 1:
            return read_archive_pair(clients[0], client_side=client_side, sample_rate_hz=sample_rate_hz,
                                     options=options)
        if clients:
            raise DataError(f"{path}: holds {len(clients)} archive recordings; name one "
                            "*Client.csv, or read the whole tree with lefo.io.read_archive")
        if any(path.rglob(f"*{CLIENT_SUFFIX}")):
            raise DataError(f"{path}: is an archive tree; read it with lefo.io.read_archive, "
                            "or name one *Client.csv")
        raise DataError(f"{path}: a folder without a trace; expected {SUPPORTED}")
    suffix = path.suffix.lower()
    if _is_archive_name(path):
        return read_archive_pair(path, client_side=client_side, sample_rate_hz=sample_rate_hz, options=options)
    if suffix == ".csv":
        return read_csv_trace(path, sample_rate_hz=sample_rate_hz, options=options)
    if suffix in _PARQUET:
        return read_parquet_trace(path, sample_rate_hz=sample_rate_hz, options=options)
    if suffix == ".npy" or suffix == "":
        return read_npy_trace(path, sample_rate_hz=sample_rate_hz, options=options)
    if not path.exists():
        raise DataError(f"{path}: no such file (check the path)")
    raise DataError(f"{path}: unknown suffix {path.suffix!r}; expected {SUPPORTED}")


def write_trace(trace: Trace, path: str | os.PathLike) -> Path:
    """Write ``trace`` by the suffix of ``path`` (``.csv``, ``.parquet``/``.pq``, none = npy folder).

    Returns the path written. The write is atomic: an interrupted write leaves the target
    as it was and no temporary file behind.
    """
    if not isinstance(trace, Trace):
        raise DataError(f"write_trace needs a lefo.trace.Trace; got {type(trace).__name__}")
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix == ".csv":
        if _is_archive_name(path):
            raise DataError(f"{path}: *Client.csv / *Server.csv names are the archive layout; "
                            "write it with lefo.io.write_archive_recording, or choose another name")
        return write_csv_trace(trace, path)
    if suffix in _PARQUET:
        return write_parquet_trace(trace, path)
    if suffix == "":
        return write_npy_trace(trace, path)
    raise DataError(f"{path}: unknown suffix {path.suffix!r}; expected .csv, .parquet, .pq, or a "
                    "folder path without a suffix (npy)")
