"""Traces as ``.npy`` arrays: one (T, 9) float array per side, as the authors' other code stores them.

Layouts read (columns: position x y z, velocity x y z, force x y z):

- a **folder** holding ``human.npy`` and ``robot.npy``, optionally ``time.npy`` (T,) in s and
  ``lefo.json`` (metadata); this is what :func:`write_npy_trace` writes;
- a **pair** ``STEM_human.npy`` / ``STEM_robot.npy`` (optionally ``STEM_time.npy`` and
  ``STEM_lefo.json``), named by either file, by the path ``STEM`` itself, or by a folder
  that holds exactly one such pair.

Without a time array the time axis is ``arange(T) / sample_rate_hz`` (1 kHz by default).
Arrays are always loaded with ``allow_pickle=False``.
"""

from __future__ import annotations

import logging
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import DataError
from ..features import FEATURES, N_FEATURES, SIDES, TIME_COLUMN
from ..trace import Trace
from .._files import atomic_files
from ._checks import (MAX_ROWS, ReadOptions, check_finite, check_gaps, check_increasing, check_plausible,
                      quoted)
from ._meta import metadata_json, parse_metadata

__all__ = ["NpyFiles", "find_npy_files", "read_npy_trace", "write_npy_trace", "META_NAME"]

log = logging.getLogger(__name__)

#: Metadata file of the folder layout.
META_NAME = "lefo.json"


@dataclass(frozen=True)
class NpyFiles:
    """The files of one npy trace; ``time`` and ``meta`` are ``None`` when absent."""

    human: Path
    robot: Path
    time: Path | None
    meta: Path | None
    name: str


def _optional(path: Path) -> Path | None:
    return path if path.is_file() else None


def _pair(folder: Path, stem: str) -> NpyFiles:
    human, robot = folder / f"{stem}_human.npy", folder / f"{stem}_robot.npy"
    for have, need in ((human, robot), (robot, human)):
        if have.is_file() and not need.is_file():
            raise DataError(f"{have}: its partner {need.name} is missing in {folder}; "
                            "an npy trace needs both sides (STEM_human.npy and STEM_robot.npy)")
    return NpyFiles(human, robot, _optional(folder / f"{stem}_time.npy"),
                    _optional(folder / f"{stem}_lefo.json"), stem)


def find_npy_files(path: str | os.PathLike) -> NpyFiles:
    """Resolve a folder, a side file or a stem to the files of one npy trace."""
    path = Path(path)
    if path.is_dir():
        human, robot = path / "human.npy", path / "robot.npy"
        if human.is_file() or robot.is_file():
            for have, need in ((human, robot), (robot, human)):
                if not need.is_file():
                    raise DataError(f"{path}: has {have.name} but not {need.name}; "
                                    "an npy trace folder needs human.npy and robot.npy")
            return NpyFiles(human, robot, _optional(path / "time.npy"),
                            _optional(path / META_NAME), path.name)
        stems = sorted({p.name[: -len(f"_{side}.npy")] for side in SIDES
                        for p in path.glob(f"*_{side}.npy")})
        if len(stems) == 1:
            return _pair(path, stems[0])
        if not stems:
            raise DataError(f"{path}: no npy trace here; expected human.npy and robot.npy, "
                            "or one pair STEM_human.npy / STEM_robot.npy")
        raise DataError(f"{path}: holds {len(stems)} npy pairs ({', '.join(stems[:5])}); "
                        "name one of them, e.g. its STEM_human.npy")
    name = path.name
    for side in SIDES:
        if name == f"{side}.npy":
            if not path.is_file():
                raise DataError(f"{path}: no such file (check the path)")
            return find_npy_files(path.parent)
        if name.endswith(f"_{side}.npy"):
            if not path.is_file():
                raise DataError(f"{path}: no such file (check the path)")
            return _pair(path.parent, name[: -len(f"_{side}.npy")])
    if (path.parent / f"{name}_human.npy").is_file() or (path.parent / f"{name}_robot.npy").is_file():
        return _pair(path.parent, name)
    if path.suffix == ".npy" and path.is_file():
        raise DataError(f"{path}: a single .npy cannot hold a trace; name it STEM_human.npy beside "
                        "STEM_robot.npy, or put human.npy and robot.npy in a folder")
    raise DataError(f"{path}: no such file or folder (expected a folder with human.npy and "
                    "robot.npy, or STEM_human.npy / STEM_robot.npy)")


def _check_header(path: Path, max_rows: int) -> None:
    """The header's dtype and shape against the file's size and ``max_rows``, before anything is allocated."""
    readers = {(1, 0): np.lib.format.read_array_header_1_0, (2, 0): np.lib.format.read_array_header_2_0}
    try:
        with open(path, "rb") as fh:
            version = np.lib.format.read_magic(fh)
            if version not in readers:
                raise ValueError(f".npy format version {version}; lefo reads 1.0 and 2.0 (numpy.save writes 1.0)")
            shape, _, dtype = readers[version](fh)
            offset = fh.tell()
    except (ValueError, OSError, EOFError) as exc:
        raise DataError(f"{path}: not a readable .npy file ({exc})") from None
    if dtype.hasobject:
        raise DataError(f"{path}: has dtype {dtype}: not a plain numeric .npy array (lefo never unpickles); "
                        "save it with numpy.save from a float array")
    if dtype.kind not in "fiu":
        raise DataError(f"{path}: has dtype {dtype}; expected a float (or integer) array")
    count = 1
    for dim in shape:
        count *= int(dim)
    size = path.stat().st_size
    if offset + count * dtype.itemsize != size:
        raise DataError(f"{path}: its header declares shape {shape} of {dtype} ({count * dtype.itemsize} bytes of "
                        f"data) but the file holds {size - offset}; the file is truncated or damaged")
    if shape and int(shape[0]) > max_rows:
        raise DataError(f"{path}: has {shape[0]} rows, more than max_rows={max_rows}; split the recording, or "
                        f"raise max_rows if the memory is there")


