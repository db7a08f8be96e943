"""Fitting a concealer on what its receiver held: the one rule the closed-loop sweep and
``lefo conceal`` share.

In the closed loop a receiver's remote history is the remote stream as it arrived — delayed by
the link and held between deadband updates — while its concealment is scored against the remote
side's actual rows. A concealer fitted on the clean trace meets inputs it never saw in training
(staircases instead of smooth rows) and its gates shrink it to hold. So every method is fitted
on a loss-free closed-loop run (:class:`~lefo.conceal.run.LoopRun`, a seed no scored run uses):

- a method with ``fit_parts`` (the burst concealers) learns from the receiver's own rows, its
  view of the remote rows and the remote truth (:func:`lefo.predictors.receiver.loop_parts`);
- the one-step baselines learn from a trace of the receiver's own rows and the rows it held.

Every kernel's change from the newest real remote row is clipped to the changes the remote truth
made in training from what the receiver held, widened by ``guard`` × their width (None:
unguarded; :func:`lefo.conceal.guard.guard_bounds`).
"""

from __future__ import annotations

import numpy as np

from .. import registry
from ..errors import ConfigError
from ..predictors.receiver import loop_parts
from ..trace import Trace
from ..windows import WindowSpec
from .guard import guard_bounds
from .kernel import ConcealKernel, hold_kernel
from .run import LoopRun

__all__ = ["fit_on_loop", "HOLD_NAME"]

#: The baseline every concealment is compared with.
HOLD_NAME = "hold"


def fit_on_loop(name: str, side: str, ref: LoopRun, guard: float | None = 0.5,
                spec: WindowSpec | None = None, anchor_stride: int = 1) -> ConcealKernel:
    """The kernel of method ``name`` for receiver ``side``, fitted on the loss-free run ``ref``,
    built with the run's window ``spec`` (None: the method's own, :func:`lefo.registry.window_of`);
    every ``anchor_stride``-th row anchors the ridge's fits (:func:`~lefo.predictors.receiver.loop_parts`)."""
    if ref.mode != "closed-loop":
        raise ConfigError(f"fit_on_loop needs a closed-loop run; got a {ref.mode} run")
    train, val = loop_parts(ref, side, anchor_stride=anchor_stride)
    lo, hi = guard_bounds(train.view, train.true, guard)
    if name == HOLD_NAME:
        return hold_kernel(side, lo, hi)
    pred = registry.build(name, side, spec)
    if hasattr(pred, "fit_parts"):
        pred.fit_parts(train, val)
    else:
        a, b = len(train), len(train) + len(val)
        t = ref.trace
        used = ref.receivers[side].used
        held = Trace(t.time, t.human, used, name=f"{t.name}[human receives]") if side == "human" else \
            Trace(t.time, used, t.robot, name=f"{t.name}[robot receives]")
        pred.fit(held.slice(0, a), held.slice(a, b))
    return pred.kernel(lo, hi)
