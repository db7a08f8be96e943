"""The parameter space of the bound (the paper's Fig. 4): many trainings, one point each.

Paper Sec. 2.4 takes θ_{n−1} and θ_n to be the parameters "obtained after training has been
completed" on S_{n−1} and on S_n. Each point of the sweep does exactly that under one
training setting (the paper names: with / without dropout, with / without learning-rate
decay, several decay values, several initial learning rates, several batch sizes):

1. a fresh network (He init, fixed seed) is trained for ``epochs`` epochs on segment
   S_{n−1} (the first ``segment_len`` samples of the trace's training part) → θ_{n−1};
2. λ_max of ∇²L_{n−1}(θ_{n−1}) by Lanczos (dropout off);
3. training continues on the next segment S_n for ``epochs`` more epochs (same optimiser,
   the learning-rate schedule going on) → θ_n;
4. the point is (λ_max, ‖Δθ‖²) with the measured L = L_{n−1}(θ_n) − L_{n−1}(θ_{n−1}) (Eq. 24),
   its bound ½ λ_max ‖Δθ‖² (Eq. 29) and the first- and second-order terms.

The trainings run in parallel processes (``ProcessPoolExecutor``, spawn context, one torch
thread each). Workers receive only plain values and the path of a temporary ``.npz`` holding
the trace's arrays (read back with ``allow_pickle=False``).
"""

from __future__ import annotations

import dataclasses
import logging
import multiprocessing
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Callable

import numpy as np

import torch

from ..errors import ConfigError, DataError
from ..model.config import TrainConfig
from ..model.trainer import prepare_side, setup_side
from ..trace import Trace
from .hessian import flat_parameters, lambda_max
from .online import SegmentData
from .verify import segment_loss, segment_operator, taylor_terms

__all__ = ["SweepSetting", "SweepResult", "default_settings", "run_sweep", "sweep_point"]

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class SweepSetting:
    """One training setting of the sweep (one point of Fig. 4).

    Attributes:
        name: label in the figure.
        dropout: dropout rate after each hidden ReLU (0: no dropout).
        lr: initial SGD learning rate.
        lr_decay: learning rate × ``lr_decay`` after every epoch (1.0: no decay).
        batch_size: minibatch size.
        epochs: epochs on each of the two segments.
    """

    name: str
    dropout: float = 0.1
    lr: float = 0.01
    lr_decay: float = 1.0
    batch_size: int = 32
    epochs: int = 3

    def __post_init__(self) -> None:
        if not (0 <= self.dropout < 1 and self.lr > 0 and 0 < self.lr_decay <= 1 and self.batch_size >= 2
                and self.epochs >= 1):
            raise ConfigError(f"sweep setting {self.name!r} needs 0 <= dropout < 1, lr > 0, 0 < lr_decay <= 1, "
                              f"batch_size >= 2, epochs >= 1; got {dataclasses.asdict(self)}")


def default_settings(epochs: int = 3) -> list[SweepSetting]:
    """The default sweep, sized for a 2-core machine: 12 trainings around the paper's
    setting (dropout 0.1, lr 0.01, batch 32, no decay), varying one factor at a time."""
    s = [SweepSetting("paper: dropout, lr 0.01, batch 32", epochs=epochs),
         SweepSetting("no dropout", dropout=0.0, epochs=epochs)]
    s += [SweepSetting(f"lr decay {d}", lr_decay=d, epochs=epochs) for d in (0.9, 0.7, 0.5)]
    s += [SweepSetting(f"no dropout, lr decay {d}", dropout=0.0, lr_decay=d, epochs=epochs) for d in (0.7,)]
    s += [SweepSetting(f"lr {lr}", lr=lr, epochs=epochs) for lr in (0.001, 0.003, 0.03)]
    s += [SweepSetting(f"batch {b}", batch_size=b, epochs=epochs) for b in (16, 64, 128)]
    return s


@dataclass(frozen=True, eq=False)
class SweepResult:
    """All points of a sweep; each point is a JSON-ready dict (see :func:`sweep_point`)."""

    name: str
    side: str
    segment_len: int
    points: tuple[dict[str, Any], ...]
    jobs: int
    seconds: float

    @property
    def fraction_held(self) -> float:
        """Fraction of the completed trainings (no ``error``) where L ≤ ½ λ_max ‖Δθ‖²."""
        ok = [p["holds"] for p in self.points if "error" not in p]
        return float(np.mean(ok)) if ok else float("nan")

    @property
    def failed(self) -> tuple[dict[str, Any], ...]:
        """Points whose training diverged (they carry ``error``)."""
        return tuple(p for p in self.points if "error" in p)

    def column(self, key: str) -> np.ndarray:
        return np.asarray([p[key] for p in self.points], dtype=np.float64)

    def to_json(self) -> dict[str, Any]:
        return {"name": self.name, "side": self.side, "segment_len": self.segment_len, "jobs": self.jobs,
                "seconds": self.seconds, "fraction_held": self.fraction_held, "points": list(self.points)}

    @classmethod
    def from_json(cls, data: dict[str, Any]) -> "SweepResult":
        return cls(name=data["name"], side=data["side"], segment_len=int(data["segment_len"]),
                   points=tuple(data["points"]), jobs=int(data["jobs"]), seconds=float(data["seconds"]))


def _init_worker() -> None:
    torch.set_num_threads(1)  # one thread per worker process (they run in parallel)


