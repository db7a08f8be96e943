"""The estimator: one registered method on one side, scikit-learn style.

:func:`make_predictor` checks a method's name and parameters against the registry
(:mod:`lefo.registry`) and gives an unfitted :class:`Estimator`: ``__init__`` only stores its
keyword arguments (``get_params()`` returns them), :meth:`Estimator.fit` learns from a trace's
training part (the chronological 70 %, the next 10 % as validation: the split every lefo
command uses) and returns the estimator; learned state ends in ``_``.
"""

from __future__ import annotations

import dataclasses
import inspect
import logging
from typing import Any, Mapping

import numpy as np

from . import registry
from . import runs as runs_mod
from .conceal.kernel import ConcealKernel
from .errors import ConfigError
from .predictors import Predictor
from .realtime.lean import LeanModel
from .realtime.streaming import StreamingPredictor
from .trace import Trace
from .windows import WindowSpec

__all__ = ["Estimator", "make_predictor", "methods"]

log = logging.getLogger(__name__)


def methods() -> tuple[str, ...]:
    """The names :func:`make_predictor`, :func:`evaluate` and :func:`conceal` accept (the registry's)."""
    return registry.names()


def _train_config() -> type:
    # PyTorch (imported by lefo.model) takes seconds to load; only the networks need it, so the
    # baselines, the lean streaming path and `import lefo.api` do not pay for it
    from .model.train import TrainConfig

    return TrainConfig


def _method_params(name: str) -> tuple[str, ...]:
    """The keyword arguments method ``name`` takes besides the window (for the error message)."""
    if registry.get(name).needs_checkpoint:  # a network: its training configuration and seed
        fields = dataclasses.fields(_train_config())
        return ("seed", *(f.name for f in fields if f.name not in ("window", "leader_sees_next")))
    sig = inspect.signature(registry.get(name).build)
    return tuple(p for p in sig.parameters if p not in ("self", "spec"))


def _build(name: str, spec: WindowSpec, params: Mapping[str, Any]) -> Predictor:
    """An unfitted predictor of method ``name``, through the registry."""
    if registry.get(name).needs_checkpoint:
        cfg = {k: v for k, v in params.items() if k != "seed"}
        config = _train_config()(window=spec.window, leader_sees_next=spec.leader_sees_next, **cfg)
        return registry.build(name, spec.side, spec, config=config.to_json(), seed=int(params.get("seed", 0)))
    return registry.build(name, spec.side, spec, **params)


