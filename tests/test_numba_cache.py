"""numba's cache folder is keyed by the package's sources, so an edit can never run stale code."""

import os
import subprocess
import sys
from pathlib import Path

from lefo import _numba_cache


def test_cache_folder_follows_the_sources(tmp_path):
    pkg = tmp_path / "pkg"
    pkg.mkdir()
    (pkg / "a.py").write_text("x = 1\n")
    h1 = _numba_cache._source_hash(pkg)
    assert h1 == _numba_cache._source_hash(pkg)
    (pkg / "a.py").write_text("x = 2\n")
    assert _numba_cache._source_hash(pkg) != h1


def test_import_sets_numba_cache_dir_in_a_fresh_process(tmp_path):
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["LEFO_NUMBA_CACHE"] = str(tmp_path)
    code = "import lefo, numba, os; print(os.environ['NUMBA_CACHE_DIR']); print(numba.config.CACHE_DIR)"
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    first, second = out.stdout.split()
    assert first == second and Path(first).parent == tmp_path and Path(first).name.startswith("numba-")
