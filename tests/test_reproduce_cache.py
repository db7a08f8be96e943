"""A cache that cannot lie: edited, truncated or damaged cells are recomputed (with a
warning), never served; so is everything depending on them; keys follow the sources."""

from __future__ import annotations

import json
import logging
import shutil
from pathlib import Path

import numpy as np
import pytest

from lefo.reproduce import Cell, run_grid
from lefo.reproduce.cache import Cache
from lefo.reproduce.code import import_closure, source_digest
from lefo.reproduce.runner import cache_status

from test_reproduce_grid import STATS, WALK

SRC = Path(__file__).resolve().parents[1] / "src"


def _grid():
    walk = Cell(WALK, {"seed": 7, "n": 300, "step_m": 0.001}, label="walk 7")
    stats = Cell(STATS, {}, deps={"walk": walk}, label="stats 7")
    return walk, stats


def _expected_mean(walk: Cell) -> float:
    return float(np.cumsum(np.random.default_rng(7).normal(0.0, 0.001, 300)).mean())


@pytest.mark.parametrize("damage", ["edit_result", "truncate_result", "truncate_file", "garble_file",
                                    "remove_file", "empty_marker"])
def test_a_damaged_cell_is_recomputed_with_its_dependents(tmp_path, caplog, damage):
    walk, stats = _grid()
    first = run_grid([stats], tmp_path, progress=False)
    assert first.ok
    cache = Cache(tmp_path / "cache")
    folder = cache.dir(walk)
    result = folder / "result.json"
    npy = folder / "walk.npy"
    if damage == "edit_result":  # a value × 1000, still valid JSON
        data = json.loads(result.read_text())
        data["last_m"] *= 1000
        result.write_text(json.dumps(data))
    elif damage == "truncate_result":
        result.write_bytes(result.read_bytes()[:10])
    elif damage == "truncate_file":
        npy.write_bytes(npy.read_bytes()[:-100])
    elif damage == "garble_file":
        raw = bytearray(npy.read_bytes())
        raw[-8] ^= 0xFF
        npy.write_bytes(bytes(raw))
    elif damage == "remove_file":
        npy.unlink()
    else:  # a marker from an older lefo: no digests
        (folder / "done").write_bytes(b"")
    status = cache_status({walk.key: walk, stats.key: stats}, cache)
    assert status[walk.key].startswith("cached copy is corrupt"), status
    assert status[stats.key] == "depends on walk 7, which is recomputed"
    with caplog.at_level(logging.WARNING, logger="lefo"):
        second = run_grid([stats], tmp_path, progress=False)
    assert second.ok and second.computed == [walk.key, stats.key] and not second.cached
    assert any("is recomputed" in r.getMessage() and walk.key in r.getMessage() for r in caplog.records)
    assert second.result(walk).result == first.result(walk).result
    assert second.result(stats).result["mean_m"] == pytest.approx(_expected_mean(walk), rel=1e-12)
    assert cache_status({walk.key: walk, stats.key: stats}, cache) == {walk.key: None, stats.key: None}


def test_a_damaged_dependent_alone_is_recomputed_alone(tmp_path):
    walk, stats = _grid()
    run_grid([stats], tmp_path, progress=False)
    cache = Cache(tmp_path / "cache")
    (cache.dir(stats) / "meta.json").write_text("{}")
    again = run_grid([stats], tmp_path, progress=False)
    assert again.computed == [stats.key] and again.cached == [walk.key]


def test_the_marker_lists_every_file_and_is_written_last(tmp_path):
    walk, stats = _grid()
    run_grid([stats], tmp_path, progress=False)
    folder = Cache(tmp_path / "cache").dir(walk)
    marker = json.loads((folder / "done").read_text())
    assert set(marker["sha256"]) == {"cell.json", "meta.json", "result.json", "walk.npy"}
    assert (folder / "done").stat().st_mtime_ns >= max((folder / f).stat().st_mtime_ns for f in marker["sha256"])


def _copy_package(tmp_path: Path) -> dict[str, Path]:
    shutil.copytree(SRC / "lefo", tmp_path / "lefo", ignore=shutil.ignore_patterns("__pycache__", "data"))
    return {"lefo": tmp_path / "lefo"}


def test_source_digest_follows_an_edit_to_what_the_cell_imports(tmp_path):
    roots = _copy_package(tmp_path)
    module = "lefo.reproduce.cells"
    closure = import_closure(module, roots)
    # reached through imports made at module level, inside functions, and relative ones
    assert {"lefo.model.nets", "lefo.predictors.var", "lefo.reproduce.cells", "lefo.trace"} <= set(closure)
    assert all(str(p).startswith(str(tmp_path)) for p in closure.values())
    before = source_digest(module, roots)
    assert before == source_digest(module, roots)
    assert source_digest(module) != "" and source_digest(module) == source_digest(module, {"lefo": SRC / "lefo"})
    outside = tmp_path / "lefo" / "cli" / "bound.py"
    assert "lefo.cli.bound" not in closure
    outside.write_text(outside.read_text() + "\n# an edit the cell never runs\n")
    assert source_digest(module, roots) == before
    inside = tmp_path / "lefo" / "model" / "nets.py"
    inside.write_text(inside.read_text().replace("def ", "def  ", 1))
    assert source_digest(module, roots) != before


def test_a_cells_key_carries_the_digest_of_its_sources():
    walk, stats = _grid()
    assert walk.config["code"] == source_digest("test_reproduce_grid")
    assert "lefo.reproduce.grid" in import_closure("test_reproduce_grid")


def test_dry_run_says_what_it_would_recompute_and_why(tmp_path, capsys):
    import argparse

    from lefo.cli.reproduce import _dry_run

    walk, stats = _grid()
    run_grid([stats], tmp_path, progress=False)
    args = argparse.Namespace(out=str(tmp_path), jobs=1)
    assert _dry_run([stats], args) == 0
    assert "2 cells, 2 cached, 0 to recompute" in capsys.readouterr().out
    (Cache(tmp_path / "cache").dir(walk) / "walk.npy").write_bytes(b"garbled")
    assert _dry_run([stats], args) == 0
    out = capsys.readouterr().out
    assert f"would recompute walk/{walk.key} (walk 7): cached copy is corrupt: walk.npy does not match" in out
    assert f"would recompute stats/{stats.key} (stats 7): depends on walk 7, which is recomputed" in out
    assert "2 cells, 0 cached, 2 to recompute" in out
    assert (Cache(tmp_path / "cache").dir(walk) / "walk.npy").read_bytes() == b"garbled"  # a dry run changes nothing
