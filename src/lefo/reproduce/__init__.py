"""``lefo reproduce``: the paper's experiments as a cached, resumable grid, and their report.

- :mod:`~lefo.reproduce.grid`: cells (kind + parameters + dependencies) and their hash;
- :mod:`~lefo.reproduce.cache`: the on-disk cache ``OUT/cache/<kind>/<key>/``;
- :mod:`~lefo.reproduce.execute`: running one cell (in process, worker process, Ray task);
- :mod:`~lefo.reproduce.runner`: :func:`run_grid` over local processes or Ray;
- :mod:`~lefo.reproduce.progress`: the grid and cell progress bars.
"""

from __future__ import annotations

from .cache import Cache, CellResult
from .execute import CellContext
from .grid import Cell, Kind, canonical_json
from .runner import GridRun, run_grid

__all__ = ["Cache", "Cell", "CellContext", "CellResult", "GridRun", "Kind", "canonical_json", "run_grid"]
