"""The Taylor-expansion bound of paper Sec. 2.4: online updates, λ_max, verification, sweep.

- :mod:`~lefo.bound.hessian`: Hessian-vector products (double backprop), λ_max / λ_min by
  Lanczos, shifted power iteration;
- :mod:`~lefo.bound.online`: :class:`OnlineUpdater`, a LeFo player adapting segment by segment;
- :mod:`~lefo.bound.verify`: the per-step check of L ≤ ½ λ_max ‖Δθ‖² (Fig. 3), :func:`verify_bound`;
- :mod:`~lefo.bound.sweep`: the parameter space over training settings (Fig. 4), :func:`run_sweep`;
- :mod:`~lefo.bound.figures`: :func:`plot_verification`, :func:`plot_parameter_space`.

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
    "OnlineConfig": "lefo.bound.online",
    "OnlineUpdater": "lefo.bound.online",
    "BoundResult": "lefo.bound.verify",
    "verify_bound": "lefo.bound.verify",
    "verify_online": "lefo.bound.verify",
    "SweepSetting": "lefo.bound.sweep",
    "SweepResult": "lefo.bound.sweep",
    "default_settings": "lefo.bound.sweep",
    "run_sweep": "lefo.bound.sweep",
    "plot_verification": "lefo.bound.figures",
    "plot_parameter_space": "lefo.bound.figures",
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