def _load(path: Path, max_rows: int = MAX_ROWS) -> np.ndarray:
    if path.stat().st_size == 0:
        raise DataError(f"{path}: the file is empty; expected a .npy array")
    with open(path, "rb") as fh:
        magic = fh.read(6)
    if magic == b"\x93NUMPY":  # (an .npz starts with PK and is refused below)
        _check_header(path, max_rows)
    try:
        arr = np.load(path, allow_pickle=False)
    except ValueError as exc:
        raise DataError(f"{path}: not a plain numeric .npy array ({exc}); "
                        "save it with numpy.save from a float array") from None
    except (OSError, EOFError) as exc:
        raise DataError(f"{path}: not a readable .npy file ({exc})") from None
    if not isinstance(arr, np.ndarray):
        raise DataError(f"{path}: is an .npz archive; expected one .npy array per file")
    if arr.dtype.kind not in "fiu":
        raise DataError(f"{path}: has dtype {arr.dtype}; expected a float (or integer) array")
    return arr


def read_npy_trace(path: str | os.PathLike, *, sample_rate_hz: float = 1000.0,
                   options: ReadOptions | None = None) -> Trace:
    """Read an npy trace (see the module docstring for the layouts).

    Each header's shape is checked against its file's size and ``options.max_rows`` before
    the array is read; values against ``options.value_limits``, times for gaps.
    """
    options = options or ReadOptions()
    files = find_npy_files(path)
    sides = {}
    for side, file in zip(SIDES, (files.human, files.robot)):
        arr = _load(file, options.max_rows)
        if arr.ndim != 2 or arr.shape[1] != N_FEATURES:
            raise DataError(f"{file}: has shape {arr.shape}; expected (T, {N_FEATURES}) with "
                            f"columns {', '.join(FEATURES)}")
        if arr.shape[0] == 0:
            raise DataError(f"{file}: has no rows; expected at least one sample")
        arr = arr.astype(np.float64, copy=False)
        check_finite(arr, quoted(FEATURES), file, None, nan_text="NaN")
        if options.value_limits is not None:
            check_plausible(arr, quoted(FEATURES), file, None, options.value_limits)
        sides[side] = arr
    n_h, n_r = sides["human"].shape[0], sides["robot"].shape[0]
    if n_h != n_r:
        raise DataError(f"{files.human} has {n_h} rows but {files.robot} has {n_r}; "
                        "the two sides must have the same length (trim the longer one)")
    meta = {"name": files.name, "sample_rate_hz": float(sample_rate_hz), "seed": None, "params": {}}
    if files.meta is not None:
        meta = parse_metadata(files.meta.read_text(encoding="utf-8"), files.meta)
    if files.time is not None:
        time = _load(files.time, options.max_rows)
        if time.shape != (n_h,):
            raise DataError(f"{files.time}: has shape {time.shape}; expected ({n_h},), "
                            "one time (s) per row of the sides")
        time = time.astype(np.float64, copy=False)
        check_finite(time[:, None], [repr(TIME_COLUMN)], files.time, None, nan_text="NaN")
        check_increasing(time, repr(TIME_COLUMN), files.time, None)
        if n_h > 1:
            check_gaps(time, float(np.median(np.diff(time))), options.max_gap_samples, repr(TIME_COLUMN),
                       files.time, None)
    else:
        time = np.arange(n_h, dtype=np.float64) / meta["sample_rate_hz"]
    return Trace(time=time, human=sides["human"], robot=sides["robot"], **meta)


def _save(path: Path, array: np.ndarray) -> None:
    with open(path, "wb") as fh:
        np.save(fh, np.ascontiguousarray(array, dtype=np.float64), allow_pickle=False)


def write_npy_trace(trace: Trace, folder: str | os.PathLike) -> Path:
    """Write ``human.npy``, ``robot.npy``, ``time.npy`` and ``lefo.json`` into ``folder``.

    The folder is created if its parent exists. All four files are written to temporary
    files first and renamed into place only when every one is complete.
    """
    folder = Path(folder)
    if folder.exists() and not folder.is_dir():
        raise DataError(f"{folder}: is a file; npy traces are written to a folder "
                        "(choose a path without a suffix)")
    if not folder.parent.is_dir():
        raise DataError(f"cannot write {folder}: folder {folder.parent} does not exist")
    folder.mkdir(exist_ok=True)
    meta = metadata_json(trace)
    with atomic_files(folder, ["human.npy", "robot.npy", "time.npy", META_NAME]) as tmp:
        _save(tmp["human.npy"], trace.human)
        _save(tmp["robot.npy"], trace.robot)
        _save(tmp["time.npy"], trace.time)
        tmp[META_NAME].write_text(meta + "\n", encoding="utf-8")
    log.debug("wrote %s (%d rows)", folder, len(trace))
    return folder
