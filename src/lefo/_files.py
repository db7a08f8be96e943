"""The one file layer: atomic writes, the JSON sanitiser, and the reader of versioned JSON files.

Atomic writes: a temporary file ``.<name>.<random>.lefo-tmp`` in the target's folder, written,
flushed and fsync'ed, given the mode ``open()`` would give (:data:`FILE_MODE`), then renamed
onto the target with ``os.replace``. An interrupted write (an exception in the serialiser, a
full disk, Ctrl-C) never leaves a half-written target: either the old file (or no file) is
still there, or the complete new one. The temporary file lives in the same folder so that the
rename never crosses a file system, and it is removed on failure. Every file lefo writes goes
through here (traces, checkpoints, lean exports, the reproduce cache and report, figures,
real-time outputs).

JSON: :func:`jsonable` is the one sanitiser (numpy to Python, non-finite floats to null,
paths to text, dataclasses to dicts), :func:`write_json` writes strict JSON through it, and
:func:`read_versioned` reads a JSON file with ``format`` / ``format_version`` fields (a runs
manifest, a checkpoint's metadata) with one kind of error for each kind of damage.
"""

from __future__ import annotations

import contextlib
import dataclasses
import json
import math
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

from .errors import CheckpointError, DataError, LefoError

__all__ = ["atomic_file", "atomic_files", "write_bytes", "write_text", "write_json", "jsonable", "read_json",
           "read_versioned", "TEMP_SUFFIX", "FILE_MODE"]

#: Suffix of every temporary file lefo writes (``.<name>.<random>.lefo-tmp``).
TEMP_SUFFIX = ".lefo-tmp"


def _read_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


#: Permissions of written files: what ``open()`` would give (mkstemp alone gives 0600).
FILE_MODE = 0o666 & ~_read_umask()


def _temp_in(folder: Path, name: str) -> tuple[int, Path]:
    if not folder.is_dir():
        raise DataError(
            f"cannot write {folder / name}: folder {folder} does not exist "
            "(create it first, or choose an existing folder)"
        )
    fd, tmp = tempfile.mkstemp(prefix=f".{name}.", suffix=TEMP_SUFFIX, dir=folder)
    os.chmod(tmp, FILE_MODE)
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


def write_bytes(path: str | os.PathLike, data: bytes, *, parents: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (``parents``: create missing folders); returns the path."""
    path = Path(path)
    if parents:
        path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, "wb") as fh:
        fh.write(data)
    return path


def write_text(path: str | os.PathLike, text: str, *, parents: bool = False) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically; returns the path."""
    return write_bytes(path, text.encode("utf-8"), parents=parents)


def jsonable(value: Any) -> Any:
    """A strict-JSON copy: numpy arrays and scalars to lists and numbers, non-finite floats to
    ``None``, paths to text, dataclasses to dicts, tuples to lists, keys to text."""
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [jsonable(v) for v in value]
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, (str, bool, int)) or value is None:
        return value
    if isinstance(value, Path):
        return str(value)
    tolist = getattr(value, "tolist", None)  # numpy array or scalar
    if callable(tolist):
        return jsonable(tolist())
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return jsonable(dataclasses.asdict(value))
    raise TypeError(f"cannot store a {type(value).__name__} in JSON: {value!r:.80}")


def write_json(path: str | os.PathLike, value: Any, *, indent: int = 1, sort_keys: bool = False,
               parents: bool = False) -> Path:
    """Write ``value`` as strict JSON (through :func:`jsonable`, a final newline) atomically."""
    text = json.dumps(jsonable(value), indent=indent, sort_keys=sort_keys, allow_nan=False) + "\n"
    return write_text(path, text, parents=parents)


def read_json(path: str | os.PathLike, what: str = "file", error: type[LefoError] = DataError,
              fix: str = "") -> Any:
    """The JSON value in ``path``; a missing, unreadable or malformed file is an ``error``
    naming the file, ``what`` it should be, and the ``fix``."""
    path = Path(path)
    hint = f"; {fix}" if fix else ""
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise error(f"{path} is missing: no {what} there{hint}") from None
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise error(f"{path} is corrupt or truncated (not valid JSON: {exc}){hint}") from None
    except OSError as exc:
        raise error(f"{path} cannot be read ({exc.strerror or exc}){hint}") from None


def read_versioned(path: str | os.PathLike, fmt: str, version: int, what: str, fix: str = "",
                   error: type[LefoError] = CheckpointError) -> dict[str, Any]:
    """A JSON object with ``"format": fmt`` and ``"format_version": version`` from ``path``.

    Raises ``error`` when the file is missing, not JSON, not an object of that format, or of
    another version; every message names the file and says how to fix it.
    """
    hint = f" ({fix})" if fix else ""
    data = read_json(path, what, error, fix)
    if not isinstance(data, dict) or data.get("format") != fmt:
        found = data.get("format") if isinstance(data, dict) else type(data).__name__
        raise error(f"{path} is not a {fmt} file (format {found!r}){hint}")
    if data.get("format_version") != version:
        raise error(f"{path} has format version {data.get('format_version')!r}; this lefo reads version "
                    f"{version}{hint}")
    return data
