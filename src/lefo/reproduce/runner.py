"""Run a grid of cells: cached, resumable, in parallel over local processes or on Ray.

:func:`run_grid` takes the cells the report needs (their dependencies are found by itself),
skips every cell whose result is already in ``OUT/cache`` and matches its digests
(:func:`cache_status`: a corrupt cell is recomputed with a warning, and so is every cell that
depends on one), and runs the rest as soon as their dependencies are finished:

- ``backend="local"``, ``jobs=1``: one after the other in this process;
- ``backend="local"``, ``jobs=N``: a ``ProcessPoolExecutor`` of N spawned workers, each with
  one thread per numeric library (``torch.set_num_threads(1)``);
- ``backend="ray"``: each cell a Ray task (``ray.remote``), scheduled by Ray on whatever
  cluster ``address`` names (``None``/``"local"``: a local instance; ``"auto"``: the running
  cluster). Results and files come back to this process and go into the same cache.

A failing cell is logged with its traceback in ``OUT/reproduce.log``, its dependents are
skipped, the others go on; the outcome lists all three. Ctrl-C or SIGTERM stops the workers
(terminated at once; each also dies on its own if this process is killed); the next run
resumes from what finished.
"""

from __future__ import annotations

import fcntl
import json
import logging
import multiprocessing
import os
import signal
import threading
import time
from collections.abc import Iterable
from concurrent.futures import FIRST_COMPLETED, Future, ProcessPoolExecutor, wait
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterator

from .._optional import require, require_extra
from ..errors import ConfigError
from .cache import Cache, CellResult
from .execute import init_worker, make_task, ray_payload, run_local_task, run_ray_task
from .grid import Cell, collect, topological_order
from .progress import GridProgress

__all__ = ["GridRun", "run_grid", "cache_status", "check_out", "BACKENDS"]

log = logging.getLogger(__name__)

BACKENDS = ("local", "ray")
LOG_NAME = "reproduce.log"
POLL_S = 0.25


@dataclass
class GridRun:
    """What a grid run did.

    Attributes:
        results: every finished cell (cached or computed now), by key.
        computed: keys computed in this run, in finishing order.
        cached: keys found finished in the cache.
        failed: key -> error message of cells that raised.
        skipped: keys not run because a dependency failed.
        cells: every cell of the grid, by key.
        wall_s: wall-clock seconds of the run.
    """

    results: dict[str, CellResult] = field(default_factory=dict)
    computed: list[str] = field(default_factory=list)
    cached: list[str] = field(default_factory=list)
    failed: dict[str, str] = field(default_factory=dict)
    skipped: list[str] = field(default_factory=list)
    cells: dict[str, Cell] = field(default_factory=dict)
    wall_s: float = 0.0

    def result(self, cell: Cell) -> CellResult | None:
        return self.results.get(cell.key)

    @property
    def ok(self) -> bool:
        return not self.failed and not self.skipped


def check_out(out: str | os.PathLike) -> Path:
    """``out`` as a Path if it is (or can become) the run's folder; a ConfigError says why not."""
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out}: is a file, not a folder; give a new folder or one from an earlier run")
    parent = next((p for p in (out, *out.parents) if p.exists()), None)
    if parent is not None and not parent.is_dir():
        raise ConfigError(f"--out {out}: {parent} is a file, so the folder cannot be made there")
    if parent is not None and not os.access(parent, os.W_OK | os.X_OK):
        raise ConfigError(f"--out {out}: {parent} is not writable; choose a folder you can write")
    return out


@contextmanager
def _lock(out: Path) -> Iterator[None]:
    check_out(out)
    try:
        out.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise ConfigError(f"--out {out}: cannot create the folder ({exc.strerror}); choose another path") from None
    fh = open(out / ".lock", "w")
    try:
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError as exc:
            raise ConfigError(f"{out}: another lefo reproduce is writing this folder; wait for it "
                              "or choose another --out") from exc
        yield
    finally:
        fh.close()


@contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """While the grid runs, SIGTERM stops it as Ctrl-C does (workers terminated, the lock released)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"stopped by signal {signal.Signals(signum).name}")

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


@contextmanager
def _log_file(path: Path) -> Iterator[None]:
    handler = logging.FileHandler(path, mode="a", encoding="utf-8")
    handler.setFormatter(logging.Formatter("%(asctime)s %(processName)s %(levelname)s %(name)s: %(message)s"))
    handler.setLevel(logging.INFO)
    logger = logging.getLogger("lefo")
    old_level = logger.level
    if logger.getEffectiveLevel() > logging.INFO:
        logger.setLevel(logging.INFO)
    logger.addHandler(handler)
    try:
        yield
    finally:
        logger.removeHandler(handler)
        logger.setLevel(old_level)
        handler.close()


class _Scheduler:
    """Bookkeeping shared by the backends: which cells are ready, finished, failed."""

    def __init__(self, cells: dict[str, Cell], cache: Cache, run: GridRun, bars: GridProgress,
                 log_path: Path) -> None:
        self.cells, self.cache, self.run, self.bars, self.log_path = cells, cache, run, bars, log_path
        self.pending = [k for k in topological_order(cells) if k not in run.results]
        self.running: dict[str, str] = {}  # key -> label, oldest first

    def ready(self) -> list[Cell]:
        """Pending cells whose dependencies are all finished (failed ones' dependents are skipped)."""
        out, keep = [], []
        bad = set(self.run.failed) | set(self.run.skipped)
        for key in self.pending:
            deps = [d.key for d in self.cells[key].deps.values()]
            if any(d in bad for d in deps):
                self.run.skipped.append(key)
                bad.add(key)
                log.warning("cell %s skipped: a dependency failed", self.cells[key].label)
            elif all(d in self.run.results for d in deps):
                out.append(self.cells[key])
            else:
                keep.append(key)
        self.pending = keep
        return out

    def task(self, cell: Cell) -> str:
        return make_task(cell, self.cache, self.cache.progress_file(cell), self.log_path)

    def started(self, cell: Cell) -> None:
        self.running[cell.key] = cell.label
        self.bars.cell_started(cell.key, cell.label)

    def finished(self, key: str, reply: dict[str, Any]) -> None:
        cell = self.cells[key]
        if "error" in reply:
            self.run.failed[key] = reply["error"]
            log.error("cell %s (%s/%s) failed: %s\n%s", cell.label, cell.kind.name, key, reply["error"],
                      reply.get("traceback", ""))
            self.bars.write(f"cell {cell.label} failed: {reply['error']}")
        else:
            self.run.results[key] = self.cache.load(cell)
            self.run.computed.append(key)
        self.cache.progress_file(cell).unlink(missing_ok=True)
        self.bars.cell_finished(key, cell.kind.cost_s, self.running)
        self.running.pop(key, None)

    def poll(self) -> None:
        current = self.bars.current
        if current is not None:
            self.bars.poll_file(current, self.cache.progress_file(self.cells[current]))

    @property
    def busy(self) -> bool:
        return bool(self.pending or self.running)


def _run_serial(s: _Scheduler) -> None:
    while s.busy:
        ready = s.ready()
        if not ready:
            break
        for cell in ready:
            s.started(cell)

            def sink(done: int, total: int, what: str, key: str = cell.key) -> None:
                s.bars.cell_progress(key, done, total, what)

            s.finished(cell.key, json.loads(run_local_task(s.task(cell), sink=sink)))


def _run_pool(s: _Scheduler, jobs: int) -> None:
    ctx = multiprocessing.get_context("spawn")
    pool = ProcessPoolExecutor(max_workers=jobs, mp_context=ctx, initializer=init_worker,
                               initargs=(str(s.log_path), logging.INFO, os.getpid()))
    futures: dict[Future, str] = {}
    queue: list[Cell] = []
    try:
        while s.busy or queue:
            queue.extend(s.ready())
            while queue and len(futures) < jobs:
                cell = queue.pop(0)
                futures[pool.submit(run_local_task, s.task(cell))] = cell.key
                s.started(cell)
            if not futures:
                break
            done, _ = wait(futures, timeout=POLL_S, return_when=FIRST_COMPLETED)
            for fut in done:
                key = futures.pop(fut)
                try:
                    reply = json.loads(fut.result())
                except Exception as exc:  # a worker died (killed, out of memory)
                    reply = {"error": f"worker process failed: {type(exc).__name__}: {exc}"}
                s.finished(key, reply)
            s.poll()
    except BaseException:
        # Python 3.11 has no public way to stop running workers (3.14: terminate_workers()); without
        # this, exiting would wait for every running cell to finish
        for proc in list(getattr(pool, "_processes", {}).values()):
            proc.terminate()
        pool.shutdown(wait=False, cancel_futures=True)
        raise
    pool.shutdown(wait=True)


def _run_ray(s: _Scheduler, address: str | None) -> None:
    # Ray is the optional extra lefo[ray] (about 250 MB): imported only when this backend runs
    ray = require("ray", "the Ray backend (lefo reproduce --backend ray)")

    started_here = False
    if not ray.is_initialized():
        ray.init(address=None if address in (None, "local") else address, include_dashboard=False,
                 log_to_driver=False, configure_logging=False)
        started_here = True
    remote = ray.remote(num_cpus=1)(run_ray_task)
    refs: dict[Any, str] = {}
    try:
        while s.busy:
            for cell in s.ready():
                inputs = {name: ray_payload(s.run.results[dep.key]) for name, dep in cell.deps.items()}
                refs[remote.remote(s.task(cell), inputs)] = cell.key
                s.started(cell)
            if not refs:
                break
            done, _ = ray.wait(list(refs), num_returns=1, timeout=POLL_S)
            for ref in done:
                key = refs.pop(ref)
                try:
                    reply = ray.get(ref)
                except Exception as exc:  # the task or its worker died
                    reply = {"error": f"Ray task failed: {type(exc).__name__}: {exc}"}
                if "error" not in reply:
                    s.cache.store_files(s.cells[key], reply["files"], reply["result"], reply["meta"])
                s.finished(key, reply)
            s.poll()
    finally:
        for ref in refs:
            ray.cancel(ref, force=True)
        if started_here:
            ray.shutdown()


def cache_status(grid: dict[str, Cell], cache: Cache) -> dict[str, str | None]:
    """For every cell (by key), why it must be computed, or None when its cached copy is served.

    Reasons: not computed yet; its cached copy is corrupt (which file, see
    :meth:`Cache.check`); or a cell it depends on is recomputed (its inputs may change).
    """
    status: dict[str, str | None] = {}
    for key in topological_order(grid):
        cell = grid[key]
        reason = cache.check(cell)
        if reason is None:
            redo = [dep for dep in cell.deps.values() if status[dep.key] is not None]
            if redo:
                reason = f"depends on {redo[0].label}, which is recomputed"
        status[key] = reason
    return status


def run_grid(cells: Iterable[Cell], out: str | os.PathLike, *, jobs: int = 1, backend: str = "local",
             address: str | None = None, progress: bool = True) -> GridRun:
    """Run every cell (and its dependencies) not yet in ``OUT/cache``; returns the outcome.

    Args:
        cells: the cells wanted; dependencies are added automatically.
        out: the output folder; results go to ``out/cache``, the log to ``out/reproduce.log``.
        jobs: local worker processes (``backend="local"``).
        backend: ``"local"`` or ``"ray"``.
        address: Ray cluster address (``None`` or ``"local"`` starts a local instance).
        progress: draw the grid and cell bars on stderr.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"backend must be one of {BACKENDS}; got {backend!r}")
    if backend == "ray":  # before anything is read or locked
        require_extra("ray", "the Ray backend (lefo reproduce --backend ray)")
    if not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"jobs must be an integer >= 1; got {jobs!r}")
    out = Path(out)
    t0 = time.perf_counter()
    grid = collect(cells)
    run = GridRun(cells=grid)
    cache = Cache(out / "cache")
    with _lock(out), _log_file(out / LOG_NAME), _sigterm_interrupts():
        removed = cache.clean_temporaries()
        if removed:
            log.info("removed %d unfinished cell folder(s) of an interrupted run", removed)
        for key, reason in cache_status(grid, cache).items():
            cell = grid[key]
            if reason is None:
                run.results[key] = cache.load(cell)
                run.cached.append(key)
            elif cache.is_done(cell):  # finished once, but not to be served: corrupt or stale inputs
                log.warning("cell %s (%s/%s) is recomputed: %s", cell.label, cell.kind.name, key, reason)
                cache.discard(cell)
        todo = [c for k, c in grid.items() if k not in run.results]
        log.info("grid: %d cells, %d cached, %d to compute (backend %s, jobs %d)",
                 len(grid), len(run.cached), len(todo), backend, jobs)
        bars = GridProgress(len(grid), sum(c.kind.cost_s for c in grid.values()),
                            sum(grid[k].kind.cost_s for k in run.cached), len(run.cached), enabled=progress)
        sched = _Scheduler(grid, cache, run, bars, out / LOG_NAME)
        try:
            if backend == "ray":
                _run_ray(sched, address)
            elif jobs == 1 or len(todo) <= 1:
                _run_serial(sched)
            else:
                _run_pool(sched, min(jobs, len(todo)))
        finally:
            bars.close()
        run.skipped.extend(k for k in sched.pending if k not in run.skipped)
        run.wall_s = time.perf_counter() - t0
        log.info("grid finished in %.1f s: %d computed, %d cached, %d failed, %d skipped",
                 run.wall_s, len(run.computed), len(run.cached), len(run.failed), len(run.skipped))
    return run
