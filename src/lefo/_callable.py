"""Modules that are also the public function of their name: ``lefo.evaluate(...)``, ``lefo.conceal(...)``.

``lefo.evaluate`` and ``lefo.conceal`` are the API's functions (:func:`lefo.api.evaluate`,
:func:`lefo.api.conceal`) and also the names of a module and a package. Python binds
``lefo.<name>`` to a submodule whenever that submodule is imported, so a plain function of
the same name would be replaced by the module at the first ``import lefo.evaluate``. Instead
the module itself is made callable: calling it calls the API function, its signature is the
function's, and everything else (``from lefo.conceal.kernel import …``, patching) sees the
ordinary module.
"""

from __future__ import annotations

import inspect
import sys
import types
from typing import Any

__all__ = ["make_callable"]


class _ApiModule(types.ModuleType):
    """A module whose call is ``lefo.api.<its last name>``."""

    def _function(self) -> Any:
        # lefo.api imports these very modules, so it is looked up at call time, not import time
        from . import api

        return getattr(api, self.__name__.rsplit(".", 1)[-1])

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        return self._function()(*args, **kwargs)

    @property
    def __signature__(self) -> inspect.Signature:
        return inspect.signature(self._function())


def make_callable(module_name: str) -> None:
    """Make the (already imported) module ``module_name`` callable as its API function."""
    sys.modules[module_name].__class__ = _ApiModule
