"""``lefo conceal-sweep``: the concealment sweep (:mod:`lefo.conceal.sweep`) with its two runners.

- **closed loop** (simulated datasets): :func:`lefo.conceal.loop.closed_loop_run`, the losses
  inside the simulator's 1 kHz loop, both receivers concealing with the method, the loss-free
  run of the same intent and seeds as the reference. Each method is fitted once per (dataset,
  side, receiver view) on what that receiver held in the loss-free closed loop at :data:`FIT_SEED`
  (a seed no sweep cell uses; :func:`lefo.conceal.fitting.fit_on_loop`), and reused by every
  loss cell and seed: the fit does not depend on the loss. Transports whose loss-free runs give
  the receiver the same view (a digest of its own rows, the rows it held and the truth; e.g.
  plain and ack with keep-alives) share one fit. The sweep cells use seeds 0, 1, …
- **replay** (recorded traces): :func:`lefo.conceal.replay.replay_run` on the trace's test
  part with the information boundary, each method fitted on its training and validation parts; a
  recording joined from trials (a folder read through ``--map``) restarts both receivers at each
  trial (:func:`lefo.conceal.replay.segment_bounds`).

A method with no streaming form (its predictor's ``kernel()`` raises) cannot conceal in a running
system and is left out with a note; so is a method that needs a trained checkpoint (``lefo train``):
the sweep does not train networks per dataset. Every concealment's change from the newest real
row is clipped to the changes met in training, widened by ``guard`` × their range
(:func:`lefo.conceal.guard.guard_bounds`).

Sizes: :func:`quick_config` (``make run``: 10 % loss, bursts 5 and 20, four datasets of four kinds,
4 s runs, one seed) and :func:`full_config` (issue 10's grid: 4 rates × 3 bursts × 9 datasets × 10 seeds).
"""

from __future__ import annotations

import functools
import logging

from threadpoolctl import threadpool_limits

from .. import registry
from ..conceal.kernel import ConcealKernel, hold_kernel
from ..conceal.fitting import fit_on_loop
from ..conceal.loop import DEFAULT_TRANSPORT, closed_loop_run, reference_run
from ..conceal.replay import replay_run
from ..conceal.run import LoopRun
from ..conceal.sweep import BASELINE, DEFAULT_BURSTS, DEFAULT_RATES, SweepCell, SweepConfig, method_parts
from ..errors import ConfigError, LefoError
from ..features import SIDES
from ..network.transport import TransportConfig
from ..predictors.receiver import ReceiverPart
from ..runs import load_source
from ..sim import get_scenario, list_datasets, simulate
from ..trace import Trace
from .methods import envelope

__all__ = ["FIT_SEED", "FIT_LENGTHS", "fit_duration", "closed_loop_runner", "replay_runner", "quick_config", "full_config", "usable_methods",
           "runner_for", "REPLAY_TRANSPORT", "QUICK_DATASETS"]

log = logging.getLogger(__name__)

#: The seed of the loss-free simulation every method is fitted on (the cells use 0, 1, …).
FIT_SEED = 1_000_003
#: That run is this many times the dataset's own length, and every FIT_LENGTHS-th row anchors the
#: ridge's fits (as many anchors as one length gives, over that many times the movements). The
#: fits are data-starved at one length (10 % loss, bursts 5 and 20, 4 seeds, nine datasets,
#: mirror / reach position 0.27 / 0.24 → 0.15 / 0.11 × hold on the operator side, 0.52 / 0.68 →
#: 0.43 / 0.53 on the robot side); six lengths gained nothing more on the robot side.
FIT_LENGTHS = 3
#: The transport column of a replay sweep: every sample is its own packet.
REPLAY_TRANSPORT = "per-sample"
#: The quick sweep's datasets: one of each kind (tapping, tap-and-hold, drag, free air); fitting every
#: method on all nine takes longer than make run's budget on 2 cores.
QUICK_DATASETS = ("tapping_max_stiffness_z", "tap_and_hold_max_stiffness_z_fast", "drag_max_stiffness_y",
                  "horizontal_movement_fast")
#: Simulated seconds per run in the quick sweep.
QUICK_DURATION_S = 4.0


def _loss(burst: float) -> str:
    return "bernoulli" if burst == 1.0 else "gilbert_elliott"


def _recording(source: str, mapping: str | None) -> Trace:
    return load_source(None, source, mapping=mapping)[0]


@functools.lru_cache(maxsize=4)
def _training(mode: str, source: str, mapping: str | None = None) -> tuple[Trace, Trace, Trace]:
    """(train, validation, test) parts: of a loss-free simulation of the dataset's own length at
    FIT_SEED (whatever the cells' length), or of the recording (read through ``mapping``)."""
    trace = simulate(source, seed=FIT_SEED) if mode == "closed-loop" else _recording(source, mapping)
    return trace.split()


