"""numba's cache folder is keyed by the package's sources, so an edit can never run stale code."""

import os
import shutil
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


_PROBE = ("import numpy as np, lefo, numba\n"
          "from lefo.conceal.k_behind import behind_keep\n"
          "behind_keep(np.zeros(5), 1.0)\n"
          "print(lefo.__file__, sum(behind_keep.stats.cache_hits.values()), sum(behind_keep.stats.cache_misses.values()),"
          " numba.config.CACHE_LOCATOR_CLASSES.split(',')[0])\n")


def _probe(src: Path, cache: Path, **extra: str) -> list[str]:
    env = {k: v for k, v in os.environ.items() if not k.startswith("NUMBA_") and k != "PYTHONPATH"}
    env.update(LEFO_NUMBA_CACHE=str(cache), PYTHONPATH=str(src), **extra)
    out = subprocess.run([sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True)
    return out.stdout.split()


def test_two_copies_of_the_same_sources_share_one_compilation(tmp_path):
    root = Path(_numba_cache.__file__).parent
    for name in ("a", "b"):
        shutil.copytree(root, tmp_path / name / "lefo", ignore=shutil.ignore_patterns("__pycache__"))
    cache = tmp_path / "cache"
    first = _probe(tmp_path / "a", cache)
    second = _probe(tmp_path / "b", cache)
    # the first copy compiles, the second (another absolute path) loads what the first compiled
    assert first == [str(tmp_path / "a" / "lefo" / "__init__.py"), "0", "1", "lefo._numba_cache.PackageLocator"]
    assert second == [str(tmp_path / "b" / "lefo" / "__init__.py"), "1", "0", "lefo._numba_cache.PackageLocator"]
    (folder,) = cache.iterdir()
    from lefo.conceal.k_behind import behind_keep

    line = behind_keep.py_func.__code__.co_firstlineno  # numba's name for the index: module.function-line
    assert [p.name for p in (folder / "lefo" / "conceal").iterdir() if p.suffix == ".nbi"] == [
        "k_behind.behind_keep-%d.py%d%d.nbi" % (line, *sys.version_info[:2])]
    # an edit to the second copy makes another version: its own folder, compiled afresh
    with open(tmp_path / "b" / "lefo" / "conceal" / "k_behind.py", "a") as fh:
        fh.write("\n# edited\n")
    assert _probe(tmp_path / "b", cache)[1:3] == ["0", "1"]
    assert len(list(cache.iterdir())) == 2
    # the user's own locators win
    user = _probe(tmp_path / "a", tmp_path / "cache2", NUMBA_CACHE_LOCATOR_CLASSES="UserProvidedCacheLocator")
    assert user[1:] == ["0", "1", "UserProvidedCacheLocator"]


def test_the_package_locator_declines_files_outside_the_package(tmp_path):
    outside = tmp_path / "mod.py"
    outside.write_text("def f():\n    return 1\n")
    ns: dict = {}
    exec(compile(outside.read_text(), str(outside), "exec"), ns)
    assert _numba_cache.PackageLocator.from_function(ns["f"], str(outside)) is None
    inside = Path(_numba_cache.__file__)
    assert _numba_cache.PackageLocator.from_function(_numba_cache.prune, str(inside)) is not None
