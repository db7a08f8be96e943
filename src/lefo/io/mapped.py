"""Reading a user's recordings through a mapping file (:mod:`lefo.io.mapping`).

:func:`read_mapped_file` reads one table (CSV, TSV; ``.gz``/``.bz2``/``.xz`` read as they are,
``.zst`` where the ``zstandard`` package is installed), takes the mapped columns in their
units, scale and sign, fills the absent features with 0, resamples onto the working grid
(:mod:`lefo.io.resample`) and returns a :class:`~lefo.trace.Trace` whose ``params`` hold the
present features, the original rate and the trial's condition. :func:`read_mapped` reads a
file, or a folder of trials joined into one dataset (:func:`lefo.trials.join_trials`).
"""

from __future__ import annotations

import difflib
import importlib.util
import logging
import os
from pathlib import Path

import numpy as np
import pandas as pd

from ..errors import ConfigError, DataError
from ..features import FEATURES, N_FEATURES, SIDES
from ..trace import Trace
from ._checks import check_finite, check_increasing, numeric_matrix
from .mapping import Mapping, read_mapping
from .resample import resample

__all__ = ["COMPRESSED", "trial_name", "list_trials", "read_mapped_file", "read_trials", "read_mapped"]

log = logging.getLogger(__name__)

#: Compressed suffixes read as they are (pandas' own decompression).
COMPRESSED: tuple[str, ...] = (".gz", ".bz2", ".xz", ".zst")
_TABLES = (".csv", ".tsv", ".txt")


def trial_name(path: str | os.PathLike) -> str:
    """A trial's name: the file name without its compression and table suffixes."""
    name = Path(path).name
    for suffixes in (COMPRESSED, _TABLES):
        for s in suffixes:
            if name.lower().endswith(s):
                name = name[: -len(s)]
                break
    return name


def _check_file(path: Path) -> None:
    if not path.is_file():
        raise DataError(f"{path}: no such file (check the path)")
    if path.stat().st_size == 0:
        raise DataError(f"{path}: the file is empty; expected a header row and data rows")
    if path.name.lower().endswith(".zst") and importlib.util.find_spec("zstandard") is None:
        raise DataError(f"{path}: .zst files need the zstandard package, which is not installed; "
                        "install it (pip install zstandard) or decompress the file (zstd -d)")


def _header(path: Path, sep: str | None) -> list[str]:
    try:
        return [str(c).strip() for c in pd.read_csv(path, nrows=0, sep=sep, engine="python" if sep is None else "c",
                                                    encoding="utf-8-sig").columns]
    except pd.errors.EmptyDataError:
        raise DataError(f"{path}: the file is empty; expected a header row and data rows") from None
    except (pd.errors.ParserError, UnicodeDecodeError, OSError, EOFError) as exc:
        raise DataError(f"{path}: not a readable table ({str(exc).strip()})") from None


def _missing_column(path: Path, mapping: Mapping, key: str, column: str, header: list[str]) -> DataError:
    near = difflib.get_close_matches(column, header, n=1)
    hint = f"did you mean {near[0]!r}? " if near else ""
    return DataError(f"{mapping.source}: {key} = {column!r} is not a column of {path}; its columns are "
                     f"{', '.join(repr(h) for h in header)}; {hint}fix the column name in the mapping")


