"""The concealment sweep: loss rate × mean burst × source × seed × transport, every method.

Each point of the grid (a :class:`SweepCell`) runs every method once, through a runner
``runner(cell, method) -> LoopRun``: the closed loop of the simulator for a simulated dataset
(each receiver conceals with the method; same intent, seeds and loss schedule for every
method, so hold's run is the baseline of the same setting), or the replay with the
information boundary for a recorded trace. The yardsticks (:mod:`lefo.conceal.yardsticks`)
of every run become rows:

- ``rows``: one per (cell, method, receiving side): RMSE per group on the concealed rows and
  on all scored rows, their ratios to hold's in the same cell, JND fractions (and hold's),
  the accuracy over varying features (and hold's);
- ``loops`` (closed loop only): one per (cell, method): the force the operator felt against
  the loss-free run, the robot's tracking error, the passivity observer at each port, and the
  transport's counters;
- ``trials`` (a recording joined from trials): one per (cell, method, receiving side, trial):
  RMSE per group on that trial's concealed rows and its ratio to hold's on the same trial;
- ``horizon``: the error-against-horizon curves, pooled per (side, method, rate, burst,
  transport) over sources and seeds: Σ squared error and rows at each k = 1 … 200.

The cells of one source run in one worker process (``jobs`` of them, one BLAS thread each), so
each method is fitted once per source; the result is the same whatever ``jobs`` is (each cell is
seeded by its own fields, and rows come back in grid order).
"""

from __future__ import annotations

import dataclasses
import logging
import math
import multiprocessing
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any, Callable, Iterable, Sequence

import numpy as np
from threadpoolctl import threadpool_limits

from ..errors import ConfigError
from ..features import GROUPS, SIDES
from .run import MODES, LoopRun
from .yardsticks import MAX_K, JndConfig, LoopYardsticks, ratio_to_hold, yardsticks

__all__ = ["SweepCell", "SweepConfig", "SweepResult", "Runner", "sweep_cells", "run_cell", "run_sweep", "merge",
           "DEFAULT_RATES", "DEFAULT_BURSTS", "BASELINE", "method_parts"]

log = logging.getLogger(__name__)

DEFAULT_RATES: tuple[float, ...] = (0.01, 0.05, 0.10, 0.20)
DEFAULT_BURSTS: tuple[float, ...] = (1.0, 5.0, 20.0)
#: The method every ratio is taken against.
BASELINE = "hold"
_GROUPS = tuple(GROUPS)


def method_parts(method: str) -> dict[str, str]:
    """A sweep method: one registered name for both receivers, or ``"HUMAN/ROBOT"`` (e.g.
    ``contact/reach``: the human receiver conceals with ``contact``, the robot's with ``reach``)."""
    parts = method.split("/")
    if len(parts) == 1:
        return {side: method for side in SIDES}
    if len(parts) != 2 or not all(parts):
        raise ConfigError(f"sweep method {method!r}: expected NAME or HUMAN_NAME/ROBOT_NAME")
    return dict(zip(SIDES, parts))


@dataclass(frozen=True)
class SweepCell:
    """One point of the grid; every method runs on it with the same losses."""

    mode: str              # "closed-loop" (source = a dataset name) or "replay" (source = a trace file)
    source: str
    seed: int              # simulation and channel seed of this cell
    rate: float            # packet loss rate, a fraction
    burst: float           # mean loss-burst length (packets): 1 = Bernoulli, > 1 Gilbert–Elliott
    transport: str         # the deadband transport scheme (issue 15)
    methods: tuple[str, ...]
    duration_s: float | None = None  # simulated seconds (None: the dataset's own length)
    guard: float | None = 0.5  # concealments' changes clipped to the training changes widened by this × their range
    mapping: str | None = None  # replay: the mapping file the recording is read through (lefo.io.mapping)


Runner = Callable[[SweepCell, str], LoopRun]


