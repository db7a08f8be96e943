"""One concealment comparison, in the mode the source allows: every method's :class:`LoopRun`.

- A simulated dataset runs in **closed loop** (:func:`lefo.conceal.loop.closed_loop_run`): the
  losses inside the 1 kHz loop, every method once on both receivers, beside the loss-free
  reference of the same intent and seeds. The learned methods are fitted on what a receiver holds:
  the received streams of a loss-free run of another seed (``seed + 1000``), so they are not fitted
  on samples no receiver ever has (the deadband's gaps).
- A recorded trace is **replayed** with the information boundary (:func:`lefo.conceal.replay.replay_run`):
  methods fitted on its training part, replayed on its test part.

:func:`summary` gives, per receiver and method, the RMSE per feature group on the scored concealed
rows and its ratio to hold's in the same run (the full yardsticks are :mod:`lefo.conceal.yardsticks`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np

from ..errors import ConfigError
from ..features import GROUPS, OTHER_SIDE, SIDES
from ..network.transport import TransportConfig
from .. import registry
from ..trace import Trace
from ..windows import WindowSpec
from .fitting import HOLD_NAME, fit_on_loop
from .guard import guard_bounds
from .kernel import ConcealKernel, hold_kernel
from .loop import DEFAULT_TRANSPORT, closed_loop_run, reference_run
from .replay import DEFAULT_BOUNDARY, Boundary, replay_run
from .run import LoopRun
from .yardsticks import ratio_to_hold

__all__ = ["ConcealSession", "conceal_session", "summary", "received_training", "baseline_builder", "built_window",
           "TRAINING_SEED_OFFSET"]

#: Closed loop: the learned methods are fitted on the run of seed + this offset.
TRAINING_SEED_OFFSET = 1000


@dataclass(frozen=True, eq=False)
class ConcealSession:
    """Every method's run of one source, and the summary against hold."""

    mode: str
    source: str
    runs: dict[str, LoopRun]            # method → run (both receivers conceal with that method)
    table: list[dict[str, Any]]         # summary rows
    windows: dict[str, dict[str, int | None]] = field(default_factory=dict)  # method → side → window (rows) it was built with

    def to_json(self) -> dict[str, Any]:
        """JSON-able (a non-finite number, e.g. the RMSE of no concealed rows, is None)."""
        first = next(iter(self.runs.values()))
        return _finite({"mode": self.mode, "source": self.source, "config": first.config, "boundary": first.boundary,
                "transport": {m: r.transport for m, r in self.runs.items()}, "windows": self.windows,
                "summary": self.table})

    def to_markdown(self) -> str:
        first = next(iter(self.runs.values()))
        c = first.config
        head = (f"Concealment, {self.mode}, {self.source}: loss {c['loss_rate']:.0%} ({c['loss']}, mean burst "
                f"{c['burst_mean']:g}), seed {c['seed']}"
                + (f", transport {c['transport']['scheme']}" if "transport" in c else ", every row a packet")
                + (f"; boundary: {_boundary_text(first.boundary)}" if first.boundary else "") + "\n\n")
        cols = ["receiver", "method", "concealed rows"] + [f"rmse {g}" for g in GROUPS] + [f"{g} / hold" for g in GROUPS]
        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for row in self.table:
            cells = [row["receiver"], row["method"], str(row["concealed_rows"])]
            cells += [f"{row['rmse'][g]:.4g}" for g in GROUPS] + [_ratio(row["ratio_to_hold"][g]) for g in GROUPS]
            lines.append("| " + " | ".join(cells) + " |")
        return head + "\n".join(lines) + "\n"