def read_mapped_file(path: str | os.PathLike, mapping: Mapping, *, rate_hz: float | None = None) -> Trace:
    """Read one recording through ``mapping``, resampled onto ``rate_hz`` (default: the mapping's)."""
    path = Path(path)
    _check_file(path)
    sep = "\t" if ".tsv" in path.name.lower() else ","
    header = _header(path, sep)
    keys = {mapping.time_column: "time.column"}
    for side in SIDES:
        for f in mapping.sides[side].features:
            keys.setdefault(f.column, f"{side}.{f.feature}.column")
    for column, key in keys.items():
        if column not in header:
            raise _missing_column(path, mapping, key, column, header)
    cols = list(keys)
    try:
        frame = pd.read_csv(path, sep=sep, usecols=cols, encoding="utf-8-sig", skip_blank_lines=False)
    except (pd.errors.ParserError, UnicodeDecodeError, OSError, EOFError) as exc:
        raise DataError(f"{path}: not a readable table ({str(exc).strip()})") from None
    frame.columns = [str(c).strip() for c in frame.columns]
    frame = frame[cols]
    if len(frame) < 2:
        raise DataError(f"{path}: has {len(frame)} data row(s); a recording needs at least 2 samples")
    labels = [repr(c) for c in cols]
    values = numeric_matrix(frame, path, 2, labels)
    check_finite(values, labels, path, 2)
    time_s = values[:, 0] * mapping.time_factor_s
    check_increasing(time_s, labels[0], path, 2)
    index = {c: j for j, c in enumerate(cols)}
    data = np.zeros((len(frame), 2 * N_FEATURES), dtype=np.float64)  # (n, 18): human then robot
    for s, side in enumerate(SIDES):
        for f in mapping.sides[side].features:
            data[:, s * N_FEATURES + FEATURES.index(f.feature)] = f.factor * values[:, index[f.column]]
    rules = [mapping.rules[name.split("_")[0]] for name in FEATURES] * 2
    rate = float(rate_hz if rate_hz is not None else mapping.rate_hz)
    res = resample(time_s, data, rules, rate)
    if res.irregular:
        log.info("%s: irregular clock (median rate %.6g Hz, largest step %.4g ms)", path, res.source_rate_hz,
                 1e3 * res.max_step_s)
    name = trial_name(path)
    params = {
        "source": "mapped", "file": path.name, "mapping": Path(mapping.source).name, "trial": name,
        "condition": mapping.condition_of(path.name), "human_force": mapping.human_force,
        "present": {side: list(mapping.sides[side].present) for side in SIDES},
        "resampling": {"source_rate_hz": round(res.source_rate_hz, 6), "rate_hz": rate, "source_rows": res.source_rows,
                       "irregular": res.irregular, "unchanged": res.unchanged, "start_s": float(time_s[0]),
                       "rules": dict(mapping.rules)},
        "columns": {side: {f.feature: {"column": f.column, "unit": f.unit, "factor": f.factor}
                           for f in mapping.sides[side].features} for side in SIDES},
    }
    return Trace(time=res.time, human=res.values[:, :N_FEATURES], robot=res.values[:, N_FEATURES:], name=name,
                 sample_rate_hz=rate, seed=None, params=params)


def list_trials(folder: str | os.PathLike, mapping: Mapping) -> list[Path]:
    """The trial files of ``folder`` (``trials.pattern``), sorted by name."""
    folder = Path(folder)
    if not folder.is_dir():
        raise DataError(f"{folder}: no such folder (give a folder of recordings)")
    files = sorted(p for p in folder.glob(mapping.pattern) if p.is_file())
    if not files:
        held = sorted(p.name for p in folder.iterdir())[:8]
        raise DataError(f"{folder}: no file matches trials.pattern = {mapping.pattern!r} of {mapping.source}; "
                        f"the folder holds {', '.join(held) or 'nothing'}; fix the pattern")
    return files


def read_trials(folder: str | os.PathLike, mapping: Mapping, *, rate_hz: float | None = None,
                condition: str | None = None) -> list[Trace]:
    """Every trial of ``folder`` (those of one ``condition`` if given), each resampled."""
    files = list_trials(folder, mapping)
    if condition is not None:
        files = [f for f in files if mapping.condition_of(f.name) == condition]
        if not files:
            raise DataError(f"{folder}: no trial of condition {condition!r}")
    names: dict[str, Path] = {}
    for f in files:
        if trial_name(f) in names:
            raise DataError(f"{folder}: {names[trial_name(f)].name} and {f.name} are both trial "
                            f"{trial_name(f)!r}; rename one, or narrow trials.pattern")
        names[trial_name(f)] = f
    return [read_mapped_file(f, mapping, rate_hz=rate_hz) for f in files]


def read_mapped(path: str | os.PathLike, mapping: Mapping | str | os.PathLike, *, rate_hz: float | None = None,
                window: int = 10, condition: str | None = None) -> Trace:
    """A file as one trace, or a folder of trials as one dataset split by the mapping's ``[split]``.

    ``window`` (samples of history) sets the shortest part of a trial the split may make.
    """
    from ..trials import join_trials

    if not isinstance(mapping, Mapping):
        mapping = read_mapping(mapping)
    path = Path(path)
    if path.is_dir():
        trials = read_trials(path, mapping, rate_hz=rate_hz, condition=condition)
        name = path.name if condition is None else f"{path.name}-{condition}"
        return join_trials(trials, mapping, name=name, window=window)
    if condition is not None:
        raise ConfigError("a condition selects trials of a folder; give the folder, not one file")
    return read_mapped_file(path, mapping, rate_hz=rate_hz)