@dataclass(frozen=True)
class SweepConfig:
    """The grid. ``methods`` must include :data:`BASELINE` (added first when missing)."""

    mode: str
    sources: tuple[str, ...]
    methods: tuple[str, ...]
    rates: tuple[float, ...] = DEFAULT_RATES
    bursts: tuple[float, ...] = DEFAULT_BURSTS
    seeds: tuple[int, ...] = tuple(range(10))
    transports: tuple[str, ...] = ("default",)
    duration_s: float | None = None
    guard: float | None = 0.5
    mapping: str | None = None
    jnd: JndConfig = JndConfig()

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise ConfigError(f"SweepConfig.mode must be one of {MODES}; got {self.mode!r}")
        for name in ("sources", "methods", "rates", "bursts", "seeds", "transports"):
            if not tuple(getattr(self, name)):
                raise ConfigError(f"SweepConfig.{name} is empty; the sweep needs at least one")
            object.__setattr__(self, name, tuple(getattr(self, name)))
        for r in self.rates:
            if not (0.0 <= float(r) < 1.0):
                raise ConfigError(f"loss rate {r!r} is not a fraction in [0, 1) (10 % is 0.10)")
        for b in self.bursts:
            if not (float(b) >= 1.0):
                raise ConfigError(f"mean burst {b!r} must be >= 1 packet (1 = Bernoulli loss)")
        if len(set(self.methods)) != len(self.methods):
            raise ConfigError(f"SweepConfig.methods names a method twice: {self.methods}")
        if BASELINE not in self.methods:
            object.__setattr__(self, "methods", (BASELINE, *self.methods))
        if self.guard is not None and not (self.guard >= 0):
            raise ConfigError(f"SweepConfig.guard must be >= 0 (a fraction of the training changes' range) or None; "
                              f"got {self.guard!r}")
        if self.duration_s is not None and not (self.duration_s > 0):
            raise ConfigError(f"SweepConfig.duration_s must be > 0 s or None; got {self.duration_s!r}")

    def to_json(self) -> dict[str, Any]:
        d = asdict(self)
        d["jnd"] = self.jnd.to_json()
        return d


def sweep_cells(config: SweepConfig) -> list[SweepCell]:
    """Every cell of the grid, in report order (source, seed, transport, rate, burst)."""
    return [SweepCell(config.mode, src, int(seed), float(rate), float(burst), tr, config.methods, config.duration_s,
                      config.guard, config.mapping)
            for src in config.sources for seed in config.seeds for tr in config.transports
            for rate in config.rates for burst in config.bursts]


def _key(cell: SweepCell) -> dict[str, Any]:
    return {"source": cell.source, "seed": cell.seed, "transport": cell.transport, "rate": cell.rate,
            "burst": cell.burst}


def _side_rows(cell: SweepCell, ys: dict[str, LoopYardsticks]) -> list[dict[str, Any]]:
    rows = []
    for method, y in ys.items():
        for rec in y.receivers:
            hold = ys[BASELINE].receiver(rec.side)
            row: dict[str, Any] = {**_key(cell), "method": method, "side": rec.side, "kernel": rec.method,
                                   "rows_scored": rec.rows_scored, "rows_concealed": rec.rows_concealed}
            for g in _GROUPS:
                row[f"rmse_{g}"] = rec.rmse_concealed[g]
                row[f"rmse_all_{g}"] = rec.rmse_all[g]
                row[f"ratio_{g}"] = ratio_to_hold(rec.rmse_concealed[g], hold.rmse_concealed[g])
                row[f"ratio_all_{g}"] = ratio_to_hold(rec.rmse_all[g], hold.rmse_all[g])
                row[f"jnd_{g}"] = rec.jnd_fraction[g]
                row[f"jnd_hold_{g}"] = hold.jnd_fraction[g]
            row["accuracy"] = rec.accuracy_concealed
            row["accuracy_hold"] = hold.accuracy_concealed
            row["accuracy_all"] = rec.accuracy_all
            row["constant_features"] = ",".join(rec.constant_features)
            rows.append(row)
    return rows


def _trial_rows(cell: SweepCell, ys: dict[str, LoopYardsticks]) -> list[dict[str, Any]]:
    rows = []
    for method, y in ys.items():
        for rec in y.receivers:
            hold = ys[BASELINE].receiver(rec.side)
            for t, h in zip(rec.trials, hold.trials):
                row: dict[str, Any] = {**_key(cell), "method": method, "side": rec.side, "trial": t.trial,
                                       "trial_start": t.start, "trial_rows": t.stop - t.start,
                                       "rows_concealed": t.rows_concealed}
                for g in _GROUPS:
                    row[f"rmse_{g}"] = t.rmse[g]
                    row[f"ratio_{g}"] = ratio_to_hold(t.rmse[g], h.rmse[g])
                rows.append(row)
    return rows


