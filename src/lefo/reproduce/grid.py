"""Cells of the experiment grid and the configuration hash that names their cached result.

A :class:`Cell` is one unit of work of ``lefo reproduce``: a :class:`Kind` (what to compute,
with a code version) and a JSON-serialisable parameter dict, plus named dependencies on other
cells (a concealment cell needs the trained-checkpoint cell). Its :attr:`Cell.key` is the
SHA-256 of the canonical JSON of the kind's name and code version, the hash of the sources
its computation can reach (:func:`lefo.reproduce.code.source_digest`), the parameters, the
lefo version and the dependencies' keys, so

- the same configuration always maps to the same cache folder (a rerun recomputes nothing);
- a changed setting changes the key of that cell and of every cell that depends on it, and of
  no other cell (selective recompute);
- an edit to any source a cell's computation imports recomputes it and its dependents (and
  bumping a kind's ``version`` still invalidates exactly that kind's results).
"""

from __future__ import annotations

import hashlib
import importlib
import json
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

from .. import __version__
from ..errors import ConfigError
from .code import source_digest

__all__ = ["Kind", "Cell", "canonical_json", "collect", "topological_order"]


def _normalise(value: Any, where: str) -> Any:
    """A JSON-ready copy of ``value``: tuples become lists, numpy scalars plain numbers."""
    if isinstance(value, Mapping):
        out = {}
        for k, v in value.items():
            if not isinstance(k, str):
                raise ConfigError(f"{where}: parameter keys must be strings; got {k!r}")
            out[k] = _normalise(v, f"{where}.{k}")
        return out
    if isinstance(value, (list, tuple)):
        return [_normalise(v, f"{where}[{i}]") for i, v in enumerate(value)]
    if isinstance(value, bool) or value is None or isinstance(value, str):
        return value
    if isinstance(value, int):
        return int(value)
    if isinstance(value, float):
        if not math.isfinite(value):
            raise ConfigError(f"{where}: parameters must be finite numbers; got {value!r}")
        return float(value)
    item = getattr(value, "item", None)  # numpy scalar
    if callable(item):
        return _normalise(item(), where)
    raise ConfigError(
        f"{where}: parameters must be JSON values (str, int, float, bool, None, lists, dicts); "
        f"got {type(value).__name__}"
    )


def canonical_json(value: Any) -> str:
    """Sorted-key, whitespace-free JSON: equal configurations give equal strings."""
    return json.dumps(_normalise(value, "params"), sort_keys=True, separators=(",", ":"),
                      ensure_ascii=True, allow_nan=False)


@dataclass(frozen=True)
class Kind:
    """A kind of cell.

    Attributes:
        name: short name, also the cache sub-folder (``OUT/cache/<name>/``).
        func: ``"module:function"`` of the computation, imported where the cell runs (a worker
            process or a Ray task), called as ``func(params, inputs, ctx) -> dict``.
        version: code version; bump it when the computation's results change.
        cost_s: rough wall time of one cell in seconds on one core, for the progress ETA.
    """

    name: str
    func: str
    version: int = 1
    cost_s: float = 1.0

    def __post_init__(self) -> None:
        if not self.name or "/" in self.name or self.name.startswith("."):
            raise ConfigError(f"kind name must be a plain folder name; got {self.name!r}")
        if ":" not in self.func:
            raise ConfigError(f"kind {self.name!r}: func must be 'module:function'; got {self.func!r}")

    def resolve(self) -> Callable[..., dict]:
        """Import and return the computation."""
        module, _, attr = self.func.partition(":")
        try:
            obj: Any = importlib.import_module(module)
            for part in attr.split("."):
                obj = getattr(obj, part)
        except (ImportError, AttributeError) as exc:
            raise ConfigError(f"kind {self.name!r}: cannot import {self.func!r} ({exc})") from exc
        return obj


@dataclass(frozen=True, eq=False)
class Cell:
    """One unit of work: ``kind`` applied to ``params`` given the named ``deps``' results.

    Attributes:
        kind: what to compute.
        params: JSON-serialisable settings (part of the key).
        deps: ``{name: cell}`` whose results (and files) the computation receives as inputs.
        label: human-readable name for progress bars and logs (not part of the key).
    """

    kind: Kind
    params: Mapping[str, Any] = field(default_factory=dict)
    deps: Mapping[str, "Cell"] = field(default_factory=dict)
    label: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "params", _normalise(dict(self.params), f"cell {self.kind.name}"))
        for name, dep in dict(self.deps).items():
            if not isinstance(dep, Cell):
                raise ConfigError(f"cell {self.kind.name}: dependency {name!r} must be a Cell; got {type(dep).__name__}")
        object.__setattr__(self, "deps", dict(self.deps))
        if not self.label:
            object.__setattr__(self, "label", f"{self.kind.name} {self.params_json[:60]}")

    @cached_property
    def params_json(self) -> str:
        return canonical_json(self.params)

    @cached_property
    def config(self) -> dict[str, Any]:
        """Everything the key is made of (also written beside the result as ``cell.json``)."""
        return {
            "kind": self.kind.name,
            "kind_version": self.kind.version,
            "code": source_digest(self.kind.func.partition(":")[0]),
            "lefo_version": __version__,
            "params": self.params,
            "deps": {name: dep.key for name, dep in sorted(self.deps.items())},
        }

    @cached_property
    def key(self) -> str:
        """SHA-256 (hex, first 20 characters) of the canonical configuration."""
        return hashlib.sha256(canonical_json(self.config).encode()).hexdigest()[:20]

    def __repr__(self) -> str:
        return f"Cell({self.kind.name}/{self.key}: {self.label})"


def collect(cells: Iterable[Cell]) -> dict[str, Cell]:
    """Every cell and its transitive dependencies, once each, keyed by :attr:`Cell.key`."""
    found: dict[str, Cell] = {}
    stack = list(cells)[::-1]  # depth first, in the given order (the runner keeps it among ready cells)
    while stack:
        cell = stack.pop()
        if cell.key in found:
            continue
        found[cell.key] = cell
        stack.extend(list(cell.deps.values())[::-1])
    return found


def topological_order(cells: Mapping[str, Cell]) -> list[str]:
    """Keys ordered so every cell comes after its dependencies (ties keep insertion order)."""
    order: list[str] = []
    state: dict[str, int] = {}  # 1 visiting, 2 done

    def visit(key: str, path: tuple[str, ...]) -> None:
        if state.get(key) == 2:
            return
        if state.get(key) == 1:
            raise ConfigError(f"dependency cycle between cells: {' -> '.join(path + (key,))}")
        state[key] = 1
        for dep in cells[key].deps.values():
            visit(dep.key, path + (key,))
        state[key] = 2
        order.append(key)

    for key in cells:
        visit(key, ())
    return order
