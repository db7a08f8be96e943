"""Checkpoints of one trained side: weights in safetensors, everything else in JSON.

Folder layout (never a pickle):

- ``weights.safetensors``: the network's state dict (``0.weight`` …) and the normalisation
  vectors (``norm.in_mean``, ``norm.in_std``, ``norm.out_mean``, ``norm.out_std``,
  ``norm.out_constant``);
- ``checkpoint.json``: format and version, feature names, side, window spec, target form,
  method, architecture, tensor shapes, training config, history, seed, and the weights
  file's size and SHA-256 (so a truncated or altered weights file is caught).

Both files are written atomically through :mod:`lefo._files`.

Loading checks, before anything is allocated: the architecture within :data:`LIMITS`
(depth, width, window: a hostile ``checkpoint.json`` cannot make lefo build a huge network),
the weights file's size and SHA-256; after reading: the tensors' shapes, and that every
weight and normalisation value is finite (a NaN or infinite network is refused, never served).
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path
from typing import Any

import numpy as np
import torch

from .. import __version__, _files
from ..errors import CheckpointError, LefoError
from ..features import FEATURES, N_FEATURES
from ..windows import WindowSpec
from .nets import build_network, hidden_linears
from .normalise import Normaliser
from .predictor import LefoPredictor

__all__ = ["save_checkpoint", "load_checkpoint", "FORMAT", "FORMAT_VERSION", "LIMITS"]

FORMAT = "lefo-checkpoint"
FORMAT_VERSION = 1
WEIGHTS = "weights.safetensors"
META = "checkpoint.json"
_NORM = ("in_mean", "in_std", "out_mean", "out_std")
#: The largest architecture a checkpoint may declare (far above the paper's depth 12, width 100).
LIMITS = {"depth": 256, "width": 8192, "window": 10_000, "output_dim": 64}


def save_checkpoint(predictor: LefoPredictor, folder: str | os.PathLike) -> Path:
    """Save a trained side to ``folder`` (created if missing); returns the folder."""
    from safetensors.torch import save

    net, norm = predictor._require_fitted()
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    tensors = {k: v.detach().contiguous().clone() for k, v in net.state_dict().items()}
    for name in _NORM:
        tensors[f"norm.{name}"] = torch.from_numpy(np.array(getattr(norm, name), dtype=np.float64))
    tensors["norm.out_constant"] = torch.from_numpy(norm.out_constant.astype(np.uint8))
    data = save(tensors)
    linears = hidden_linears(net)
    dropout = next((m.p for m in net if isinstance(m, torch.nn.Dropout)), 0.0)
    meta = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "lefo_version": __version__,
        "features": list(FEATURES), "side": predictor.side, "method": predictor.method,
        "window": predictor.spec.window, "leader_sees_next": predictor.spec.leader_sees_next,
        "target": norm.target,
        "architecture": {"input_dim": linears[0].in_features, "output_dim": linears[-1].out_features,
                         "depth": len(linears) - 1, "width": linears[0].out_features, "dropout": dropout},
        "shapes": {k: list(v.shape) for k, v in tensors.items()},
        "config": predictor.config, "history": predictor.history, "seed": predictor.seed,
        "weights_file": WEIGHTS, "weights_bytes": len(data), "weights_sha256": hashlib.sha256(data).hexdigest(),
    }
    _files.write_bytes(folder / WEIGHTS, data)
    _files.write_json(folder / META, meta)
    return folder


def _read_meta(folder: Path) -> dict[str, Any]:
    path = folder / META
    if not path.is_file():
        raise CheckpointError(f"{path} is missing: {folder} is not a lefo checkpoint folder "
                              f"(save one with save_checkpoint or `lefo train`)")
    meta = _files.read_versioned(path, FORMAT, FORMAT_VERSION, "checkpoint metadata",
                                 f"retrain or restore it with lefo {__version__}")
    if meta.get("features") != list(FEATURES):
        raise CheckpointError(f"{path} was trained on features {meta.get('features')}; this lefo uses "
                              f"{list(FEATURES)}: the feature layout differs, retrain on this layout")
    missing = [k for k in ("side", "method", "window", "leader_sees_next", "target", "architecture",
                           "shapes", "weights_sha256", "weights_bytes") if k not in meta]
    if missing:
        raise CheckpointError(f"{path} lacks the fields {missing}; it is incomplete")
    arch = meta["architecture"]
    if not isinstance(arch, dict):
        raise CheckpointError(f"{path}: architecture must be an object; got {type(arch).__name__}")
    for name, value in (("window", meta["window"]), *((k, arch.get(k)) for k in ("depth", "width", "output_dim"))):
        if not isinstance(value, int) or isinstance(value, bool) or not 1 <= value <= LIMITS[name]:
            raise CheckpointError(f"{path}: {name} is {value!r}; a lefo checkpoint has an integer {name} in "
                                  f"[1, {LIMITS[name]}] (the file is damaged or not lefo's)")
    return meta


def _check_finite(tensors: dict[str, torch.Tensor], wpath: Path) -> None:
    for name, t in sorted(tensors.items()):
        if t.is_floating_point() and not bool(torch.isfinite(t).all()):
            bad = int((~torch.isfinite(t)).sum())
            raise CheckpointError(f"{wpath}: tensor {name!r} holds {bad} NaN or infinite value(s); a network or "
                                  f"normaliser that is not finite cannot predict (retrain: the training diverged)")


def load_checkpoint(folder: str | os.PathLike) -> LefoPredictor:
    """Load a side saved by :func:`save_checkpoint`; every mismatch is a :class:`CheckpointError`."""
    from safetensors.torch import load

    folder = Path(folder)
    meta = _read_meta(folder)
    wpath = folder / WEIGHTS
    if not wpath.is_file():
        raise CheckpointError(f"{wpath} is missing (the checkpoint folder is incomplete)")
    size = wpath.stat().st_size
    if size != meta["weights_bytes"]:
        raise CheckpointError(f"{wpath} is corrupt or truncated: {size} bytes, expected {meta['weights_bytes']}")
    data = wpath.read_bytes()
    if len(data) != meta["weights_bytes"] or hashlib.sha256(data).hexdigest() != meta["weights_sha256"]:
        raise CheckpointError(f"{wpath} is corrupt or truncated: {len(data)} bytes, expected "
                              f"{meta['weights_bytes']} with the SHA-256 recorded in {META}")
    try:
        tensors = load(data)
    except Exception as exc:  # safetensors raises its own error types for malformed headers
        raise CheckpointError(f"{wpath} cannot be read as safetensors ({exc})") from None
    _check_finite(tensors, wpath)
    try:
        spec = WindowSpec(meta["side"], int(meta["window"]), bool(meta["leader_sees_next"]))
        arch = meta["architecture"]
        if arch["input_dim"] != spec.input_dim:
            raise CheckpointError(f"{folder}: network input is {arch['input_dim']} wide but a window of "
                                  f"{spec.window} needs {spec.input_dim}")
        net = build_network(int(arch["input_dim"]), int(arch["output_dim"]), int(arch["depth"]),
                            int(arch["width"]), float(arch["dropout"]))
    except LefoError as exc:
        raise CheckpointError(f"{folder}: {exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise CheckpointError(f"{folder}/{META}: malformed architecture or window ({exc!r})") from None
    expected = {k: list(v.shape) for k, v in net.state_dict().items()}
    expected.update({f"norm.{n}": [spec.input_dim] for n in ("in_mean", "in_std")})
    expected.update({f"norm.{n}": [N_FEATURES] for n in ("out_mean", "out_std", "out_constant")})
    found = {k: list(v.shape) for k, v in tensors.items()}
    if found != expected:
        diff = sorted(k for k in set(found) | set(expected) if found.get(k) != expected.get(k))
        details = ", ".join(f"{k}: found {found.get(k)}, expected {expected.get(k)}" for k in diff[:6])
        raise CheckpointError(f"{wpath} does not match its architecture: {details}")
    net.load_state_dict({k: tensors[k].float() for k in net.state_dict()})
    net.eval()
    try:
        norm = Normaliser(*(tensors[f"norm.{n}"].numpy() for n in _NORM), target=meta["target"],
                          out_constant=tensors["norm.out_constant"].numpy().astype(bool))
        return LefoPredictor(spec, net, norm, meta["method"], meta.get("config") or {},
                             meta.get("history") or {}, meta.get("seed"))
    except LefoError as exc:
        raise CheckpointError(f"{folder}: {exc}") from None