def _kernel(mode: str, source: str, method: str, side: str, guard: float | None,
            mapping: str | None = None, transport: str | None = None) -> ConcealKernel:
    """One side's fitted kernel. Closed loop: fitted on what that receiver held in a loss-free run
    of the dataset at FIT_SEED with the cell's transport (its view is delayed and deadband-held);
    replay: on the recording's training and validation parts."""
    if mode == "closed-loop":
        _keep_only(source)
        return _loop_kernel(source, method, side, guard, _view(source, transport or DEFAULT_TRANSPORT.spec, side))
    return _replay_kernel(source, method, side, guard, mapping)


@functools.lru_cache(maxsize=256)
def _replay_kernel(source: str, method: str, side: str, guard: float | None, mapping: str | None) -> ConcealKernel:
    train, val, _ = _training("replay", source, mapping)
    lo, hi = envelope(train, side, guard) if guard is not None else (None, None)
    if method == BASELINE:
        return hold_kernel(side, lo, hi)
    return registry.fit(method, side, train, val).kernel(lo, hi)


#: receiver view digest → a loss-free run with that view (a fit depends only on the view).
_VIEWS: dict[str, LoopRun] = {}


def _view_key(ref: LoopRun, side: str) -> str:
    """A digest of everything a fit learns from on ``side``: its own rows, the remote rows as it
    held them, the remote truth. Transports whose loss-free runs agree on it (e.g. plain and ack
    with keep-alives: at 0 % loss they deliver the same updates at the same ticks) share one fit."""
    key = ReceiverPart.from_loop(ref, side).digest()
    _VIEWS.setdefault(key, ref)
    return key


@functools.lru_cache(maxsize=64)
def _view(source: str, transport: str, side: str) -> str:
    """The digest of ``side``'s view in the loss-free run of ``source`` at ``transport``."""
    return _view_key(_fit_loop(source, transport), side)


@functools.lru_cache(maxsize=256)
def _loop_kernel(source: str, method: str, side: str, guard: float | None, view: str) -> ConcealKernel:
    """``method`` fitted on the loss-free run whose ``side`` view has digest ``view``."""
    return fit_on_loop(method, side, _VIEWS[view], guard, anchor_stride=FIT_LENGTHS)


@functools.lru_cache(maxsize=16)
def _fit_loop(source: str, transport: str) -> LoopRun:
    """The loss-free closed-loop run at FIT_SEED (FIT_LENGTHS times the dataset's length) methods are fitted on."""
    return closed_loop_run(source, None, seed=FIT_SEED, duration=fit_duration(source), loss="none",
                           transport=TransportConfig.parse(transport))


def fit_duration(source: str) -> float:
    """Simulated seconds of the loss-free run a closed-loop sweep fits ``source``'s methods on."""
    return FIT_LENGTHS * get_scenario(source).default_duration_s


@functools.lru_cache(maxsize=16)
def _reference(source: str, seed: int, duration_s: float | None, transport: str):
    return reference_run(source, seed=seed, duration=duration_s, transport=TransportConfig.parse(transport))


_SOURCE: list[str] = []


def _keep_only(source: str) -> None:
    """Forget the fits and runs of other sources (a worker runs one source's cells in a row, so
    memory stays bounded by one source's loss-free runs and kernels)."""
    if _SOURCE != [source]:
        for cached in (_fit_loop, _view, _loop_kernel, _reference):
            cached.cache_clear()
        _VIEWS.clear()
        _SOURCE[:] = [source]


def _kernels(cell: SweepCell, method: str) -> dict[str, ConcealKernel]:
    transport = cell.transport if cell.mode == "closed-loop" else None
    return {side: _kernel(cell.mode, cell.source, name, side, cell.guard, cell.mapping, transport)
            for side, name in method_parts(method).items()}


def closed_loop_runner(cell: SweepCell, method: str) -> LoopRun:
    """One closed-loop run of a simulated dataset with ``method`` on both receivers."""
    return closed_loop_run(cell.source, _kernels(cell, method), seed=cell.seed, duration=cell.duration_s,
                           loss=_loss(cell.burst), loss_rate=cell.rate, burst_mean=cell.burst,
                           transport=TransportConfig.parse(cell.transport),
                           reference=_reference(cell.source, cell.seed, cell.duration_s, cell.transport))


def replay_runner(cell: SweepCell, method: str) -> LoopRun:
    """The replay of a recorded trace's test part with the information boundary (every sample its
    own packet: the replay has no deadband transport, so ``cell.transport`` is :data:`REPLAY_TRANSPORT`)."""
    test = _training(cell.mode, cell.source, cell.mapping)[2]
    return replay_run(test, _kernels(cell, method), seed=cell.seed, loss=_loss(cell.burst), loss_rate=cell.rate,
                      burst_mean=cell.burst)


def runner_for(mode: str):
    """The runner of a sweep mode (a module-level function: it goes to the worker processes)."""
    return closed_loop_runner if mode == "closed-loop" else replay_runner


#: Seconds of the short simulation a method is tried on before a closed-loop sweep (can it conceal,
#: on which side); a replay tries it on the recording's training data, the fit its cells reuse.
PROBE_S = 3.0