class Estimator:
    """One method on one side, scikit-learn style (see :func:`make_predictor`).

    Learned state (after :meth:`fit` or :func:`load`): ``predictor_`` (the fitted
    :class:`~lefo.predictors.base.Predictor`) and ``split_of_`` (the SHA-256 of the trace whose
    training part it learned from; None when fitted on a trace given with its own ``val``).
    """

    def __init__(self, name: str, side: str = "human", *, window: int = 10, leader_sees_next: bool = True,
                 **params: Any) -> None:
        self.name = name
        self.side = side
        self.window = window
        self.leader_sees_next = leader_sees_next
        self.params = dict(params)

    # --- parameters ----------------------------------------------------------------------
    def get_params(self) -> dict[str, Any]:
        """The constructor's arguments: ``name``, ``side``, ``window``, ``leader_sees_next`` and the method's."""
        return {"name": self.name, "side": self.side, "window": self.window,
                "leader_sees_next": self.leader_sees_next, **self.params}

    def clone(self) -> "Estimator":
        """A new unfitted estimator with the same parameters."""
        return Estimator(**self.get_params())

    @property
    def spec(self) -> WindowSpec:
        """The :class:`~lefo.windows.WindowSpec` (what this side may see)."""
        return WindowSpec(self.side, self.window, self.leader_sees_next)

    @property
    def fitted(self) -> bool:
        return hasattr(self, "predictor_")

    # --- fitting and predicting ------------------------------------------------------------
    def fit(self, trace: Trace, val: Trace | None = None) -> "Estimator":
        """Learn from ``trace``'s training part (validation: its next 10 %); returns self.

        With ``val`` given, all of ``trace`` is the training data and ``val`` the validation part.
        """
        if not isinstance(trace, Trace):
            raise ConfigError(f"fit needs a lefo.Trace (lefo.simulate or lefo.read_trace makes one); "
                              f"got {type(trace).__name__}")
        predictor = _build(self.name, self.spec, self.params)
        if val is None:
            train, val, _ = trace.split()
            split_of: str | None = runs_mod.trace_fingerprint(trace)
        else:
            train, split_of = trace, None
        predictor.fit(train, val)
        self.predictor_, self.split_of_ = predictor, split_of
        log.info("fitted %s (%s side) on %s", self.name, self.side, train.name)
        return self

    def _require_fitted(self) -> Predictor:
        if not self.fitted:
            raise ConfigError(f"the {self.name} estimator ({self.side} side) is not fitted: call .fit(trace) first")
        return self.predictor_

    def predict(self, human_win: np.ndarray, robot_win: np.ndarray) -> np.ndarray:
        """(m, 9) next samples of the other side from (m, window, 9) windows of each side.

        The windows are the ones :class:`~lefo.windows.WindowSpec` builds (``spec.build``).
        """
        predictor = self._require_fitted()
        hw, rw = np.asarray(human_win, dtype=np.float64), np.asarray(robot_win, dtype=np.float64)
        want = (self.window, 9)
        for label, a in (("human_win", hw), ("robot_win", rw)):
            if a.ndim != 3 or a.shape[1:] != want:
                raise ConfigError(f"{label} must have shape (m, {want[0]}, {want[1]}) for a window of "
                                  f"{self.window}; got {a.shape} (build windows with estimator.spec.build)")
        if hw.shape[0] != rw.shape[0]:
            raise ConfigError(f"human_win and robot_win hold {hw.shape[0]} and {rw.shape[0]} windows; they must match")
        return predictor._checked(predictor.predict_batch(hw, rw), hw.shape[0])

    def predict_series(self, trace: Trace, horizon: int = 1) -> np.ndarray:
        """(n, 9) predictions of the other side's row t made ``horizon`` rows ahead (NaN without history)."""
        return self._require_fitted().predict_series(trace, horizon)

    def streaming(self, *, max_lag: int = 32, max_early: int = 32,
                  bounds: tuple[np.ndarray, np.ndarray] | None = None) -> StreamingPredictor:
        """The receiver form (:class:`~lefo.realtime.streaming.StreamingPredictor`) for a 1 kHz loop.

        Networks run on the lean numba kernel (no PyTorch per tick); ``bounds`` is the
        envelope concealments are clipped to (:func:`lefo.realtime.methods.envelope`).
        """
        predictor = self._require_fitted()
        kw: dict[str, Any] = {"name": self.name, "max_lag": max_lag, "max_early": max_early, "bounds": bounds}
        if registry.get(self.name).needs_checkpoint:  # a network: its lean kernel
            return StreamingPredictor.from_lean(LeanModel.from_predictor(predictor), **kw)
        # the method's concealer kernel, guarded inside its roll-out too (as lefo's receivers run it)
        return StreamingPredictor.from_kernel(predictor.kernel(*(bounds or (None, None))), predictor.spec, **kw)

    def kernel(self, lo: np.ndarray | None = None, hi: np.ndarray | None = None) -> ConcealKernel:
        """The compiled concealer (:class:`~lefo.conceal.kernel.ConcealKernel`) the closed loop and
        the replay run; ``lo`` / ``hi`` (9,) the envelope it clips to (None: unguarded)."""
        return self._require_fitted().kernel(lo, hi)

    def __repr__(self) -> str:
        extra = "".join(f", {k}={v!r}" for k, v in self.params.items())
        state = " (fitted)" if self.fitted else ""
        return f"Estimator({self.name!r}, side={self.side!r}, window={self.window}{extra}){state}"


def make_predictor(name: str, side: str = "human", **params: Any) -> Estimator:
    """An unfitted :class:`Estimator` of method ``name`` (see :func:`methods`) for ``side``.

    ``side="human"`` predicts the robot's next sample, ``"robot"`` the human's. ``params``: the
    window (``window=10``, ``leader_sees_next=True``) and the method's own arguments (e.g.
    ``order`` for ``var``, ``max_iterations`` or ``seed`` for ``lefo``); checked here.
    """
    registry.get(name)  # an unknown name: a ConfigError listing the registered ones
    window = params.pop("window", 10)
    leader = params.pop("leader_sees_next", True)
    WindowSpec(side, window, leader)  # validates side and window now
    known = _method_params(name)
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ConfigError(f"{name} takes no parameter {', '.join(unknown)}; its parameters: "
                          f"window, leader_sees_next, {', '.join(known) or '(none)'}")
    est = Estimator(name, side, window=window, leader_sees_next=leader, **params)
    _build(name, est.spec, est.params)  # a bad value fails here, not at fit time
    return est
