"""Atomic file writes: a temporary file in the target's folder, then ``os.replace``.

An interrupted write (an exception in the serialiser, a full disk, Ctrl-C) never leaves a
half-written target: either the old file (or no file) is still there, or the complete new
one. The temporary file lives in the same folder so that the final rename never crosses a
file system, and it is removed on failure.
"""

from __future__ import annotations

import contextlib
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO

from ..errors import DataError

__all__ = ["atomic_file", "atomic_files", "TEMP_SUFFIX"]

#: Suffix of every temporary file lefo writes (``.<name>.<random>.lefo-tmp``).
TEMP_SUFFIX = ".lefo-tmp"


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: Permissions of written files: what ``open()`` would give (mkstemp alone gives 0600).
_FILE_MODE = 0o666 & ~_read_umask()


def _temp_in(folder: Path, name: str) -> tuple[int, Path]:
    if not folder.is_dir():
        raise DataError(
            f"cannot write {folder / name}: folder {folder} does not exist "
            "(create it first, or choose an existing folder)"
        )
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=TEMP_SUFFIX, dir=folder)
    os.chmod(tmp, _FILE_MODE)
    return fd, Path(tmp)


def _sync_and_close(fh: IO) -> None:
    fh.flush()
    os.fsync(fh.fileno())
    fh.close()


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, mode: str = "w", *, newline: str | None = "") -> Iterator[IO]:
    """Open a temporary file next to ``path``; on success rename it onto ``path``.

    ``mode`` is ``"w"`` (text, UTF-8) or ``"wb"``. On any exception the temporary file is
    deleted and the target is left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"mode must be 'w' or 'wb'; got {mode!r}")
    target = Path(path)
    fd, tmp = _temp_in(target.parent, target.name)
    try:
        if mode == "w":
            fh = os.fdopen(fd, "w", encoding="utf-8", newline=newline)
        else:
            fh = os.fdopen(fd, "wb")
        with fh:
            yield fh
            _sync_and_close(fh)
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        raise


@contextlib.contextmanager
def atomic_files(folder: str | os.PathLike, names: list[str]) -> Iterator[dict[str, Path]]:
    """Temporary paths for several files of one folder, renamed into place together.

    Yields ``{name: temporary path}``; the caller writes every one of them. Only when all
    are written without error are they renamed onto ``folder/name`` (each rename is
    atomic; nothing is renamed if any write failed). On failure every temporary is deleted.
    """
    folder = Path(folder)
    temps: dict[str, Path] = {}
    try:
        for name in names:
            fd, tmp = _temp_in(folder, name)
            os.close(fd)
            temps[name] = tmp
        yield temps
        for tmp in temps.values():
            with open(tmp, "rb+") as fh:
                os.fsync(fh.fileno())
        for name, tmp in temps.items():
            os.replace(tmp, folder / name)
    except BaseException:
        for tmp in temps.values():
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        raise
