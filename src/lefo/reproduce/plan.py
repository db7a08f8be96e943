"""What ``lefo reproduce`` runs: the settings of a full or quick run, and the grid of cells.

The grid, per dataset (simulated with fixed seeds, or read from ``--data``):

- ``dataset``: the trace;
- ``train`` × runs × the trained methods (lefo, mse): both players trained (run r uses seed ``seed + r``);
- ``evaluate`` per trained pair: metrics on the chronological test part;
- ``baseline`` × the registry's other methods (hold, extrapolation, kalman, var): built with
  the training config's window, fitted on the training part, same metrics;
- ``inference``: per-prediction time of run 0's networks (lean path and PyTorch eager);
- ``bound``: the Taylor bound checked along the trace (Fig. 3);
- ``conceal``: concealment through a lossy channel at every loss rate × mean burst;

and once, on ``drag_max_stiffness_y`` (the paper's dataset for Figs. 3–4): ``bound_sweep``
× training settings (Fig. 4), and the concealment stretch plot.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from .. import registry
from ..bound.sweep import default_settings
from ..errors import ConfigError
from ..windows import WindowSpec
from .grid import Cell, Kind
from .published import DATASETS

__all__ = ["Settings", "Plan", "KINDS", "build_plan", "quick_settings", "full_settings", "SWEEP_DATASET"]

_C = "lefo.reproduce.cells"
_A = "lefo.reproduce.analysis"
#: Every kind of cell; ``cost_s``: single-thread seconds of one --quick cell as measured on the
#: 2-core development machine (the progress bar's and --dry-run's time estimates; not in the key).
KINDS = {
    "dataset": Kind("dataset", f"{_C}:dataset_cell", version=2, cost_s=2.0),
    "train": Kind("train", f"{_C}:train_cell", version=1, cost_s=6.0),
    "evaluate": Kind("evaluate", f"{_C}:evaluate_cell", version=3, cost_s=0.5),
    "baseline": Kind("baseline", f"{_C}:baseline_cell", version=3, cost_s=4.0),
    "inference": Kind("inference", f"{_C}:inference_cell", version=1, cost_s=3.0),
    "bound": Kind("bound", f"{_A}:bound_cell", version=1, cost_s=15.0),
    "bound_sweep": Kind("bound_sweep", f"{_A}:sweep_cell", version=1, cost_s=8.0),
    "conceal": Kind("conceal", f"{_A}:conceal_cell", version=2, cost_s=15.0),
}

FULL_TRAIN_COST_S = 30.0
SWEEP_DATASET = "drag_max_stiffness_y"
#: Fig. 4 points of --quick (each factor still varied: dropout, decay, learning rate, batch).
QUICK_SWEEP = ("paper: dropout, lr 0.01, batch 32", "no dropout", "lr decay 0.7", "lr decay 0.5", "lr 0.003",
               "lr 0.03", "batch 16", "batch 64")


def _default_sweep(epochs: int = 3) -> tuple[dict[str, Any], ...]:
    """Fig. 4's settings, the bound part's own list (:func:`lefo.bound.sweep.default_settings`):
    dropout on/off, learning-rate decay on/off and values, initial learning rates, batch sizes."""
    return tuple(dataclasses.asdict(s) for s in default_settings(epochs))


#: Most trainings per method and dataset (the paper: 10; each is minutes of compute).
MAX_RUNS = 1000


@dataclass(frozen=True)
class Settings:
    """Sizes of a reproduce run (every field is part of the cells' parameters it touches).

    Attributes:
        runs: independent trainings per method and dataset (the paper: 10).
        quick: the short mode (recorded in the report).
        datasets: dataset names (simulated) or the names found under ``data``.
        data: ``--data`` folder, or ``None`` for the simulator.
        seed: base seed: simulation seed, and run r trains with ``seed + r``.
        duration_s: simulated length (s), ``None`` for each scenario's default (8–12 s).
        train: :class:`~lefo.model.train.TrainConfig` overrides for every training.
        methods: the :mod:`lefo.registry` methods compared (``--methods``): the trained ones
            (lefo, mse) get ``train`` cells, the others ``baseline`` cells.
        bound: options of the bound verification: ``segment`` (samples), ``updates`` (optimiser
            steps per segment), ``steps`` (checked update steps per dataset) and ``steps_fig3``
            (on the Fig. 3 dataset); ``None``: every segment of the untrained 30 %.
        sweep: Fig. 4's training settings (:class:`lefo.bound.sweep.SweepSetting` fields each).
        sweep_segment: samples per segment of the sweep's two-segment trainings.
        conceal_losses / conceal_bursts: the concealment sweep's loss rates and mean bursts.
        conceal_methods: methods compared in concealment (None: every registered method that conceals
            in a running system).
        inference_repeats: timed predictions per side for Table 1.
    """

    runs: int = 10
    quick: bool = False
    datasets: tuple[str, ...] = DATASETS
    data: str | None = None
    seed: int = 0
    duration_s: float | None = None
    train: dict[str, Any] = field(default_factory=dict)
    methods: tuple[str, ...] = field(default_factory=registry.one_step_names)
    bound: dict[str, Any] = field(default_factory=lambda: {"segment": 250, "steps": None, "steps_fig3": None,
                                                            "updates": 10})
    sweep: tuple[dict[str, Any], ...] = field(default_factory=_default_sweep)
    sweep_segment: int = 2000
    conceal_losses: tuple[float, ...] = (0.01, 0.05, 0.10, 0.20)
    conceal_bursts: tuple[float, ...] = (1.0, 5.0, 20.0)
    conceal_methods: tuple[str, ...] | None = None
    inference_repeats: int = 3000

    def __post_init__(self) -> None:
        if not isinstance(self.runs, int) or not 1 <= self.runs <= MAX_RUNS:
            raise ConfigError(f"--runs must be an integer in [1, {MAX_RUNS}] (the paper: 10); got {self.runs!r}")
        if not self.datasets:
            raise ConfigError("no datasets to run (check --data or --datasets)")
        object.__setattr__(self, "methods", registry.parse_methods(self.methods, default=registry.one_step_names()))
        if "lefo" not in self.methods:
            raise ConfigError("--methods must include lefo: the inference, bound and concealment cells use its "
                              f"networks; got {' '.join(self.methods)}")

    @property
    def trained(self) -> tuple[str, ...]:
        """The methods trained by ``train`` cells (they need a checkpoint)."""
        return tuple(m for m in self.methods if registry.get(m).needs_checkpoint)

    @property
    def baselines(self) -> tuple[str, ...]:
        """The methods fitted by ``baseline`` cells."""
        return tuple(m for m in self.methods if not registry.get(m).needs_checkpoint)

    @property
    def window(self) -> int:
        """The window of every method (the training config's, :class:`~lefo.model.config.TrainConfig`)."""
        return int(self.train.get("window", WindowSpec("human").window))

    @property
    def leader_sees_next(self) -> bool:
        return bool(self.train.get("leader_sees_next", True))

    def replace(self, **changes: Any) -> "Settings":
        return dataclasses.replace(self, **changes)


def _quick_sweep() -> tuple[dict[str, Any], ...]:
    """The named quick points of the bound part's list (its first eight if it renamed them)."""
    every = _default_sweep()
    picked = tuple(p for p in every if p["name"] in QUICK_SWEEP)
    return picked if len(picked) == len(QUICK_SWEEP) else every[:len(QUICK_SWEEP)]


def full_settings(**changes: Any) -> Settings:
    """The paper's run: 10 runs, the default training of :class:`~lefo.model.train.TrainConfig`."""
    return Settings(**changes)


def quick_settings(**changes: Any) -> Settings:
    """The README's main job: a few runs and short trainings, all datasets, all figures (< 10 min)."""
    base = dict(
        runs=3, quick=True,
        train={"max_iterations": 3, "max_steps_per_epoch": 120, "eval_samples": 1500},
        bound={"segment": 250, "steps": 3, "steps_fig3": 8, "updates": 10},
        sweep=_quick_sweep(),
        sweep_segment=1000,
        inference_repeats=2000,
        # the best concealer per side and the linear one (hold is every table's baseline); all of
        # them (contact, reach, VAR, …) fit per dataset for minutes: `lefo conceal-sweep` has them
        conceal_methods=("ridge-direct", "mirror/reach"),
    )
    base.update(changes)
    return Settings(**base)


@dataclass
class Plan:
    """The cells of a run, by role, each with the labels the report needs (``meta``)."""

    settings: Settings
    datasets: dict[str, Cell] = field(default_factory=dict)
    trains: list[tuple[dict[str, Any], Cell]] = field(default_factory=list)
    evals: list[tuple[dict[str, Any], Cell]] = field(default_factory=list)
    baselines: list[tuple[dict[str, Any], Cell]] = field(default_factory=list)
    inference: list[tuple[dict[str, Any], Cell]] = field(default_factory=list)
    bound: list[tuple[dict[str, Any], Cell]] = field(default_factory=list)
    sweep: list[tuple[dict[str, Any], Cell]] = field(default_factory=list)
    conceal: list[tuple[dict[str, Any], Cell]] = field(default_factory=list)

    def cells(self) -> list[Cell]:
        """Every wanted cell, the expensive ones first (so parallel workers stay busy)."""
        groups = [self.trains, self.sweep, self.bound, self.evals, self.baselines, self.inference, self.conceal]
        return list(self.datasets.values()) + [c for g in groups for _, c in g]


def build_plan(settings: Settings, sources: dict[str, dict[str, Any]]) -> Plan:
    """The grid for ``settings``; ``sources`` maps dataset name to its ``dataset`` cell parameters."""
    k = dict(KINDS)
    if not settings.quick:  # a full training (TrainConfig defaults) measured about 30 s per pair here
        k["train"] = dataclasses.replace(KINDS["train"], cost_s=FULL_TRAIN_COST_S)
    plan = Plan(settings)
    s = settings
    for name in s.datasets:
        data = Cell(k["dataset"], sources[name], label=f"{name}: data")
        plan.datasets[name] = data
        first: dict[str, Cell] = {}
        for method in s.trained:
            for run in range(s.runs):
                meta = {"dataset": name, "method": method, "run": run}
                train = Cell(k["train"], {"method": method, "seed": s.seed + run, "config": s.train},
                             deps={"data": data}, label=f"{name}: train {method} run {run}")
                plan.trains.append((meta, train))
                ev = Cell(k["evaluate"], {"horizon": 1}, deps={"data": data, "model": train},
                          label=f"{name}: evaluate {method} run {run}")
                plan.evals.append((meta, ev))
                if run == 0:
                    first[method] = train
        for method in s.baselines:
            plan.baselines.append(({"dataset": name, "method": method},
                                   Cell(k["baseline"], {"method": method, "horizon": 1, "window": s.window,
                                                        "leader_sees_next": s.leader_sees_next},
                                        deps={"data": data},
                                        label=f"{name}: baseline {method}")))
        plan.inference.append(({"dataset": name}, Cell(k["inference"], {"repeats": s.inference_repeats},
                                                       deps={"data": data, "model": first["lefo"]},
                                                       label=f"{name}: inference time")))
        bound = {"segment": s.bound["segment"], "updates": s.bound["updates"], "seed": s.seed,
                 "steps": s.bound["steps_fig3"] if name == _stretch_dataset(s) else s.bound["steps"]}
        plan.bound.append(({"dataset": name}, Cell(k["bound"], bound,
                                                   deps={"data": data, "model": first["lefo"]},
                                                   label=f"{name}: bound verification")))
        plan.conceal.append(({"dataset": name}, Cell(
            k["conceal"], {"losses": list(s.conceal_losses), "bursts": list(s.conceal_bursts),
                           "methods": None if s.conceal_methods is None else list(s.conceal_methods), "seeds": list(range(s.seed, s.seed + s.runs)),
                           "source": sources[name]},
            deps={"data": data}, label=f"{name}: concealment sweep")))
    sweep_ds = SWEEP_DATASET if SWEEP_DATASET in plan.datasets else s.datasets[0]
    for setting in s.sweep:
        label = setting["name"]
        plan.sweep.append(({"dataset": sweep_ds, "setting": label}, Cell(
            k["bound_sweep"], {"setting": setting, "segment": s.sweep_segment, "seed": s.seed},
            deps={"data": plan.datasets[sweep_ds]}, label=f"{sweep_ds}: sweep {label}")))
    return plan



def _stretch_dataset(s: Settings) -> str:
    return SWEEP_DATASET if SWEEP_DATASET in s.datasets else s.datasets[0]
