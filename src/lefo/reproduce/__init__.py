"""``lefo reproduce``: the paper's experiments as a cached, resumable grid, and their report.

- :mod:`~lefo.reproduce.grid`: cells (kind + parameters + dependencies) and their hash;
- :mod:`~lefo.reproduce.cache`: the on-disk cache ``OUT/cache/<kind>/<key>/``;
- :mod:`~lefo.reproduce.execute`: running one cell (in process, worker process, Ray task);
- :mod:`~lefo.reproduce.runner`: :func:`run_grid` over local processes or Ray;
- :mod:`~lefo.reproduce.progress`: the grid and cell progress bars;
- :mod:`~lefo.reproduce.plan`, :mod:`~lefo.reproduce.sources`: what a run computes, from which traces;
- :mod:`~lefo.reproduce.cells`, :mod:`~lefo.reproduce.analysis`: the concrete computations;
- :mod:`~lefo.reproduce.assemble`, :mod:`~lefo.reproduce.report`: results → report files.

>>> from lefo.reproduce import build_plan, quick_settings, run_grid, assemble, write_report  # doctest: +SKIP
>>> s = quick_settings(datasets=("drag_max_stiffness_y",), runs=1)                           # doctest: +SKIP
>>> plan = build_plan(s, simulated_sources(s.datasets, s.seed, None))                         # doctest: +SKIP
>>> run = run_grid(plan.cells(), "out", jobs=2)                                               # doctest: +SKIP
"""

from __future__ import annotations

from .cache import Cache, CellResult
from .execute import CellContext
from .grid import Cell, Kind, canonical_json
from .runner import GridRun, run_grid
from .plan import Plan, Settings, build_plan, full_settings, quick_settings
from .sources import data_sources, simulated_sources
from .assemble import assemble
from .report import write_report

__all__ = ["Cache", "Cell", "CellContext", "CellResult", "GridRun", "Kind", "Plan", "Settings", "assemble",
           "build_plan", "canonical_json", "data_sources", "full_settings", "quick_settings", "run_grid",
           "simulated_sources", "write_report"]
