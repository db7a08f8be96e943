"""The Taylor-expansion bound of paper Sec. 2.4: online updates, λ_max, verification, sweep.

Light at import: the submodules (which load PyTorch) are imported when a name is used.
"""

from __future__ import annotations

import importlib
from typing import Any

_EXPORTS = {
    "HessianOperator": "lefo.bound.hessian",
    "EigenEstimate": "lefo.bound.hessian",
    "lambda_max": "lefo.bound.hessian",
    "lambda_min": "lefo.bound.hessian",
    "power_lambda_max": "lefo.bound.hessian",
    "curvature_mode": "lefo.bound.hessian",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lefo.bound' has no attribute {name!r}")
    value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
