"""The reproduce engine: configuration hashes, the cache, resume and selective recompute.

The cells here are small but real: one draws a seeded random walk (a short synthetic
position trace, written as a file), one computes statistics of a walk from that file, and
one fails on its first call only (an interrupted run).
"""

from __future__ import annotations

import fcntl
import json
from pathlib import Path

import numpy as np
import pytest

from lefo.errors import ConfigError
from lefo.reproduce import Cell, Kind, run_grid
from lefo.reproduce.cache import Cache, atomic_write_text

WALK = Kind("walk", "test_reproduce_grid:walk_cell", version=1, cost_s=0.1)
STATS = Kind("stats", "test_reproduce_grid:stats_cell", version=1, cost_s=0.1)
FLAKY = Kind("flaky", "test_reproduce_grid:flaky_cell", version=1, cost_s=0.1)


def walk_cell(params, inputs, ctx):
    """A seeded Gaussian random walk of ``n`` steps of ``step_m`` metres, saved as walk.npy."""
    rng = np.random.default_rng(params["seed"])
    x = np.cumsum(rng.normal(0.0, params["step_m"], params["n"]))
    for i in range(params["n"]):
        ctx.progress(i + 1, params["n"])
    np.save(ctx.workdir / "walk.npy", x, allow_pickle=False)
    return {"n": int(x.size), "last_m": float(x[-1])}


def stats_cell(params, inputs, ctx):
    x = np.load(inputs["walk"].file("walk.npy"), allow_pickle=False)
    inc = np.diff(x)
    return {"mean_m": float(x.mean()), "step_std_m": float(inc.std(ddof=1)),
            "from_n": inputs["walk"].result["n"]}


def flaky_cell(params, inputs, ctx):
    """Fails the first time it runs (its marker file is missing), succeeds afterwards."""
    marker = Path(params["marker"])
    if not marker.exists():
        marker.write_text("failed once")
        raise RuntimeError("simulated interruption")
    return {"value": params["value"] * 2}


def _grid(n=200, seeds=(0, 1, 2)):
    walks = [Cell(WALK, {"seed": s, "n": n, "step_m": 0.001}, label=f"walk {s}") for s in seeds]
    stats = [Cell(STATS, {}, deps={"walk": w}, label=f"stats {w.params['seed']}") for w in walks]
    return walks, stats


def test_key_is_canonical_and_covers_config():
    a = Cell(WALK, {"seed": 0, "n": 10, "step_m": 0.001})
    b = Cell(WALK, {"step_m": 0.001, "n": 10, "seed": 0})
    assert a.key == b.key
    assert Cell(WALK, {"seed": 1, "n": 10, "step_m": 0.001}).key != a.key
    assert Cell(Kind("walk", WALK.func, version=2), a.params).key != a.key
    # the label and the estimated cost are not part of the configuration
    assert Cell(Kind("walk", WALK.func, cost_s=9.0), a.params, label="x").key == a.key
    # a dependency's key is part of its dependents' keys
    s1 = Cell(STATS, {}, deps={"walk": a})
    s2 = Cell(STATS, {}, deps={"walk": Cell(WALK, {"seed": 0, "n": 11, "step_m": 0.001})})
    assert s1.key != s2.key
    with pytest.raises(ConfigError, match="finite"):
        Cell(WALK, {"x": float("nan")})
    with pytest.raises(ConfigError, match="JSON values"):
        Cell(WALK, {"x": object()})


def test_results_cached_and_match_numpy(tmp_path):
    walks, stats = _grid()
    run = run_grid(stats, tmp_path, progress=False)
    assert run.ok and len(run.computed) == 6 and not run.cached
    for w, s in zip(walks, stats):
        x = np.cumsum(np.random.default_rng(w.params["seed"]).normal(0.0, 0.001, 200))
        res = run.result(s).result
        assert res["mean_m"] == pytest.approx(x.mean(), rel=1e-12)
        assert res["step_std_m"] == pytest.approx(np.diff(x).std(ddof=1), rel=1e-12)
        folder = tmp_path / "cache" / "walk" / w.key
        assert (folder / "done").is_file() and (folder / "walk.npy").is_file()
        assert json.loads((folder / "cell.json").read_text())["params"] == w.params
    again = run_grid(stats, tmp_path, progress=False)
    assert again.computed == [] and len(again.cached) == 6
    assert again.result(stats[0]).result == run.result(stats[0]).result
    assert "grid finished" in (tmp_path / "reproduce.log").read_text()


