"""The on-disk cache of cell results: ``OUT/cache/<kind>/<key>/``, written atomically.

A finished cell's folder holds ``cell.json`` (its configuration: what the key hashes),
``result.json`` (what the computation returned), ``meta.json`` (wall time, host, when) and
any files the computation wrote (checkpoints, arrays), and last of all the ``done`` marker:
the SHA-256 of every other file of the folder, written atomically once they all are. The
computation runs in a temporary sibling folder ``.tmp-<key>-…`` that is renamed into place
only once everything, ``done`` included, is written: an interrupted run leaves no half
result behind, and the next run (which removes stale temporaries) recomputes exactly the
cells that have no ``done``.

:meth:`Cache.check` recomputes the digests: a cell whose files were edited, truncated,
removed, or whose ``done`` is not a digest list is not served (the runner warns, discards
the folder and recomputes it, and everything that depends on it).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from .. import _files
from ..errors import DataError
from .grid import Cell

__all__ = ["Cache", "CellResult", "to_jsonable", "atomic_write_text", "atomic_write_bytes", "read_json",
           "folder_digests"]

DONE = "done"
RESULT = "result.json"
META = "meta.json"
CONFIG = "cell.json"
TMP_PREFIX = ".tmp-"
DIGEST_FORMAT = "lefo-cell-digest"
DIGEST_VERSION = 1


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


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def folder_digests(folder: Path) -> dict[str, str]:
    """SHA-256 of every file under ``folder`` except ``done``, by relative path."""
    return {p.relative_to(folder).as_posix(): _sha256(p)
            for p in sorted(Path(folder).rglob("*")) if p.is_file() and p.name != DONE}


def _check_folder(folder: Path) -> str | None:
    """Why the finished folder cannot be served, or None when every digest matches."""
    try:
        marker = json.loads((folder / DONE).read_text(encoding="utf-8"))
    except (OSError, UnicodeDecodeError, json.JSONDecodeError):
        marker = None
    if not isinstance(marker, dict) or marker.get("format") != DIGEST_FORMAT or not isinstance(marker.get("sha256"), dict):
        return "its done marker holds no digest list (written by an older lefo, or damaged)"
    expected: dict[str, str] = marker["sha256"]
    for name in (CONFIG, META, RESULT):
        if name not in expected:
            return f"its digest list does not cover {name}"
    for rel, digest in sorted(expected.items()):
        path = folder / rel
        if not path.is_file():
            return f"{rel} is missing"
        if _sha256(path) != digest:
            return f"{rel} does not match its digest (edited, truncated or damaged)"
    return None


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
        """A ``done`` marker is present (see :meth:`check` for whether it may be served)."""
        return (self.dir(cell) / DONE).is_file()

    def check(self, cell: Cell) -> str | None:
        """None when the cell is finished and every file matches its digest; else why not."""
        folder = self.dir(cell)
        if not (folder / DONE).is_file():
            return "not computed yet"
        problem = _check_folder(folder)
        return None if problem is None else f"cached copy is corrupt: {problem}"

    def discard(self, cell: Cell) -> None:
        """Remove a cell's folder (renamed to a temporary name first, so it is never half there)."""
        folder = self.dir(cell)
        if folder.exists():
            doomed = folder.with_name(f"{TMP_PREFIX}{cell.key}-discarded")
            shutil.rmtree(doomed, ignore_errors=True)
            os.replace(folder, doomed)
            shutil.rmtree(doomed, ignore_errors=True)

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
        """Write result, meta, config and ``done`` (the digests, last) into ``workdir``; rename it into place."""
        workdir = Path(workdir)
        write_json(workdir / CONFIG, cell.config)
        write_json(workdir / META, meta)
        write_json(workdir / RESULT, result)
        write_json(workdir / DONE, {"format": DIGEST_FORMAT, "version": DIGEST_VERSION,
                                    "sha256": folder_digests(workdir)})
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
