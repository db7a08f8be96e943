"""The hash of the source code a cell runs, part of its cache key.

A cell's computation is ``module:function``; :func:`import_closure` follows, by reading the
sources (``ast``, nothing is imported), every module that module imports — at module level
or inside functions, absolute or relative — within its own top-level package and within
lefo, plus every lefo module named in a string (the lazy ``"lefo.x.y"`` maps of the package
``__init__`` files), and the packages that contain them. :func:`source_digest` is the
SHA-256 of those files' paths and bytes: an edit anywhere a cell can reach changes its key
(and so its dependents' keys), an edit elsewhere does not.
"""

from __future__ import annotations

import ast
import hashlib
import importlib.util
import re
from functools import lru_cache
from pathlib import Path

__all__ = ["import_closure", "source_digest"]

_NAMED = re.compile(r"\blefo(?:\.[A-Za-z_]\w*)+")


def _locate(module: str, roots: dict[str, Path]) -> Path | None:
    """The file of ``module`` (``pkg/mod.py`` or ``pkg/mod/__init__.py``) under its package's root."""
    top, _, rest = module.partition(".")
    root = roots.get(top)
    if root is None:
        spec = importlib.util.find_spec(top)
        if spec is None or spec.origin is None or not spec.origin.endswith(".py"):
            return None
        origin = Path(spec.origin)
        root = origin.parent if origin.name == "__init__.py" else origin
        roots[top] = root
    base = root
    if base.is_file():  # a top-level module, not a package
        return base if not rest else None
    for part in rest.split(".") if rest else []:
        base = base / part
    for candidate in (base.with_suffix(".py") if rest else None, base / "__init__.py"):
        if candidate is not None and candidate.is_file():
            return candidate
    return None


def _imports(path: Path, module: str, is_package: bool) -> set[str]:
    """Module names ``path`` imports (relative ones resolved against ``module``)."""
    tree = ast.parse(path.read_bytes(), filename=str(path))
    package = module if is_package else module.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                parts = package.split(".")
                base = ".".join(parts[:len(parts) - node.level + 1])
                name = f"{base}.{node.module}" if node.module else base
            else:
                name = node.module or ""
            out.add(name)
            out.update(f"{name}.{alias.name}" for alias in node.names)  # `from pkg import submodule`
        elif isinstance(node, ast.Constant) and isinstance(node.value, str):
            out.update(_NAMED.findall(node.value))
    return out


def import_closure(module: str, roots: dict[str, Path] | None = None) -> dict[str, Path]:
    """Every module ``module`` can reach (see the module docstring): name → source file.

    ``roots`` maps a top-level package name to its folder (default: where Python finds it);
    a test passes a copy of lefo's sources.
    """
    roots = dict(roots or {})
    followed = {module.partition(".")[0], "lefo"}
    found: dict[str, Path] = {}
    stack = [module]
    while stack:
        name = stack.pop()
        if name in found or name.partition(".")[0] not in followed:
            continue
        path = _locate(name, roots)
        if path is None:
            continue
        found[name] = path
        parts = name.split(".")
        stack.extend(".".join(parts[:i]) for i in range(1, len(parts)))  # the enclosing packages run too
        stack.extend(_imports(path, name, path.name == "__init__.py"))
    return found


@lru_cache(maxsize=None)
def _cached_digest(module: str) -> str:
    return source_digest(module, roots=None, cached=False)


def source_digest(module: str, roots: dict[str, Path] | None = None, cached: bool = True) -> str:
    """SHA-256 (hex) over the names and bytes of :func:`import_closure` (cached per process by default)."""
    if cached and roots is None:
        return _cached_digest(module)
    h = hashlib.sha256()
    for name, path in sorted(import_closure(module, roots).items()):
        h.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    return h.hexdigest()
