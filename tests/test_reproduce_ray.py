"""The Ray backend against a local Ray instance started by the test: same cache, same results."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from lefo.reproduce import run_grid

from test_reproduce_grid import _grid

ray = pytest.importorskip("ray", reason="needs the extra lefo[ray] (pip install 'lefo[ray]')")


@pytest.fixture(scope="module")
def local_ray():
    tests_dir = str(Path(__file__).resolve().parent)
    path = os.pathsep.join([tests_dir, os.environ.get("PYTHONPATH", "")]).strip(os.pathsep)
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False, configure_logging=False,
             runtime_env={"env_vars": {"PYTHONPATH": path}})
    yield
    ray.shutdown()


def test_ray_tasks_fill_the_same_cache(local_ray, tmp_path):
    walks, stats = _grid(seeds=(7, 8))
    run = run_grid(stats, tmp_path, backend="ray", progress=False)
    assert run.ok, run.failed
    assert len(run.computed) == 4
    # computed by Ray workers, not here; files (walk.npy) came back into the driver's cache
    assert all(run.results[w.key].meta["pid"] != os.getpid() for w in walks)
    assert all((run.results[w.key].dir / "walk.npy").is_file() for w in walks)
    local = run_grid(stats, tmp_path / "local", progress=False)
    for s in stats:
        assert run.result(s).result == local.result(s).result
    # a rerun through Ray finds everything cached
    again = run_grid(stats, tmp_path, backend="ray", progress=False)
    assert again.computed == [] and len(again.cached) == 4