def _flat(prefix: str, d: Any, out: dict[str, Any]) -> None:
    """Numbers and flags of a nested transport dict as ``prefix.key`` columns."""
    if isinstance(d, dict):
        for k, v in d.items():
            _flat(f"{prefix}.{k}" if prefix else str(k), v, out)
    elif isinstance(d, (bool, np.bool_)):
        out[prefix] = bool(d)
    elif isinstance(d, (int, float, np.integer, np.floating)):
        out[prefix] = float(d) if isinstance(d, (float, np.floating)) else int(d)
    elif isinstance(d, str):
        out[prefix] = d


def _loop_rows(cell: SweepCell, ys: dict[str, LoopYardsticks], runs: dict[str, LoopRun]) -> list[dict[str, Any]]:
    rows = []
    hold = ys[BASELINE].closed_loop
    for method, y in ys.items():
        c = y.closed_loop
        if c is None:
            continue
        row: dict[str, Any] = {**_key(cell), "method": method, "felt_force_rmse_n": c.felt_force_rmse_n,
                               "felt_force_max_n": c.felt_force_max_n,
                               "felt_force_ratio": ratio_to_hold(c.felt_force_rmse_n, hold.felt_force_rmse_n),
                               "tracking_rmse_m": c.tracking_rmse_m,
                               "reference_tracking_rmse_m": c.reference_tracking_rmse_m, "active": c.active}
        for side, p in c.ports.items():
            row[f"generated_{side}_j"] = p.generated_j
            row[f"reference_generated_{side}_j"] = p.reference_generated_j
            row[f"final_{side}_j"] = p.final_j
            row[f"active_{side}"] = p.active
        _flat("transport", runs[method].transport, row)
        rows.append(row)
    return rows


def _horizon(cell: SweepCell, ys: dict[str, LoopYardsticks]) -> dict[tuple, tuple[np.ndarray, np.ndarray]]:
    """(side, method, rate, burst, transport) → (Σ squared error (MAX_K, 3), rows (MAX_K,))."""
    out = {}
    for method, y in ys.items():
        for rec in y.receivers:
            count = rec.horizon_count.astype(np.float64)
            sq = np.where(count[:, None] > 0, rec.horizon_rmse, 0.0) ** 2 * count[:, None]
            out[(rec.side, method, cell.rate, cell.burst, cell.transport)] = (sq, rec.horizon_count.copy())
    return out


def run_cell(cell: SweepCell, runner: Runner, jnd: JndConfig = JndConfig()) -> dict[str, Any]:
    """Every method on one cell: side rows, loop rows, trial rows and the horizon sums."""
    runs: dict[str, LoopRun] = {}
    ys: dict[str, LoopYardsticks] = {}
    for method in cell.methods:
        run = runner(cell, method)
        if run.mode != cell.mode:
            raise ConfigError(f"the runner returned a {run.mode!r} run for a {cell.mode!r} sweep cell")
        runs[method] = run
        ys[method] = yardsticks(run, jnd)
    return {"rows": _side_rows(cell, ys), "loops": _loop_rows(cell, ys, runs), "trials": _trial_rows(cell, ys),
            "horizon": _horizon(cell, ys)}


@dataclass(frozen=True, eq=False)
class SweepResult:
    """Everything the sweep measured (see the module docstring); tables in :mod:`.sweep_tables`."""

    config: SweepConfig
    rows: list[dict[str, Any]]
    loops: list[dict[str, Any]]
    horizon_sq: dict[tuple, np.ndarray] = field(repr=False)
    horizon_count: dict[tuple, np.ndarray] = field(repr=False)
    wall_s: float = math.nan
    jobs: int = 1
    trials: list[dict[str, Any]] = field(default_factory=list)

    def horizon_rmse(self, side: str, method: str, rate: float, burst: float, transport: str) -> tuple[np.ndarray, np.ndarray]:
        """Pooled RMSE (MAX_K, 3) per group at each k (NaN where no row), and the rows (MAX_K,)."""
        key = (side, method, float(rate), float(burst), transport)
        if key not in self.horizon_sq:
            return np.full((MAX_K, len(_GROUPS)), np.nan), np.zeros(MAX_K, dtype=np.int64)
        sq, count = self.horizon_sq[key], self.horizon_count[key]
        with np.errstate(invalid="ignore", divide="ignore"):
            rmse = np.where(count[:, None] > 0, np.sqrt(sq / np.maximum(count, 1)[:, None]), np.nan)
        return rmse, count


