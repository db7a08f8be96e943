"""Optional dependencies: which extra of the ``lefo`` package brings each one.

Ray (about 250 MB) and onnx/onnxruntime serve one command each, so a plain
``pip install lefo`` leaves them out; the code that needs them imports them through
:func:`require`, which answers a missing module with :class:`~lefo.errors.MissingExtraError`
naming the ``pip install`` to run. The extras themselves are declared in ``pyproject.toml``
(``[project.optional-dependencies]``); :data:`EXTRAS` must list the same modules.
"""

from __future__ import annotations

import importlib
from types import ModuleType

from .errors import MissingExtraError

__all__ = ["EXTRAS", "require", "require_extra", "install_hint"]

#: extra → the top-level modules it provides (as imported).
EXTRAS: dict[str, tuple[str, ...]] = {
    "ray": ("ray",),
    "bench": ("onnx", "onnxruntime"),
}


def install_hint(extra: str) -> str:
    """The shell command that installs ``extra``."""
    return f"pip install 'lefo[{extra}]'"


def _extra_of(module: str) -> str:
    top = module.split(".")[0]
    for extra, modules in EXTRAS.items():
        if top in modules:
            return extra
    raise KeyError(f"{module!r} belongs to no extra of lefo; add it to lefo._optional.EXTRAS and pyproject.toml")


def require(module: str, purpose: str) -> ModuleType:
    """Import ``module`` (an optional dependency) for ``purpose``, or say which extra to install.

    Raises:
        MissingExtraError: the module is not installed (or cannot be imported); the message
            names ``purpose``, the module, and the ``pip install 'lefo[EXTRA]'`` that brings it.
    """
    extra = _extra_of(module)
    try:
        return importlib.import_module(module)
    except ImportError as exc:
        raise MissingExtraError(
            f"{purpose} needs the optional package {module!r}, which is not installed ({exc}); "
            f"install it with: {install_hint(extra)}"
        ) from None


def require_extra(extra: str, purpose: str) -> None:
    """Check that every module of ``extra`` imports (see :func:`require`); fail early if not."""
    if extra not in EXTRAS:
        raise KeyError(f"lefo has no extra {extra!r}; extras: {', '.join(EXTRAS)}")
    for module in EXTRAS[extra]:
        require(module, purpose)
