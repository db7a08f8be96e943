"""The on-disk cache of cell results: ``OUT/cache/<kind>/<key>/``, written atomically.

A finished cell's folder holds ``cell.json`` (its configuration: what the key hashes),
``result.json`` (what the computation returned), ``meta.json`` (wall time, host, when) and
any files the computation wrote (checkpoints, arrays), and last of all an empty ``done``
marker. The computation runs in a temporary sibling folder ``.tmp-<key>-…`` that is renamed
into place only once everything, ``done`` included, is written: an interrupted run leaves no
half result behind, and the next run (which removes stale temporaries) recomputes exactly
the cells that have no ``done``.
"""

from __future__ import annotations

import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import _files
from ..errors import DataError
from .grid import Cell

__all__ = ["Cache", "CellResult", "to_jsonable", "atomic_write_text", "atomic_write_bytes", "read_json"]

DONE = "done"
RESULT = "result.json"
META = "meta.json"
CONFIG = "cell.json"
TMP_PREFIX = ".tmp-"


to_jsonable = _files.jsonable


def atomic_write_bytes(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically (:mod:`lefo._files`), creating its folder."""
    _files.write_bytes(path, data, parents=True)


def atomic_write_text(path: Path, text: str) -> None:
    _files.write_text(path, text, parents=True)


def write_json(path: Path, value: Any) -> None:
    _files.write_json(path, value, sort_keys=True, parents=True)


def read_json(path: Path) -> Any:
    return _files.read_json(path, "cache entry", DataError, "delete its folder to recompute")


@dataclass(frozen=True)
class CellResult:
    """A finished cell: what it returned, where its files are, and how long it took."""

    key: str
    kind: str
    result: dict[str, Any]
    meta: dict[str, Any]
    dir: Path

    def file(self, name: str) -> Path:
        """Path of a file the computation wrote; a :class:`DataError` if it is missing."""
        path = self.dir / name
        if not path.exists():
            raise DataError(f"cell {self.kind}/{self.key} has no file {name!r} in {self.dir}")
        return path


class Cache:
    """Results of cells under ``root`` (``OUT/cache``)."""

    def __init__(self, root: Path) -> None:
        self.root = Path(root)

    def dir(self, cell: Cell) -> Path:
        return self.root / cell.kind.name / cell.key

    def is_done(self, cell: Cell) -> bool:
        return (self.dir(cell) / DONE).is_file()

    def load(self, cell: Cell) -> CellResult:
        folder = self.dir(cell)
        if not (folder / DONE).is_file():
            raise DataError(f"cell {cell!r} has no finished result in {folder}")
        return CellResult(key=cell.key, kind=cell.kind.name, result=read_json(folder / RESULT),
                          meta=read_json(folder / META), dir=folder)

    def new_workdir(self, cell: Cell) -> Path:
        """A fresh temporary folder for the computation's files (renamed into place on commit)."""
        parent = self.root / cell.kind.name
        parent.mkdir(parents=True, exist_ok=True)
        return Path(tempfile.mkdtemp(prefix=f"{TMP_PREFIX}{cell.key}-", dir=parent))

    def commit(self, cell: Cell, workdir: Path, result: dict[str, Any], meta: dict[str, Any]) -> CellResult:
        """Write result, meta, config and ``done`` (last) into ``workdir``; rename it into place."""
        workdir = Path(workdir)
        write_json(workdir / CONFIG, cell.config)
        write_json(workdir / META, meta)
        write_json(workdir / RESULT, result)
        atomic_write_bytes(workdir / DONE, b"")
        final = self.dir(cell)
        if final.exists():
            if (final / DONE).is_file():  # finished meanwhile (same config): keep the first
                shutil.rmtree(workdir, ignore_errors=True)
                return self.load(cell)
            shutil.rmtree(final)
        os.replace(workdir, final)
        return self.load(cell)

    def store_files(self, cell: Cell, files: dict[str, bytes], result: dict[str, Any],
                    meta: dict[str, Any]) -> CellResult:
        """Commit a result computed elsewhere (a Ray task) whose files came back as bytes."""
        workdir = self.new_workdir(cell)
        try:
            for rel, data in files.items():
                target = (workdir / rel).resolve()
                if workdir.resolve() not in target.parents:
                    raise DataError(f"cell {cell!r}: file name {rel!r} leaves its folder")
                atomic_write_bytes(target, data)
            return self.commit(cell, workdir, result, meta)
        except BaseException:
            shutil.rmtree(workdir, ignore_errors=True)
            raise

    def clean_temporaries(self) -> int:
        """Remove the temporary folders an interrupted run left; returns how many."""
        removed = 0
        if not self.root.is_dir():
            return 0
        for kind_dir in self.root.iterdir():
            if not kind_dir.is_dir():
                continue
            for entry in kind_dir.iterdir():
                if entry.name.startswith(TMP_PREFIX):
                    shutil.rmtree(entry, ignore_errors=True)
                    removed += 1
        return removed

    def progress_file(self, cell: Cell) -> Path:
        """Where a running cell reports its progress (read by the progress bar)."""
        return self.root / ".progress" / f"{cell.key}.json"