def _source_task(args: tuple[list[SweepCell], Runner, JndConfig]) -> list[dict[str, Any]]:
    """Every cell of one source, in order, on one thread (a worker fits each method of a source once)."""
    cells, runner, jnd = args
    with threadpool_limits(1):  # one BLAS thread per worker: oversubscribed fits ran 5-15x slower
        return [run_cell(c, runner, jnd) for c in cells]


def _merge(results: Iterable[dict[str, Any]]) -> tuple[list, list, list, dict, dict]:
    rows, loops, trials, hsq, hcount = [], [], [], {}, {}
    for res in results:
        rows += res["rows"]
        loops += res["loops"]
        trials += res.get("trials", [])
        for key, (sq, count) in res["horizon"].items():
            if key in hsq:
                hsq[key] = hsq[key] + sq
                hcount[key] = hcount[key] + count
            else:
                hsq[key], hcount[key] = sq, count
    return rows, loops, trials, hsq, hcount


def run_sweep(config: SweepConfig, runner: Runner, jobs: int = 1,
              progress: Callable[[int, int, SweepCell], None] | None = None) -> SweepResult:
    """Run every cell of ``config`` with ``runner`` in ``jobs`` processes (1: in this process).

    ``runner`` must be a module-level function (it is sent to the worker processes).
    """
    if not isinstance(jobs, int) or isinstance(jobs, bool) or jobs < 1:
        raise ConfigError(f"jobs must be a whole number >= 1 (worker processes); got {jobs!r}")
    cells = sweep_cells(config)
    start = time.perf_counter()
    by_source: dict[str, list[SweepCell]] = {}
    for c in cells:
        by_source.setdefault(c.source, []).append(c)
    tasks = [(group, runner, config.jnd) for group in by_source.values()]
    results: list[dict[str, Any]] = []
    done = 0

    def collect(part: list[dict[str, Any]], group: list[SweepCell]) -> None:
        nonlocal done
        results.extend(part)
        done += len(group)
        if progress is not None:
            progress(done, len(cells), group[-1])

    if jobs == 1:
        for t in tasks:
            collect(_source_task(t), t[0])
    else:
        # spawn: a worker starts clean (no copied numba / thread state); map keeps the grid order
        with ProcessPoolExecutor(max_workers=min(jobs, len(tasks)),
                                 mp_context=multiprocessing.get_context("spawn")) as pool:
            for t, part in zip(tasks, pool.map(_source_task, tasks, chunksize=1)):
                collect(part, t[0])
    rows, loops, trials, hsq, hcount = _merge(results)
    wall = time.perf_counter() - start
    log.info("concealment sweep: %d cells × %d methods in %.1f s (%d jobs)", len(cells), len(config.methods), wall, jobs)
    return SweepResult(config=config, rows=rows, loops=loops, horizon_sq=hsq, horizon_count=hcount,
                       wall_s=wall, jobs=jobs, trials=trials)


def merge(results: Sequence[SweepResult]) -> SweepResult:
    """Sweeps of the same grid over different sources as one (sources and methods joined in order,
    horizon sums pooled, wall times added)."""
    if not results:
        raise ConfigError("merge needs at least one sweep result")
    first = results[0].config
    for r in results[1:]:
        c = r.config
        if (c.mode, c.rates, c.bursts, c.seeds, c.transports) != (first.mode, first.rates, first.bursts, first.seeds,
                                                                   first.transports):
            raise ConfigError("the sweeps to merge differ in mode, rates, bursts, seeds or transports")
    sources = tuple(dict.fromkeys(s for r in results for s in r.config.sources))
    methods = tuple(dict.fromkeys(m for r in results for m in r.config.methods))
    config = dataclasses.replace(first, sources=sources, methods=methods)
    parts = [{"rows": r.rows, "loops": r.loops, "trials": r.trials,
              "horizon": {k: (r.horizon_sq[k], r.horizon_count[k]) for k in r.horizon_sq}} for r in results]
    rows, loops, trials, hsq, hcount = _merge(parts)
    return SweepResult(config=config, rows=rows, loops=loops, horizon_sq=hsq, horizon_count=hcount,
                       wall_s=float(sum(r.wall_s for r in results)), jobs=max(r.jobs for r in results), trials=trials)
