"""The real-time outputs' files, written through the one file layer (:mod:`lefo._files`)."""

from __future__ import annotations

import io
import os
from pathlib import Path
from typing import Any

import numpy as np

from .. import _files
from .._files import write_bytes

__all__ = ["write_bytes", "write_json", "write_npy", "read_npy"]


def write_json(path: str | os.PathLike, obj: Any) -> Path:
    return _files.write_json(path, obj, indent=2)


def write_npy(path: str | os.PathLike, array: np.ndarray) -> Path:
    buf = io.BytesIO()
    np.save(buf, np.ascontiguousarray(array), allow_pickle=False)
    return write_bytes(path, buf.getvalue())


def read_npy(path: str | os.PathLike) -> np.ndarray:
    return np.load(path, allow_pickle=False)
