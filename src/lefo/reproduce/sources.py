"""Where the traces of a reproduce run come from: the simulator, or the user's ``--data`` folder.

Each source becomes the parameters of one ``dataset`` cell. For files, the parameters hold
each file's size and modification time, so an edited recording changes the key and is
read again, with everything that depends on it.

``--data DIR`` may be

- the recorded archive (``Dataset/<condition>/<task>/*Client.csv`` + ``*Server.csv``, or its
  parent): task folders are mapped to lefo's dataset names by :func:`lefo.io.dataset_name`;
  where a task has several recordings the first of the ``NoViscosity`` condition (the
  paper's parameter set) is used, else the first by name, and the report says which;
- a folder of traces in lefo's layouts (``*.csv``, ``*.parquet``, npy folders or stems):
  one dataset per file, named after it (normalised with the same function).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

from ..errors import DataError

__all__ = ["simulated_sources", "data_sources"]

_TABLE_SUFFIXES = (".csv", ".parquet", ".pq")


def _stamp(path: Path) -> dict[str, int]:
    st = path.stat()
    return {"size": int(st.st_size), "mtime_ns": int(st.st_mtime_ns)}


def simulated_sources(names: tuple[str, ...], seed: int, duration_s: float | None) -> dict[str, dict[str, Any]]:
    """One simulator source per dataset name (checked against the simulator's list)."""
    from ..sim import list_datasets

    known = {name for name, _ in list_datasets()}
    unknown = [n for n in names if n not in known]
    if unknown:
        raise DataError(f"unknown dataset(s) {', '.join(unknown)}; the simulator has: {', '.join(sorted(known))}")
    return {n: {"source": "sim", "name": n, "seed": int(seed), "duration_s": duration_s} for n in names}


def _archive_sources(root: Path) -> tuple[dict[str, dict[str, Any]], list[str]]:
    from ..io import list_archive
    from ..io.archive_tree import condition_key

    recs = list_archive(root)
    by_dataset: dict[str, list] = {}
    for rec in recs:
        by_dataset.setdefault(rec.dataset or rec.stem, []).append(rec)
    out, notes = {}, []
    for name, group in sorted(by_dataset.items()):
        preferred = [r for r in group if condition_key(r.condition) == "noviscosity"] or group
        rec = preferred[0]
        out[name] = {"source": "archive", "name": name, "client": str(rec.client), "recording": rec.name,
                     "client_file": _stamp(rec.client), "server_file": _stamp(rec.server)}
        if len(group) > 1:
            notes.append(f"{name}: {len(group)} recordings found, used {rec.name}")
    return out, notes


def _file_sources(root: Path) -> dict[str, dict[str, Any]]:
    from ..io import dataset_name

    out: dict[str, dict[str, Any]] = {}
    entries = sorted(root.iterdir())
    for p in entries:
        stem = None
        if p.is_file() and p.suffix.lower() in _TABLE_SUFFIXES:
            stem, files = p.stem, [p]
        elif p.is_dir() and (p / "human.npy").is_file() and (p / "robot.npy").is_file():
            stem, files = p.name, sorted(p.glob("*.npy"))
        elif p.is_file() and p.name.endswith("_human.npy") and p.with_name(p.name[:-10] + "_robot.npy").is_file():
            stem, files = p.name[:-10], [p, p.with_name(p.name[:-10] + "_robot.npy")]
        if stem is None:
            continue
        name = dataset_name(stem)
        if name in out:
            raise DataError(f"{root}: two traces map to the dataset name {name!r} ({out[name]['path']} and {p}); "
                            "rename one of them")
        read_path = p if not p.name.endswith("_human.npy") else p.with_name(p.name[:-10])
        out[name] = {"source": "file", "name": name, "path": str(read_path),
                     "files": {f.name: _stamp(f) for f in files}}
    return out


def _mapped_sources(root: Path, map_file: str | os.PathLike) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """One dataset per condition of the mapping (its trials joined and split by the mapping)."""
    import hashlib

    from ..io.mapped import list_trials
    from ..io.mapping import read_mapping

    mapping = read_mapping(map_file)
    by_condition: dict[str, list[Path]] = {}
    for f in list_trials(root, mapping):
        by_condition.setdefault(mapping.condition_of(f.name), []).append(f)
    digest = hashlib.sha256(Path(map_file).read_bytes()).hexdigest()
    out = {}
    for condition, files in sorted(by_condition.items()):
        out[condition] = {"source": "mapped", "name": condition, "path": str(root), "condition": condition,
                          "mapping": str(Path(map_file).resolve()), "mapping_sha256": digest,
                          "recording": ", ".join(f.name for f in files), "files": {f.name: _stamp(f) for f in files}}
    notes = [f"{root}: read through the mapping {Path(map_file).name}; one dataset per condition "
             f"({mapping.split_mode} split): " + "; ".join(f"{c}: {len(v)} trial(s)" for c, v in sorted(by_condition.items()))]
    return out, notes


def data_sources(folder: str | os.PathLike, map_file: str | os.PathLike | None = None,
                 ) -> tuple[dict[str, dict[str, Any]], list[str]]:
    """Sources found under ``folder`` and notes for the report; a :class:`DataError` if none.

    With ``map_file`` (a mapping, :mod:`lefo.io.mapping`) the folder's trials are read through
    it: one dataset per condition.
    """
    root = Path(folder)
    if not root.is_dir():
        raise DataError(f"--data {root}: no such folder (give a folder of traces or the archive's Dataset/ folder)")
    if map_file is not None:
        return _mapped_sources(root, map_file)
    has_archive = any(root.rglob("*Client.csv"))
    if has_archive:
        return _archive_sources(root)
    found = _file_sources(root)
    if not found:
        raise DataError(f"--data {root}: no traces found; expected the archive layout (Dataset/<condition>/<task>/"
                        "*Client.csv + *Server.csv) or files *.csv, *.parquet, or npy folders (human.npy, robot.npy)")
    return found, []