def _finite(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _finite(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_finite(x) for x in v]
    if isinstance(v, float) and not np.isfinite(v):
        return None
    return v


def _finite_or_none(v: float) -> float | None:
    return float(v) if np.isfinite(v) else None


def _ratio(v: float | None) -> str:
    return "–" if v is None else f"{v:.3f}"


def _boundary_text(boundary: dict[str, Any]) -> str:
    return "; ".join(f"{side} side hides its own {', '.join(b['hidden_own_features']) or 'nothing'}"
                     for side, b in boundary.items())


def _rmse(run: LoopRun, side: str) -> tuple[int, dict[str, float]]:
    rec = run.receivers[side]
    m = rec.concealed & rec.scored
    err = rec.used[m] - rec.true[m]
    return int(m.sum()), {g: float(np.sqrt(np.mean(err[:, sl] ** 2))) if m.any() else float("nan")
                          for g, sl in GROUPS.items()}


def summary(runs: dict[str, LoopRun], windows: dict[str, dict[str, int | None]] | None = None) -> list[dict[str, Any]]:
    """Per receiver and method: scored concealed rows, RMSE per group, its ratio to hold's, and
    the window the method was built with (``windows``: method → side → rows; None where unknown)."""
    if "hold" not in runs:
        raise ConfigError("the summary compares with hold: include 'hold' in the methods")
    rows = []
    for side in SIDES:
        _, base = _rmse(runs["hold"], side)
        for method, run in runs.items():
            count, rmse = _rmse(run, side)
            ratio = {g: _finite_or_none(ratio_to_hold(rmse[g], base[g])) for g in GROUPS}
            rows.append({"receiver": side, "method": method, "window": (windows or {}).get(method, {}).get(side),
                         "concealed_rows": count, "rmse": rmse, "ratio_to_hold": ratio})
    return rows


def received_training(dataset: str, seed: int, duration: float | None, transport: TransportConfig) -> dict[str, Trace]:
    """side → the trace a receiver of that side holds in a loss-free run: its own rows and the
    remote rows as received (deadband-held)."""
    ref = reference_run(dataset, seed=seed, duration=duration, transport=transport)
    t = ref.trace
    return {"human": Trace(t.time, t.human, ref.used_human, name=f"{t.name}[human receives]"),
            "robot": Trace(t.time, ref.used_robot, t.robot, name=f"{t.name}[robot receives]")}


Builder = Callable[[str, Trace, Trace | None], ConcealKernel]


def baseline_builder(name: str, guard: float | None = 0.5, window: int | None = None) -> Builder:
    """A builder of the registered method ``name``'s kernel for one side from (train, val), guarded
    by the changes the remote signal made in training, widened by ``guard`` × their range (None: unguarded),
    built with ``window`` rows (the run's, e.g. a checkpoint's; None: the method's own).
    A one-sided method (``contact``, ``reach``) holds on the other side. In closed loop
    :func:`conceal_session` fits it instead on what the receiver held in a loss-free loop
    (:func:`lefo.conceal.fitting.fit_on_loop`, the sweep's rule)."""
    if name not in registry.baseline_names() + registry.concealer_names():
        raise ConfigError(f"{name!r} is not a method fitted on the spot; choose from "
                          f"{', '.join(registry.baseline_names() + registry.concealer_names())} "
                          "(trained networks come from --checkpoint)")

    def build(side: str, train: Trace, val: Trace | None) -> ConcealKernel:
        sig = train.side(OTHER_SIDE[side])
        lo, hi = guard_bounds(sig, sig, guard)
        if side not in registry.get(name).sides:
            return hold_kernel(side, lo, hi)
        return registry.fit(name, side, train, val, _spec(side, window)).kernel(lo, hi)

    build.registry_name = name  # type: ignore[attr-defined]
    build.guard = guard  # type: ignore[attr-defined]
    build.window = window  # type: ignore[attr-defined]
    return build


def _spec(side: str, window: int | None) -> WindowSpec | None:
    return None if window is None else WindowSpec(side, int(window))


def built_window(build: Builder, side: str) -> int | None:
    """The window (rows) ``build`` builds its ``side`` kernel with (None where it does not say)."""
    name = getattr(build, "registry_name", None)
    if name is not None:
        if side not in registry.get(name).sides:
            return None  # holds on this side
        return registry.window_of(name, side, _spec(side, build.window))  # type: ignore[attr-defined]
    window = getattr(build, "window", None)
    return window(side) if callable(window) else window


def _loop_kernel(build: Builder, side: str, fit_run: LoopRun, train: dict[str, Trace]) -> ConcealKernel:
    """A registry method fitted on the receiver's view of ``fit_run``; any other builder on ``train``."""
    name = getattr(build, "registry_name", None)
    if name is None:
        return build(side, *train[side].split()[:2])
    if side not in registry.get(name).sides:
        return fit_on_loop(HOLD_NAME, side, fit_run, build.guard)  # type: ignore[attr-defined]
    return fit_on_loop(name, side, fit_run, build.guard, _spec(side, build.window))  # type: ignore[attr-defined]


def conceal_session(builders: dict[str, Builder], *, dataset: str | None = None, trace: Trace | None = None,
                    seed: int = 0, duration: float | None = None, loss: str = "gilbert_elliott",
                    loss_rate: float = 0.1, burst_mean: float = 5.0, transport: TransportConfig | None = None,
                    boundary: Boundary = DEFAULT_BOUNDARY) -> ConcealSession:
    """Closed loop for ``dataset``, boundary replay for ``trace``; every method in ``builders``
    (name → builder of one side's kernel from (train, val))."""
    if (dataset is None) == (trace is None):
        raise ConfigError("give a simulated dataset or a recorded trace (one of them)")
    runs: dict[str, LoopRun] = {}
    windows = {method: {side: built_window(build, side) for side in SIDES} for method, build in builders.items()}
    if dataset is not None:
        transport = transport or DEFAULT_TRANSPORT
        train = received_training(dataset, seed + TRAINING_SEED_OFFSET, duration, transport)
        fit_run = closed_loop_run(dataset, None, seed=seed + TRAINING_SEED_OFFSET, duration=duration, loss="none",
                                  transport=transport)
        ref = reference_run(dataset, seed=seed, duration=duration, transport=transport)
        for method, build in builders.items():
            kernels = {side: _loop_kernel(build, side, fit_run, train) for side in SIDES}
            runs[method] = closed_loop_run(dataset, kernels, seed=seed, duration=duration, loss=loss,
                                           loss_rate=loss_rate, burst_mean=burst_mean, transport=transport,
                                           reference=ref)
        return ConcealSession(mode="closed-loop", source=dataset, runs=runs, table=summary(runs, windows),
                              windows=windows)
    train, val, test = trace.split()
    for method, build in builders.items():
        kernels = {side: build(side, train, val) for side in SIDES}
        runs[method] = replay_run(test, kernels, loss=loss, loss_rate=loss_rate, burst_mean=burst_mean, seed=seed,
                                  boundary=boundary)
    return ConcealSession(mode="replay", source=trace.name, runs=runs, table=summary(runs, windows), windows=windows)