def sweep_point(setting: dict[str, Any], trace_path: str, side: str, segment_len: int, base: dict[str, Any],
                seed: int, tol: float = 1e-6) -> dict[str, Any]:
    """Train under one setting and measure its point (runs in a worker process).

    A training that diverges is a result too: the point carries ``error`` and NaN values.
    """
    try:
        return _measure_point(setting, trace_path, side, segment_len, base, seed, tol)
    except DataError as exc:
        nan = float("nan")
        keys = ("loss_before", "loss_after", "actual", "first_order", "second_order", "bound", "higher_order",
                "step_sq", "lambda_max", "lambda_residual", "gradient_norm", "final_train_loss", "seconds")
        return {**setting, **{k: nan for k in keys}, "lambda_converged": False, "n_hvp": 0, "holds": False,
                "error": str(exc)}


def _measure_point(setting: dict[str, Any], trace_path: str, side: str, segment_len: int, base: dict[str, Any],
                   seed: int, tol: float) -> dict[str, Any]:
    t_start = time.perf_counter()
    st = SweepSetting(**setting)
    with np.load(trace_path, allow_pickle=False) as z:
        trace = Trace(time=z["time"], human=z["human"], robot=z["robot"], name=str(z["name"]))
    cfg = TrainConfig.from_json({**base, "dropout": st.dropout, "lr": st.lr, "lr_decay": st.lr_decay,
                                 "batch_size": st.batch_size})
    w = cfg.window
    prev_part = trace.slice(0, segment_len)                       # S_{n−1}
    next_part = trace.slice(segment_len - w, 2 * segment_len)     # S_n (targets at rows segment_len …)
    torch.manual_seed(seed)  # He init, as in training
    spec, norm, trainer = setup_side(side, prev_part, None, cfg, "lefo", seed)
    net, loss_fn = trainer.net, trainer.loss
    x_prev, y_prev = trainer.x, trainer.y
    x_next, y_next = prepare_side(next_part, spec, norm)
    # One round = one epoch here: the schedule lr · lr_decay^k runs on across both segments.
    for epoch in range(st.epochs):                                # θ_{n−1}: trained on S_{n−1}
        train_loss = trainer.run_round(epoch, 1)
    prev = SegmentData(x_prev, y_prev, np.arange(len(x_prev)))
    op = segment_operator(net, loss_fn, prev)
    top = lambda_max(op, tol=tol, maxiter=2000)
    theta_prev = flat_parameters(list(net.parameters()))
    trainer.set_data(x_next, y_next)                              # continue on S_n → θ_n
    for epoch in range(st.epochs, 2 * st.epochs):
        train_loss = trainer.run_round(epoch, 1)
    delta = flat_parameters(list(net.parameters())) - theta_prev
    terms = taylor_terms(op, delta, top.value, op.loss, segment_loss(net, loss_fn, prev))
    return {**setting, **terms, "lambda_max": top.value, "lambda_residual": top.residual,
            "lambda_converged": top.converged, "n_hvp": op.n_hvp, "holds": bool(terms["actual"] <= terms["bound"]),
            "gradient_norm": float(np.linalg.norm(op.gradient)), "final_train_loss": train_loss,
            "seconds": time.perf_counter() - t_start}


def run_sweep(trace: Trace, settings: list[SweepSetting] | None = None, jobs: int = 1, side: str = "human",
              segment_len: int = 2000, base=None, seed: int = 0,
              progress: Callable[[int, int], None] | None = None) -> SweepResult:
    """Run every setting on ``trace``'s training part; ``jobs`` > 1 runs them in parallel processes.

    ``base`` is the :class:`~lefo.model.train.TrainConfig` the settings modify (default: the
    paper's networks). The two segments are the first 2 × ``segment_len`` samples of the
    training part (70 % of the trace).
    """
    settings = list(settings) if settings is not None else default_settings()
    if not settings:
        raise ConfigError("run_sweep needs at least one setting")
    if not isinstance(jobs, int) or jobs < 1:
        raise ConfigError(f"jobs must be an integer >= 1; got {jobs!r}")
    base_cfg = base or TrainConfig()
    train, _, _ = trace.split()
    need = 2 * segment_len
    if len(train) < need or segment_len <= base_cfg.window + 1:
        raise ConfigError(
            f"the sweep needs two segments of {segment_len} samples in the training part of {trace.name!r} "
            f"({len(train)} samples) and segment_len > window + 1; use a longer trace or a smaller --segment-len"
        )
    t0 = time.perf_counter()
    base_json = base_cfg.to_json()
    with tempfile.TemporaryDirectory(prefix="lefo-sweep-") as tmp:
        path = os.path.join(tmp, "trace.npz")
        part = train.slice(0, need)
        np.savez(path, time=part.time, human=part.human, robot=part.robot, name=np.str_(trace.name))
        args = [(dataclasses.asdict(s), path, side, segment_len, base_json, seed) for s in settings]
        points: list[dict[str, Any] | None] = [None] * len(args)
        if jobs == 1:
            for i, a in enumerate(args):
                points[i] = sweep_point(*a)
                if progress is not None:
                    progress(i + 1, len(args))
        else:
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=min(jobs, len(args)), mp_context=ctx, initializer=_init_worker) as pool:
                futures = {pool.submit(sweep_point, *a): i for i, a in enumerate(args)}
                done = 0
                for fut in as_completed(futures):
                    points[futures[fut]] = fut.result()
                    done += 1
                    if progress is not None:
                        progress(done, len(args))
    result = SweepResult(name=trace.name, side=side, segment_len=segment_len, points=tuple(points), jobs=jobs,
                         seconds=time.perf_counter() - t0)
    log.info("sweep on %s (%s side): %d trainings in %.1f s with %d job(s); bound held at %d", trace.name, side,
             len(points), result.seconds, jobs, sum(p["holds"] for p in points))
    return result
