"""Where numba caches lefo's compiled kernels: a folder keyed by the hash of lefo's sources.

numba's own cache is keyed by the file of each jitted function alone: when a kernel calls a
jitted function of another module (the simulator's loop calls the proxy, the device and the
deadband), an edit to the callee leaves a stale compiled caller in ``__pycache__``, which
then silently runs the old code. Keying the whole cache folder by the content of every
``.py`` file of the package makes any edit recompile everything, once.

The folder is ``$LEFO_NUMBA_CACHE`` if set, else ``$XDG_CACHE_HOME/lefo/numba-<hash>``
(``~/.cache/…``), else a folder in the system's temporary directory when that is not
writable. ``NUMBA_CACHE_DIR`` set by the user wins over all of these.
"""

from __future__ import annotations

import hashlib
import os
import sys
import tempfile
from pathlib import Path

__all__ = ["configure"]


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
        if _writable(folder):
            os.environ["NUMBA_CACHE_DIR"] = str(folder)
            if "numba" in sys.modules:  # numba read its configuration already: tell it too
                sys.modules["numba"].config.CACHE_DIR = str(folder)
            return str(folder)
    return None
