"""lefo: Leader-Follower (LeFo) haptic signal prediction for the Tactile Internet.

Public names are imported lazily so that ``import lefo`` stays light (PyTorch loads only
when a network is used).
"""

from __future__ import annotations

import importlib
from typing import Any

from . import _numba_cache

__version__ = "0.1.0"

_numba_cache.configure()  # before any kernel compiles: see _numba_cache for why

_EXPORTS = {
    "Trace": "lefo.trace",
    "simulate": "lefo.sim",
    "list_datasets": "lefo.sim",
    "read_trace": "lefo.io",
    "write_trace": "lefo.io",
    "mutual_information": "lefo.mi",
    "accuracy": "lefo.metrics",
    "StreamingPredictor": "lefo.realtime.streaming",
    "LefoError": "lefo.errors",
    "DataError": "lefo.errors",
    "ConfigError": "lefo.errors",
    "CheckpointError": "lefo.errors",
}

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lefo' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
