"""Real time: the lean streaming predictor, loss concealment, and a live 1 kHz UDP session.

Heavy parts load lazily; nothing here imports PyTorch.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "LeanModel": "lefo.realtime.lean",
    "StreamingPredictor": "lefo.realtime.streaming",
    "ConcealConfig": "lefo.realtime.conceal",
    "ConcealResult": "lefo.realtime.conceal",
    "conceal_trace": "lefo.realtime.conceal",
    "streaming_predictors": "lefo.realtime.methods",
    "lean_models": "lefo.realtime.methods",
    "TeleopConfig": "lefo.realtime.teleop",
    "run_teleop": "lefo.realtime.teleop",
    "run_bench": "lefo.realtime.bench",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lefo.realtime' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value
