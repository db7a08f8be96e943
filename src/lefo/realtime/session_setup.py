"""What a live session prepares before its endpoints start, and its in-process twin.

- :func:`session_kernels`: each receiver's concealer as a :class:`~lefo.conceal.kernel.ConcealKernel`,
  fitted in the parent the way ``lefo conceal`` fits it: in closed loop on what the receiver held
  in a loss-free closed-loop run of another seed (:func:`lefo.conceal.fitting.fit_on_loop`,
  :data:`lefo.conceal.session.TRAINING_SEED_OFFSET`); in replay on what it held in a loss-free
  in-process replay of the recording's training and validation parts. ``lefo`` / ``mse`` come
  from a checkpoint's lean networks (:func:`lefo.conceal.k_lean.lean_kernel`). A one-sided method
  holds on the other side. Every kernel is clipped to the guard envelope. In closed loop the
  operator's ``mirror`` carries a copy of the robot's kernel (:func:`lefo.conceal.shadow.pair_kernels`),
  as the simulator's loop gives it.
- :func:`closed_inputs` / :func:`replay_inputs`: the arrays each endpoint reads (its inputs file).
- :func:`in_process`: both sides (:mod:`lefo.realtime.sides`) tick by tick in this process, with
  the channel's schedule and no sockets: what the live session computes when every packet is
  handed on at its scheduled tick. In closed loop it is the simulator's run (a test checks it bit
  for bit); the session reports how far the live rows departed from it.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from .. import registry
from ..conceal.fitting import HOLD_NAME, fit_on_loop
from ..conceal.guard import guard_bounds
from ..conceal.k_lean import lean_kernel
from ..conceal.kernel import ConcealKernel, hold_kernel
from ..conceal.loop import closed_loop_run
from ..conceal.replay import Boundary
from ..conceal.run import LoopRun, ReceiverRun
from ..conceal.session import TRAINING_SEED_OFFSET
from ..conceal.shadow import pair_kernels
from ..errors import ConfigError
from ..features import OTHER_SIDE, SIDES
from ..network.channel import Channel
from ..network.transport import NONE, TransportConfig
from ..sim.link import LinkParams
from ..sim.runner import DT_S, LoopInputs, receiver_slacks
from ..trace import Trace
from .sides import ClosedSide, ReplaySide, Side

__all__ = ["session_kernels", "closed_inputs", "replay_inputs", "in_process", "slacks", "CHECKPOINT_METHODS"]

#: Methods whose kernel is a checkpoint's network (the others are fitted on the spot).
CHECKPOINT_METHODS = ("lefo", "mse")


def slacks(link: LinkParams) -> dict[str, int]:
    """Per receiving side, the ticks of delay before its silence counts (the simulator's rule)."""
    forward, backward = receiver_slacks(link)
    return {"robot": forward, "human": backward}


def _checkpoint_kernel(method: str, side: str, models: dict[str, Any], lo: np.ndarray | None,
                       hi: np.ndarray | None) -> ConcealKernel:
    model = models.get(side)
    if model is None:
        raise ConfigError(f"method {method!r} needs the {side}-side network: give --checkpoint (a folder lefo train wrote)")
    if model.method != method:
        raise ConfigError(f"the checkpoint's {side}-side network was trained as {model.method!r}, not {method!r}: "
                          f"use --method {model.method}")
    return lean_kernel(model, lo, hi, name=method)


def _fit(method: str, side: str, fit_run: LoopRun, models: dict[str, Any], guard: float | None) -> ConcealKernel:
    if method in CHECKPOINT_METHODS:
        rec, a = fit_run.receivers[side], fit_run.trace.split_indices()[0]
        return _checkpoint_kernel(method, side, models, *guard_bounds(rec.used[:a], rec.true[:a], guard))
    if side not in registry.get(method).sides:
        return fit_on_loop(HOLD_NAME, side, fit_run, guard)
    return fit_on_loop(method, side, fit_run, guard)


def session_kernels(method: str, mode: str, *, models: dict[str, Any], guard: float | None, transport: TransportConfig,
                    link: LinkParams, dataset: str | None = None, seed: int = 0, duration_s: float | None = None,
                    fit_trace: Trace | None = None) -> dict[str, ConcealKernel]:
    """side → the receiver's kernel of ``method`` (see the module docstring)."""
    registry.get(method)
    if mode == "closed-loop":
        fit_run = closed_loop_run(dataset, None, seed=seed + TRAINING_SEED_OFFSET, duration=duration_s, loss="none",
                                  transport=transport, link=link)
    else:
        fit_run = held_view(fit_trace, transport, link)
    kernels = {side: _fit(method, side, fit_run, models, guard) for side in SIDES}
    return pair_kernels(kernels) if mode == "closed-loop" else kernels  # as the simulator's loop pairs them


def held_view(trace: Trace, transport: TransportConfig, link: LinkParams) -> LoopRun:
    """What each receiver held in a loss-free in-process replay of ``trace`` (its remote rows as they
    arrived, delayed by the link), as the loss-free run :func:`fit_on_loop` fits on."""
    lossless = {d: dataclasses.replace(getattr(link, d), loss="none", loss_rate=0.0, burst_mean=1.0, duplicate=0.0)
                for d in ("forward", "backward")}
    kernels = {s: hold_kernel(s) for s in SIDES}
    sides = replay_sides(trace, kernels, transport, dataclasses.replace(link, **lossless), Boundary())
    in_process(sides, {d: Channel(c).schedule(len(trace)) for d, c in lossless.items()})
    n = len(trace)
    receivers = {s: ReceiverRun(side=s, method=HOLD_NAME, used=sides[s].used, true=trace.side(OTHER_SIDE[s]),
                                concealed=np.zeros(n, dtype=bool), horizon=np.zeros(n, dtype=np.int64),
                                scored=np.ones(n, dtype=bool)) for s in SIDES}
    return LoopRun(mode="closed-loop", trace=trace, receivers=receivers, reference=trace,
                   config={"made_by": "lefo teleop: loss-free in-process replay (what each receiver held)"})


def closed_inputs(inputs: LoopInputs, init: np.ndarray) -> dict[str, dict[str, np.ndarray]]:
    """side → the arrays of its inputs file (:func:`lefo.realtime.endpoint.read_inputs`), closed loop."""
    x, v, grip, op, dev, window, planes, boxes, contact, forward = inputs.dynamics()
    common = {"rows": np.array([inputs.n]), "device": dev, "window": np.array([window]), "dt": np.array([DT_S])}
    return {"human": {"intent": x, "intent_v": v, "grip": grip, "operator": op, "forward": forward, **common},
            "robot": {"init": np.asarray(init, dtype=np.float64), "planes": planes, "boxes": boxes, "contact": contact,
                      "backward": inputs.backward_deadband, **common}}


def replay_inputs(trace: Trace, boundary: Boundary) -> dict[str, dict[str, np.ndarray]]:
    """side → the arrays of its inputs file, replay: its recorded rows, the remote row it holds
    before the first arrival (the recording's first), the own features hidden during a loss run,
    and whether the human side's hidden force is its own concealment (else held)."""
    shown = boundary.displayed(trace)
    return {s: {"own": trace.side(s), "init": trace.side(OTHER_SIDE[s])[0], "hidden": boundary.mask(s),
                "displayed": np.array([s == "human" and shown])} for s in SIDES}


def replay_sides(trace: Trace, kernels: dict[str, ConcealKernel], transport: TransportConfig, link: LinkParams,
                 boundary: Boundary) -> dict[str, Side]:
    sl, tp = slacks(link), transport.vector()
    arrays = replay_inputs(trace, boundary)
    return {s: ReplaySide(s, kernels[s], arrays[s]["own"], arrays[s]["init"], arrays[s]["hidden"], tp, sl[s],
                          bool(arrays[s]["displayed"][0])) for s in SIDES}


def closed_sides(inputs: LoopInputs, init: np.ndarray, kernels: dict[str, ConcealKernel],
                 transport: TransportConfig) -> dict[str, Side]:
    sl, tp = slacks(inputs.link), transport.vector()
    arrays = closed_inputs(inputs, init)
    return {s: ClosedSide(s, kernels[s], arrays[s], tp, sl[s], sl[OTHER_SIDE[s]] + 1) for s in SIDES}


def in_process(sides: dict[str, Side], arrival: dict[str, np.ndarray]) -> dict[str, Side]:
    """Tick both sides in order (operator, then remote, as the simulator's loop) with each slot
    handed over at its arrival tick (``arrival``: direction → (n,) ticks, −1 lost); returns them."""
    h, r = sides["human"], sides["robot"]
    n = h.n
    due = {d: [[] for _ in range(n)] for d in ("forward", "backward")}
    for d, a in arrival.items():
        for slot in np.argsort(a, kind="stable"):
            if 0 <= a[slot] < n:
                due[d][int(a[slot])].append(int(slot))
    for t in range(n):
        _hand_over(r, h, due["backward"][t])
        h.tick(t)
        _hand_over(h, r, due["forward"][t])
        r.tick(t)
    return sides


def _hand_over(sender: Side, receiver: Side, slots: list[int]) -> None:
    for slot in slots:
        kind = int(sender.kind_tx[slot])
        if kind != NONE:
            receiver.arrive(slot, kind, int(sender.upd_tx[slot]), int(sender.ack_tx[slot]), sender.rows_tx[slot])