def _side_error(mode: str, source: str, name: str, side: str, guard: float | None,
                mapping: str | None) -> LefoError | None:
    """Why ``name`` cannot conceal on ``side`` (None: it can): tried on a short simulation (closed
    loop) or fitted on the recording's training data as the replay's cells are (replay)."""
    if name == BASELINE:
        return None
    try:
        with threadpool_limits(1):
            if mode != "closed-loop":  # the very fit the replay's cells use (cached in this process)
                _replay_kernel(source, name, side, guard, mapping)
                return None
            train, val, _ = simulate(source, seed=FIT_SEED, duration=PROBE_S).split()
            lo, hi = envelope(train, side, guard) if guard is not None else (None, None)
            registry.fit(name, side, train, val).kernel(lo, hi)
    except LefoError as exc:
        return exc
    return None


def _check(mode: str, source: str, method: str, guard: float | None,
           mapping: str | None) -> tuple[str | None, str | None]:
    """(the method as it runs — a one-sided method becomes a pair with hold on the other side —
    or None if it cannot run; a note)."""
    parts = method_parts(method)
    for name in set(parts.values()):
        if registry.get(name).needs_checkpoint:
            return None, f"{name}: a trained network from a checkpoint, left out (the sweep trains none)"
    errors = {side: _side_error(mode, source, name, side, guard, mapping) for side, name in parts.items()}
    if "/" not in method and sum(e is None for e in errors.values()) == 1:
        bad = next(side for side, e in errors.items() if e is not None)
        pair = "/".join(BASELINE if side == bad else method for side in SIDES)
        return pair, f"{method}: conceals on one side only, run as {pair} (the {bad} receiver holds: {errors[bad]})"
    if any(e is not None for e in errors.values()):
        side, exc = next((s, e) for s, e in errors.items() if e is not None)
        return None, f"{method}: left out ({side} side: {exc})"
    return method, None


def usable_methods(mode: str, source: str, methods: tuple[str, ...] | None, guard: float | None = 0.5,
                   strict: bool = True, mapping: str | None = None) -> tuple[tuple[str, ...], list[str]]:
    """(the methods as they run, notes on those left out or paired with hold).

    ``methods`` None: every registered method in the default list (and each human-only method paired with each
    robot-only one). An entry is a name or a ``HUMAN/ROBOT`` pair
    (:func:`lefo.conceal.sweep.method_parts`). With ``strict``, a named method that cannot run is
    an error; otherwise (and for the default list) it is left out with a note."""
    asked = methods is not None and strict
    entries = registry.default_names() if methods is None else tuple(methods)
    for entry in entries:
        for name in method_parts(entry).values():
            registry.get(name)  # unknown names: a ConfigError listing the registered ones
    keep, notes = [], []
    for entry in dict.fromkeys(entries):
        runs, note = _check(mode, source, entry, guard, mapping)
        if runs is None and asked:
            raise ConfigError(f"--methods {entry}: {note}")
        if note:
            notes.append(note)
        if runs is not None and runs not in keep:
            keep.append(runs)
    if methods is None:  # one-sided methods: also each operator-side one with each robot-side one
        human = [m.split("/")[0] for m in keep if m.endswith(f"/{BASELINE}") and "/" in m]
        robot = [m.split("/")[1] for m in keep if m.startswith(f"{BASELINE}/")]
        keep += [f"{h}/{r}" for h in human for r in robot]
    return tuple(keep), notes


def _transports(mode: str, transports: tuple[str, ...]) -> tuple[str, ...]:
    return transports if mode == "closed-loop" else (REPLAY_TRANSPORT,)


def quick_config(mode: str = "closed-loop", sources: tuple[str, ...] | None = None,
                 methods: tuple[str, ...] = (BASELINE,), transports: tuple[str, ...] = ("plain", DEFAULT_TRANSPORT.spec),
                 guard: float | None = 0.5) -> SweepConfig:
    """``make run``'s sweep: 10 % loss, mean bursts 5 and 20, one seed, 4 s per simulated run, on
    :data:`QUICK_DATASETS` (closed loop) unless ``sources`` are given."""
    default = QUICK_DATASETS if mode == "closed-loop" else ()
    return SweepConfig(mode=mode, sources=sources or default, methods=methods,
                       rates=(0.10,), bursts=(5.0, 20.0), seeds=(0,), transports=_transports(mode, transports),
                       duration_s=QUICK_DURATION_S if mode == "closed-loop" else None, guard=guard)


def full_config(mode: str = "closed-loop", sources: tuple[str, ...] | None = None,
                methods: tuple[str, ...] = (BASELINE,), transports: tuple[str, ...] = ("plain", DEFAULT_TRANSPORT.spec),
                seeds: int = 10, guard: float | None = 0.5) -> SweepConfig:
    """Issue 10's grid: loss 1, 5, 10, 20 % × mean burst 1, 5, 20 × every dataset × ``seeds`` seeds."""
    return SweepConfig(mode=mode, sources=sources or tuple(n for n, _ in list_datasets()), methods=methods,
                       rates=DEFAULT_RATES, bursts=DEFAULT_BURSTS, seeds=tuple(range(seeds)),
                       transports=_transports(mode, transports),
                       guard=guard)

