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


def test_a_new_source_version_removes_the_folders_of_versions_long_unused(tmp_path):
    now = 1.0e9
    day = 24 * 3600.0
    ages = {f"numba-{i:016x}": age for i, age in enumerate((0.5, 1, 2, 5, 10, 20, 30))}
    for name, age in ages.items():
        (tmp_path / name / "sub").mkdir(parents=True)
        os.utime(tmp_path / name, (now - age * day, now - age * day))
    (tmp_path / "numba-notahash").mkdir()  # not a cache folder of ours: left alone
    (tmp_path / "notes.txt").write_text("kept")
    current = tmp_path / "numba-ffffffffffffffff"
    current.mkdir()
    removed = _numba_cache.prune(current, now=now)
    left = sorted(p.name for p in tmp_path.iterdir())
    # the four most recently used stay whatever their age; of the rest, those older than 3 days go
    assert sorted(p.name for p in removed) == ["numba-0000000000000004", "numba-0000000000000005",
                                               "numba-0000000000000006"]
    assert left == ["notes.txt", "numba-0000000000000000", "numba-0000000000000001", "numba-0000000000000002",
                    "numba-0000000000000003", "numba-ffffffffffffffff", "numba-notahash"]


def test_recently_used_folders_survive_pruning_however_many(tmp_path):
    now = 1.0e9
    for i in range(10):
        (tmp_path / f"numba-{i:016x}").mkdir()
        os.utime(tmp_path / f"numba-{i:016x}", (now - 3600.0, now - 3600.0))
    current = tmp_path / "numba-ffffffffffffffff"
    current.mkdir()
    assert _numba_cache.prune(current, now=now) == []
    assert len(list(tmp_path.iterdir())) == 11
