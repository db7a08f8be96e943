"""A fitted concealer as a file: how the session ships a kernel to each endpoint process.

The file is safetensors (no pickle): the four parameter arrays of a
:class:`~lefo.conceal.kernel.ConcealKernel` — ``ip`` int64, ``fp`` float64, ``wp`` float32,
``st0`` float64 — and JSON-string metadata: ``format`` (:data:`KERNEL_FORMAT`),
``format_version``, ``name``, ``side``, ``kind``, ``window``, ``sw_size``, ``si_size`` and
``digest``, the SHA-256 of the other metadata (canonical JSON) and the arrays' bytes in that
order. Written atomically through :mod:`lefo._files`. :func:`load_kernel` refuses, with a
:class:`~lefo.errors.CheckpointError` that names the file, what was expected and what to do:
a file that is not safetensors, another format or version, a missing or malformed field, an
array of the wrong type or shape, a digest that does not match (damage), a kind this lefo
does not know, and (when asked for) another method or side than the endpoint was configured for.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from safetensors import SafetensorError, safe_open
from safetensors.numpy import save as st_save

from .. import _files
from ..conceal.kernel import ENVELOPE, KIND_NAMES, ConcealKernel
from ..errors import CheckpointError
from ..features import SIDES

__all__ = ["KERNEL_FORMAT", "KERNEL_VERSION", "save_kernel", "load_kernel", "kernel_digest"]

KERNEL_FORMAT = "lefo-kernel"
KERNEL_VERSION = 6  # 2: DIRECT_NET caches its last hidden layer (wp and st0 laid out anew); 3: the guard prefix holds the force values too; 4: the robot side's direct state holds the sent log; 5: mirror's ip ends with its shadow's header (lefo.conceal.k_shadow); 6: mirror's fp holds the backward deadband and the suspect share (k_mirror.FP_HEAD)
_ARRAYS = (("ip", np.int64), ("fp", np.float64), ("wp", np.float32), ("st0", np.float64))
_INTS = ("kind", "window", "sw_size", "si_size")
#: the largest file read (a kernel of the largest network is a few MB)
MAX_BYTES = 256 << 20


def _meta(k: ConcealKernel) -> dict[str, Any]:
    return {"name": k.name, "side": k.side, "kind": int(k.kind), "window": int(k.window),
            "sw_size": int(k.sw_size), "si_size": int(k.si_size)}


def kernel_digest(meta: dict[str, Any], arrays: dict[str, np.ndarray]) -> str:
    """SHA-256 (hex) of the metadata (canonical JSON) and the arrays' bytes, in the file's order."""
    h = hashlib.sha256(json.dumps(meta, sort_keys=True, separators=(",", ":")).encode())
    for name, dtype in _ARRAYS:
        h.update(np.ascontiguousarray(arrays[name], dtype=dtype).tobytes())
    return h.hexdigest()


def save_kernel(kernel: ConcealKernel, path: str | os.PathLike) -> Path:
    """Write ``kernel`` to ``path`` atomically; returns the path."""
    if not isinstance(kernel, ConcealKernel):
        raise CheckpointError(f"save_kernel needs a ConcealKernel (a predictor's .kernel()); got {type(kernel).__name__}")
    arrays = {name: np.ascontiguousarray(getattr(kernel, name), dtype=dtype) for name, dtype in _ARRAYS}
    meta = _meta(kernel)
    text = {"format": KERNEL_FORMAT, "format_version": str(KERNEL_VERSION),
            **{k: str(v) for k, v in meta.items()}, "digest": kernel_digest(meta, arrays)}
    return _files.write_bytes(path, st_save(arrays, metadata=text))


def _read(path: Path) -> tuple[dict[str, str], dict[str, np.ndarray]]:
    try:
        size = path.stat().st_size
    except OSError as exc:
        raise CheckpointError(f"kernel file {path} cannot be read ({exc.strerror or exc}); the session writes "
                              "one per endpoint (lefo teleop), or give the path save_kernel wrote") from None
    if size > MAX_BYTES:
        raise CheckpointError(f"kernel file {path} is {size} bytes, more than the {MAX_BYTES} a kernel may have; "
                              "it is not a lefo kernel file")
    try:
        with safe_open(str(path), framework="numpy") as fh:
            meta = dict(fh.metadata() or {})
            arrays = {k: fh.get_tensor(k) for k in fh.keys()}
    except (SafetensorError, OSError, ValueError) as exc:
        raise CheckpointError(f"kernel file {path} is not a readable safetensors file ({exc}); "
                              "write it again with lefo.realtime.kernel_file.save_kernel") from None
    return meta, arrays


def load_kernel(path: str | os.PathLike, *, side: str | None = None, name: str | None = None) -> ConcealKernel:
    """The kernel in ``path``; ``side`` / ``name``: what the caller expects (a mismatch is an error)."""
    path = Path(path)
    meta, arrays = _read(path)
    fix = "write it again with save_kernel (lefo teleop does for each session)"
    if meta.get("format") != KERNEL_FORMAT:
        raise CheckpointError(f"kernel file {path}: format {meta.get('format')!r}, expected {KERNEL_FORMAT!r}; {fix}")
    if meta.get("format_version") != str(KERNEL_VERSION):
        raise CheckpointError(f"kernel file {path}: format version {meta.get('format_version')!r}; this lefo reads "
                              f"version {KERNEL_VERSION}; {fix}")
    missing = [k for k in ("name", "side", "digest", *_INTS) if k not in meta]
    missing += [k for k, _ in _ARRAYS if k not in arrays]
    if missing:
        raise CheckpointError(f"kernel file {path} lacks {', '.join(missing)}; {fix}")
    try:
        ints = {k: int(meta[k]) for k in _INTS}
    except ValueError:
        raise CheckpointError(f"kernel file {path}: {', '.join(_INTS)} must be integers; got "
                              f"{ {k: meta[k] for k in _INTS} }; {fix}") from None
    for key, dtype in _ARRAYS:
        a = arrays[key]
        if a.dtype != dtype or a.ndim != 1:
            raise CheckpointError(f"kernel file {path}: array {key} must be 1-D {np.dtype(dtype).name}; got "
                                  f"{a.ndim}-D {a.dtype}; {fix}")
    info = {"name": meta["name"], "side": meta["side"], **ints}
    if kernel_digest(info, arrays) != meta["digest"]:
        raise CheckpointError(f"kernel file {path}: its digest does not match its contents (the file is damaged or "
                              f"was edited); {fix}")
    _check_meaning(path, info, arrays, side, name)
    return ConcealKernel(name=info["name"], side=info["side"], kind=ints["kind"], window=ints["window"],
                         ip=arrays["ip"], fp=arrays["fp"], wp=arrays["wp"], st0=arrays["st0"],
                         sw_size=ints["sw_size"], si_size=ints["si_size"])


def _check_meaning(path: Path, info: dict[str, Any], arrays: dict[str, np.ndarray], side: str | None,
                   name: str | None) -> None:
    if info["kind"] not in KIND_NAMES:
        raise CheckpointError(f"kernel file {path}: kind {info['kind']} is not one this lefo runs "
                              f"({', '.join(f'{k} {v}' for k, v in KIND_NAMES.items())}); use the lefo that wrote it")
    if info["side"] not in SIDES:
        raise CheckpointError(f"kernel file {path}: side {info['side']!r}, expected one of {SIDES}")
    if arrays["fp"].size < ENVELOPE:
        raise CheckpointError(f"kernel file {path}: fp has {arrays['fp'].size} values; every kernel's fp starts with "
                              f"the {ENVELOPE}-value envelope")
    if side is not None and info["side"] != side:
        raise CheckpointError(f"kernel file {path} conceals for the {info['side']} side; this endpoint is the {side} "
                              "side (the session wrote the files the wrong way round, or the config names the "
                              "other side's file)")
    if name is not None and info["name"] != name:
        raise CheckpointError(f"kernel file {path} holds method {info['name']!r}; this endpoint was configured for "
                              f"{name!r} (give the file of that method)")