def test_resume_after_interruption_recomputes_only_unfinished(tmp_path):
    walks, stats = _grid()
    flaky = Cell(FLAKY, {"marker": str(tmp_path / "marker"), "value": 21}, label="flaky")
    after = Cell(STATS, {"tag": "after-flaky"}, deps={"walk": walks[0], "gate": flaky})
    first = run_grid([*stats, after], tmp_path / "out", progress=False)
    assert list(first.failed) == [flaky.key] and "simulated interruption" in first.failed[flaky.key]
    assert first.skipped == [after.key]
    assert set(first.computed) == {c.key for c in walks + stats}
    assert not (tmp_path / "out" / "cache" / "flaky" / flaky.key).exists()  # nothing half-written
    assert "simulated interruption" in (tmp_path / "out" / "reproduce.log").read_text()
    second = run_grid([*stats, after], tmp_path / "out", progress=False)
    assert second.ok
    assert second.computed == [flaky.key, after.key]
    assert second.result(flaky).result == {"value": 42}


def test_changed_setting_recomputes_only_what_it_touches(tmp_path):
    walks, stats = _grid()
    run_grid(stats, tmp_path, progress=False)
    walks2, stats2 = _grid(seeds=(0, 1, 5))
    run = run_grid(stats2, tmp_path, progress=False)
    assert set(run.computed) == {walks2[2].key, stats2[2].key}
    assert len(run.cached) == 4


def test_stale_temporaries_and_unfinished_folders_are_redone(tmp_path):
    walks, stats = _grid(seeds=(0,))
    run_grid(stats, tmp_path, progress=False)
    cache = Cache(tmp_path / "cache")
    (cache.dir(stats[0]) / "done").unlink()  # as if the run died before its marker
    stale = cache.root / "walk" / ".tmp-deadbeef-x"
    stale.mkdir()
    atomic_write_text(stale / "result.json", "{")
    run = run_grid(stats, tmp_path, progress=False)
    assert run.computed == [stats[0].key] and not stale.exists()
    assert cache.is_done(stats[0])


def test_parallel_workers_give_the_serial_results(tmp_path):
    walks, stats = _grid(seeds=(3, 4, 5, 6))
    par = run_grid(stats, tmp_path / "par", jobs=2, progress=False)
    ser = run_grid(stats, tmp_path / "ser", jobs=1, progress=False)
    assert par.ok and len(par.computed) == 8
    for s in stats:
        assert par.result(s).result == ser.result(s).result
    pids = {par.results[w.key].meta["pid"] for w in walks}
    import os

    assert os.getpid() not in pids  # computed in the worker processes


def test_second_writer_is_refused(tmp_path):
    walks, stats = _grid(seeds=(0,))
    tmp_path.mkdir(exist_ok=True)
    with open(tmp_path / ".lock", "w") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        with pytest.raises(ConfigError, match="another lefo reproduce"):
            run_grid(stats, tmp_path, progress=False)


def test_bad_arguments(tmp_path):
    with pytest.raises(ConfigError, match="backend"):
        run_grid([], tmp_path, backend="slurm")
    with pytest.raises(ConfigError, match="jobs"):
        run_grid([], tmp_path, jobs=0)
    with pytest.raises(ConfigError, match="module:function"):
        Kind("x", "nofunc")


def test_progress_bars_on_stderr_and_quiet(tmp_path, capsys):
    walks, stats = _grid(seeds=(0, 1))
    run_grid(stats, tmp_path / "a", progress=True)
    err = capsys.readouterr().err
    assert "grid 4/4 cells" in err and "100%" in err
    assert "walk 0" in err  # the current cell's bar names it
    run_grid(stats, tmp_path / "b", progress=False)
    assert capsys.readouterr().err == ""
