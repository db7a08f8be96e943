"""``lefo conceal-sweep``: the concealment sweep (:mod:`lefo.conceal.sweep`) with its two runners.

- **closed loop** (simulated datasets): :func:`lefo.conceal.loop.closed_loop_run`, the losses
  inside the simulator's 1 kHz loop, both receivers concealing with the method, the loss-free
  run of the same intent and seeds as the reference. Each method is fitted once per (dataset,
  side) on a loss-free simulation at :data:`FIT_SEED` (a seed no sweep cell uses), its
  chronological training and validation parts; the sweep cells use seeds 0, 1, …
- **replay** (recorded traces): :func:`lefo.conceal.replay.replay_run` on the trace's test
  part with the information boundary, each method fitted on its training and validation parts.

A method with no streaming form (its predictor's ``kernel()`` raises) cannot conceal in a running
system and is left out with a note; so is a method that needs a trained checkpoint (``lefo train``):
the sweep does not train networks per dataset. Every concealment is clipped to the
training range widened by ``guard`` × its width (:func:`lefo.realtime.methods.envelope`).

Sizes: :func:`quick_config` (``make run``: 10 % loss, bursts 5 and 20, every dataset, 4 s runs,
one seed) and :func:`full_config` (issue 10's grid: 4 rates × 3 bursts × 9 datasets × 10 seeds).
"""

from __future__ import annotations

import functools
import logging
from pathlib import Path
from typing import Any

from .. import registry
from ..conceal.kernel import ConcealKernel, hold_kernel
from ..conceal.loop import closed_loop_run, reference_run
from ..conceal.run import LoopRun
from ..conceal.sweep import BASELINE, DEFAULT_BURSTS, DEFAULT_RATES, SweepCell, SweepConfig
from ..errors import ConfigError, LefoError
from ..features import SIDES
from ..io import read_trace
from ..network.transport import TransportConfig
from ..sim import list_datasets, simulate
from ..trace import Trace
from .methods import envelope

__all__ = ["FIT_SEED", "closed_loop_runner", "replay_runner", "quick_config", "full_config", "usable_methods",
           "runner_for"]

log = logging.getLogger(__name__)

#: The seed of the loss-free simulation every method is fitted on (the cells use 0, 1, …).
FIT_SEED = 1_000_003
#: Simulated seconds per run in the quick sweep.
QUICK_DURATION_S = 4.0


def _loss(burst: float) -> str:
    return "bernoulli" if burst == 1.0 else "gilbert_elliott"


@functools.lru_cache(maxsize=4)
def _training(mode: str, source: str, duration_s: float | None) -> tuple[Trace, Trace, Trace]:
    """(train, validation, test) parts: of a loss-free simulation at FIT_SEED, or of the trace file."""
    trace = simulate(source, seed=FIT_SEED, duration=duration_s) if mode == "closed-loop" else read_trace(Path(source))
    return trace.split()


@functools.lru_cache(maxsize=64)
def _kernel(mode: str, source: str, duration_s: float | None, method: str, side: str,
            guard: float | None) -> ConcealKernel:
    train, val, _ = _training(mode, source, duration_s)
    lo, hi = envelope(train, side, guard) if guard is not None else (None, None)
    if method == BASELINE:
        return hold_kernel(side, lo, hi)
    return registry.fit(method, side, train, val).kernel(lo, hi)


@functools.lru_cache(maxsize=8)
def _reference(source: str, seed: int, duration_s: float | None, transport: str):
    return reference_run(source, seed=seed, duration=duration_s, transport=TransportConfig.parse(transport))


def _kernels(cell: SweepCell, method: str) -> dict[str, ConcealKernel]:
    return {side: _kernel(cell.mode, cell.source, cell.duration_s, method, side, cell.guard) for side in SIDES}


def closed_loop_runner(cell: SweepCell, method: str) -> LoopRun:
    """One closed-loop run of a simulated dataset with ``method`` on both receivers."""
    return closed_loop_run(cell.source, _kernels(cell, method), seed=cell.seed, duration=cell.duration_s,
                           loss=_loss(cell.burst), loss_rate=cell.rate, burst_mean=cell.burst,
                           transport=TransportConfig.parse(cell.transport),
                           reference=_reference(cell.source, cell.seed, cell.duration_s, cell.transport))


def replay_runner(cell: SweepCell, method: str) -> LoopRun:
    """The replay of a recorded trace's test part, with the information boundary."""
    from ..conceal.replay import replay_run  # lands with the conceal helper's replay module

    test = _training(cell.mode, cell.source, None)[2]
    return replay_run(test, _kernels(cell, method), seed=cell.seed, loss=_loss(cell.burst), loss_rate=cell.rate,
                      burst_mean=cell.burst, transport=TransportConfig.parse(cell.transport))


def runner_for(mode: str):
    """The runner of a sweep mode (a module-level function: it goes to the worker processes)."""
    return closed_loop_runner if mode == "closed-loop" else replay_runner


def usable_methods(mode: str, source: str, methods: tuple[str, ...] | None, duration_s: float | None = None,
                   guard: float | None = 0.5, strict: bool = True) -> tuple[tuple[str, ...], list[str]]:
    """(methods that can conceal in a running system, notes on those left out).

    ``methods`` None: every registered method. With ``strict``, a named method that cannot run is
    an error; otherwise (and for the default list) it is left out with a note."""
    asked = methods is not None and strict
    names = registry.parse_methods(methods)
    keep, notes = [], []
    for name in names:
        if registry.get(name).needs_checkpoint:
            if asked:
                raise ConfigError(f"method {name!r} is a trained network from a checkpoint; the sweep does not train "
                                  "one per dataset: leave it out of --methods")
            notes.append(f"{name}: a trained network from a checkpoint, left out (the sweep trains none)")
            continue
        try:
            _kernels(SweepCell(mode, source, 0, 0.1, 5.0, "plain", (name,), duration_s, guard), name)
        except LefoError as exc:
            if asked:
                raise
            notes.append(f"{name}: left out ({exc})")
            continue
        keep.append(name)
    return tuple(keep), notes


def quick_config(mode: str = "closed-loop", sources: tuple[str, ...] | None = None,
                 methods: tuple[str, ...] = (BASELINE,), transports: tuple[str, ...] = ("plain",),
                 guard: float | None = 0.5) -> SweepConfig:
    """``make run``'s sweep: 10 % loss, mean bursts 5 and 20, one seed, 4 s per simulated run."""
    return SweepConfig(mode=mode, sources=sources or tuple(n for n, _ in list_datasets()), methods=methods,
                       rates=(0.10,), bursts=(5.0, 20.0), seeds=(0,), transports=transports,
                       duration_s=QUICK_DURATION_S if mode == "closed-loop" else None, guard=guard)


def full_config(mode: str = "closed-loop", sources: tuple[str, ...] | None = None,
                methods: tuple[str, ...] = (BASELINE,), transports: tuple[str, ...] = ("plain",),
                seeds: int = 10, guard: float | None = 0.5) -> SweepConfig:
    """Issue 10's grid: loss 1, 5, 10, 20 % × mean burst 1, 5, 20 × every dataset × ``seeds`` seeds."""
    return SweepConfig(mode=mode, sources=sources or tuple(n for n, _ in list_datasets()), methods=methods,
                       rates=DEFAULT_RATES, bursts=DEFAULT_BURSTS, seeds=tuple(range(seeds)), transports=transports,
                       guard=guard)

