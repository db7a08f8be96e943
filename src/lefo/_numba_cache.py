"""Where numba caches lefo's compiled kernels: a folder keyed by the hash of lefo's sources.

numba's own cache is keyed by the file of each jitted function alone: when a kernel calls a
jitted function of another module (the simulator's loop calls the proxy, the device and the
deadband), an edit to the callee leaves a stale compiled caller in ``__pycache__``, which
then silently runs the old code. Keying the whole cache folder by the content of every
``.py`` file of the package makes any edit recompile everything, once.

The folder is ``$LEFO_NUMBA_CACHE`` if set, else ``$XDG_CACHE_HOME/lefo/numba-<hash>``
(``~/.cache/…``), else a folder in the system's temporary directory when that is not
writable. ``NUMBA_CACHE_DIR`` set by the user wins over all of these.

Each version of the sources compiles into its own folder (about 70 MB), so the folders of
versions no longer run are removed when a new one is made: every ``numba-<hash>`` sibling
unused for :data:`STALE_S` (its modification time, refreshed by each process that uses it),
except the :data:`KEEP` most recently used, which a checkout switched back to reuses.

Inside that folder numba would file each module's kernels under a hash of the module's absolute
path, so another copy of the same sources (an installed wheel beside the checkout, a second
clone) compiled everything again. Since the folder already names the sources' content, lefo's
modules are filed under their path inside the package instead (:class:`PackageLocator`, through
numba's ``NUMBA_CACHE_LOCATOR_CLASSES`` hook, set only when lefo chose the folder and the user
set no locators): every copy of one version shares one compilation. numba still checks each
module's own content hash (its source stamp) before it loads a kernel.
"""

from __future__ import annotations

import hashlib
import os
import re
import shutil
import tempfile
import time
from pathlib import Path

from numba.core import config as numba_config

try:  # numba's own locator for NUMBA_CACHE_DIR (numba.core.caching, not a public module)
    from numba.core import caching as _caching
    from numba.core.caching import UserProvidedCacheLocator
except ImportError:  # another numba than the pinned one: its own locators, each copy compiles apart
    _caching, UserProvidedCacheLocator = None, None

__all__ = ["configure", "prune", "PackageLocator"]

#: Folders of other source versions unused for this long (s) are removed, ...
STALE_S = 3 * 24 * 3600.0
#: ... but for this many of the most recently used.
KEEP = 4
_NAME = re.compile(r"numba-[0-9a-f]{16}")
#: The package's folder: the modules under it are filed by their path inside it.
_PACKAGE = Path(__file__).resolve().parent
#: numba's own locators, in numba's order, after lefo's (they file everything else); the names
#: this numba has (the hook resolves them in numba.core.caching).
_NUMBA_LOCATORS = tuple(n for n in ("UserProvidedCacheLocator", "InTreeCacheLocator", "UserWideCacheLocator",
                                    "IPythonCacheLocator", "ZipCacheLocator") if hasattr(_caching, n))


class PackageLocator(UserProvidedCacheLocator or object):
    """numba's locator for ``NUMBA_CACHE_DIR``, but a lefo module's kernels go under its folder's
    path inside the package (``lefo/conceal``), not a hash of its absolute path; for any other
    file it declines, and numba's own locators take it."""

    def __init__(self, py_func, py_file):
        super().__init__(py_func, py_file)
        rel = Path(py_file).resolve().parent.relative_to(_PACKAGE)
        self._cache_path = os.path.join(numba_config.CACHE_DIR, "lefo", *rel.parts)

    @classmethod
    def from_function(cls, py_func, py_file):
        try:
            Path(py_file).resolve().relative_to(_PACKAGE)
        except (ValueError, OSError):
            return None
        return super().from_function(py_func, py_file)


def _source_hash(package: Path) -> str:
    digest = hashlib.sha256()
    for path in sorted(package.rglob("*.py")):
        digest.update(str(path.relative_to(package)).encode())
        digest.update(path.read_bytes())
    return digest.hexdigest()[:16]


def _writable(folder: Path) -> bool:
    try:
        folder.mkdir(parents=True, exist_ok=True)
        probe = folder / f".probe-{os.getpid()}"
        probe.write_bytes(b"")
        probe.unlink()
        return True
    except OSError:
        return False


def configure() -> str | None:
    """Point numba's cache at the folder for this version of the sources; returns it."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    name = f"numba-{_source_hash(Path(__file__).parent)}"
    candidates = []
    if os.environ.get("LEFO_NUMBA_CACHE"):
        candidates.append(Path(os.environ["LEFO_NUMBA_CACHE"]) / name)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    candidates += [Path(base) / "lefo" / name, Path(tempfile.gettempdir()) / "lefo" / name]
    for folder in candidates:
        fresh = not folder.exists()
        if _writable(folder):
            try:
                os.utime(folder)  # in use: not stale for the other versions' pruning
                if fresh:
                    prune(folder)
            except OSError:
                pass  # housekeeping only: the cache works without it
            os.environ["NUMBA_CACHE_DIR"] = str(folder)
            if UserProvidedCacheLocator is not None and not os.environ.get("NUMBA_CACHE_LOCATOR_CLASSES"):
                # (the user's locators win)
                os.environ["NUMBA_CACHE_LOCATOR_CLASSES"] = ",".join((f"{__name__}.PackageLocator", *_NUMBA_LOCATORS))
            numba_config.CACHE_DIR = str(folder)  # numba read its configuration already: tell it too
            numba_config.CACHE_LOCATOR_CLASSES = os.environ.get("NUMBA_CACHE_LOCATOR_CLASSES", "")
            return str(folder)
    return None


def prune(current: Path, now: float | None = None) -> list[Path]:
    """Remove the ``numba-<hash>`` siblings of ``current`` unused for ``STALE_S``, keeping the
    ``KEEP`` most recently used; returns those removed. Anything else in the folder is left,
    and a folder that cannot be removed (another user's, in use elsewhere) is skipped."""
    now = time.time() if now is None else now
    others = []
    for path in current.parent.iterdir():
        if path != current and _NAME.fullmatch(path.name) and path.is_dir() and not path.is_symlink():
            try:
                others.append((path.stat().st_mtime, path))
            except OSError:
                continue
    others.sort(reverse=True)
    removed = []
    for mtime, path in others[KEEP:]:
        if now - mtime > STALE_S:
            shutil.rmtree(path, ignore_errors=True)
            if not path.exists():
                removed.append(path)
    return removed
