"""The two progress bars of a grid run, on stderr: the whole grid, and the current cell.

The grid bar advances by each cell's estimated cost (:attr:`~lefo.reproduce.grid.Kind.cost_s`),
so its time remaining weighs a training cell more than a table cell; its label counts
cells. The cell bar follows the oldest running cell's own progress reports
(``ctx.progress(done, total)``), with that cell's time remaining. ``enabled=False`` (the
CLI's ``--quiet``) draws nothing.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from tqdm import tqdm

__all__ = ["GridProgress"]


class GridProgress:
    """Grid bar plus current-cell bar."""

    def __init__(self, n_cells: int, total_cost: float, done_cost: float, n_done: int,
                 enabled: bool = True) -> None:
        self.enabled = enabled
        self.n_cells = n_cells
        self.n_done = n_done
        self._current: str | None = None
        self._cell_started = 0.0
        if not enabled:
            self.grid = self.cell = None
            return
        fmt = "{desc}: {percentage:3.0f}%|{bar}| [{elapsed}<{remaining}]"
        self.grid = tqdm(total=max(total_cost, 1e-9), initial=done_cost, desc="grid", file=sys.stderr,
                         bar_format=fmt, position=0, dynamic_ncols=True, leave=True)
        self.cell = tqdm(total=1, desc="cell", file=sys.stderr, position=1, dynamic_ncols=True,
                         leave=False, bar_format="{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} "
                                                 "[{elapsed}<{remaining}]")
        self._postfix()

    def _postfix(self) -> None:
        if self.grid is not None:
            self.grid.set_description_str(f"grid {self.n_done}/{self.n_cells} cells", refresh=True)

    def cell_started(self, key: str, label: str) -> None:
        """Show ``label`` in the cell bar if no older cell is still running."""
        if self.cell is None or self._current is not None:
            return
        self._current = key
        self._cell_started = time.monotonic()
        self.cell.reset(total=1)
        self.cell.set_description_str(label[:48], refresh=True)

    def cell_progress(self, key: str, done: int, total: int, what: str = "") -> None:
        if self.cell is None or key != self._current or total <= 0:
            return
        done = min(done, total)
        if self.cell.total == total and self.cell.n == done:
            return
        self.cell.total = total
        self.cell.n = done
        self.cell.refresh()

    def poll_file(self, key: str, path: Path) -> None:
        """Read a worker's progress file for the current cell."""
        if key != self._current:
            return
        try:
            info = json.loads(path.read_text())
        except (OSError, ValueError):
            return
        self.cell_progress(key, int(info.get("done", 0)), int(info.get("total", 0)), str(info.get("what", "")))

    @property
    def current(self) -> str | None:
        return self._current

    def cell_finished(self, key: str, cost: float, running: dict[str, str]) -> None:
        """Advance the grid; hand the cell bar to the oldest still running cell (``{key: label}``)."""
        self.n_done += 1
        if self.grid is not None:
            self.grid.update(cost)
            self._postfix()
        if key == self._current:
            self._current = None
            for other, label in running.items():
                if other != key:
                    self.cell_started(other, label)
                    break

    def write(self, message: str) -> None:
        """A line above the bars (or plain on stderr when the bars are off)."""
        if self.grid is not None:
            tqdm.write(message, file=sys.stderr)

    def close(self) -> None:
        for bar in (self.cell, self.grid):
            if bar is not None:
                bar.close()
