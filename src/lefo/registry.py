"""The method registry: every predictor lefo compares, registered once by name.

A :class:`Method` says how a predictor is built (``build(spec, **params)`` → an unfitted
:class:`~lefo.predictors.base.Predictor`), whether it is a trained network that comes from a
checkpoint (``needs_checkpoint``), and what it is (``summary``). Its window is never its own:
every method in a comparison is built with the run's :class:`~lefo.windows.WindowSpec`
(``lefo train --window 20`` → every baseline scored beside it sees 20 samples).

Every ``--methods`` option (evaluate, reproduce, conceal, conceal-sweep, teleop, bench) takes
its names from :func:`names`; :func:`fit` is the one way a method is built and fitted::

    from lefo import registry
    pred = registry.fit("var", "human", train, val, WindowSpec("human", 20))
    kernel = pred.kernel(lo, hi)  # its streaming / closed-loop form

Methods added later register themselves with :func:`register` in the module that defines
them (the module is imported below, so every name is known once ``lefo.registry`` is).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from .errors import ConfigError
from .features import SIDES
from .predictors.base import Predictor
from .predictors.baselines import HoldLast, KalmanCV, LinearExtrapolation
from .predictors.contact import ContactModel
from .predictors.direct import DirectRidge
from .predictors.mirror import MirrorModel
from .predictors.reach import ReachModel
from .predictors.var import VARPredictor
from .trace import Trace
from .windows import WindowSpec

__all__ = ["Method", "register", "names", "get", "title", "build", "fit", "run_spec", "parse_methods",
           "window_of", "baseline_names", "checkpoint_names", "default_names", "concealer_names", "one_step_names",
           "two_sided_names"]


@dataclass(frozen=True)
class Method:
    """One registered method.

    Attributes:
        name: the table / CLI name (``hold``, ``var``, ``lefo`` …).
        summary: one line for ``--help`` and docs.
        build: ``build(spec, **params) -> Predictor``, unfitted, with the run's window spec.
        needs_checkpoint: a trained network: comparisons take it from a checkpoint / runs folder
            (``lefo train``); :func:`fit` trains it from scratch (slow).
        fitted_on: what ``fit`` learns from: ``"nothing"`` (a fixed rule), ``"train"`` (the
            training part) or ``"train+val"`` (validation part picks the step).
        title: the column title in reports (default: the name).
        sides: the sides it runs on (the operator-side contact model needs the operator's own
            motion; the operator-motion model predicts the operator).
        concealer: built for concealing bursts (direct multi-step, environment and motion
            models): in every concealment command, not in the one-step comparison of
            ``lefo evaluate`` / ``lefo reproduce``'s accuracy tables.
        window: the window it is built with where no run gives one (a concealer called by name
            in a sweep); None: the default :class:`WindowSpec`.
        by_default: in the sweeps' default method list (:func:`default_names`); False for a
            concealer that trains networks on the spot (seconds per side and dataset): it runs
            where ``--methods`` names it.
    """

    name: str
    summary: str
    build: Callable[..., Predictor]
    needs_checkpoint: bool = False
    fitted_on: str = "train"
    title: str = ""
    sides: tuple[str, ...] = SIDES
    concealer: bool = False
    window: int | None = None
    by_default: bool = True

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").replace("-", "").isalnum():
            raise ConfigError(f"a method name must be a non-empty word (letters, digits, _ or -); got {self.name!r}")
        if self.fitted_on not in ("nothing", "train", "train+val"):
            raise ConfigError(f"Method.fitted_on must be 'nothing', 'train' or 'train+val'; got {self.fitted_on!r}")
        if not self.title:
            object.__setattr__(self, "title", self.name)
        if not self.sides or any(side not in SIDES for side in self.sides):
            raise ConfigError(f"Method.sides must be a non-empty subset of {SIDES}; got {self.sides!r}")


_METHODS: dict[str, Method] = {}


def register(method: Method) -> Method:
    """Add ``method`` (once: a second method of the same name is an error); returns it."""
    if method.name in _METHODS:
        raise ConfigError(f"method {method.name!r} is registered twice; each method is registered once")
    _METHODS[method.name] = method
    return method


def names() -> tuple[str, ...]:
    """Every registered name, in table order (trained networks, the baselines, the concealers)."""
    return checkpoint_names() + baseline_names() + concealer_names()


def default_names() -> tuple[str, ...]:
    """:func:`names` less the methods with ``by_default`` False (what a sweep runs unasked)."""
    return tuple(n for n in names() if _METHODS[n].by_default)


def one_step_names() -> tuple[str, ...]:
    """The methods of the one-step comparison (``lefo evaluate``, reproduce's accuracy tables):
    the trained networks and the baselines; the burst concealers are compared in concealment."""
    return checkpoint_names() + baseline_names()


def two_sided_names() -> tuple[str, ...]:
    """Every method that runs on both sides (what a both-sides comparison may be asked for)."""
    return tuple(n for n in names() if set(_METHODS[n].sides) == set(SIDES))


def checkpoint_names() -> tuple[str, ...]:
    """The trained networks (they come from a checkpoint), in registration order."""
    return tuple(n for n, m in _METHODS.items() if m.needs_checkpoint)


def baseline_names() -> tuple[str, ...]:
    """The one-step methods fitted on the spot (no checkpoint, no concealer), in registration order."""
    return tuple(n for n, m in _METHODS.items() if not m.needs_checkpoint and not m.concealer)


def concealer_names(side: str | None = None) -> tuple[str, ...]:
    """The burst concealers (fitted on the spot), in registration order; of ``side`` only if given."""
    return tuple(n for n, m in _METHODS.items() if m.concealer and (side is None or side in m.sides))


def title(name: str) -> str:
    """The report title of ``name`` (the name itself for a method not registered, e.g. ``lefo-absolute``)."""
    m = _METHODS.get(name)
    return m.title if m is not None else name


def get(name: str) -> Method:
    """The method called ``name``; a :class:`ConfigError` listing the names otherwise."""
    try:
        return _METHODS[name]
    except (KeyError, TypeError):
        raise ConfigError(f"unknown method {name!r}; registered methods: {', '.join(names())}") from None


def parse_methods(given: str | Iterable[str] | None, default: Iterable[str] | None = None) -> tuple[str, ...]:
    """A ``--methods`` value (comma/space separated text or a list) → checked, de-duplicated names.

    ``None`` gives ``default`` (every registered name when that is None too).
    """
    if given is None:
        return tuple(default) if default is not None else names()
    items = given.replace(",", " ").split() if isinstance(given, str) else list(given)
    out: list[str] = []
    for item in items:
        get(item)
        if item not in out:
            out.append(item)
    if not out:
        raise ConfigError(f"--methods is empty; choose from {', '.join(names())}")
    return tuple(out)


def run_spec(side: str, spec: WindowSpec | None = None) -> WindowSpec:
    """The run's window spec for ``side``: ``spec`` with its side set (the default spec if None)."""
    if side not in SIDES:
        raise ConfigError(f"side must be one of {SIDES}; got {side!r}")
    if spec is None:
        return WindowSpec(side)
    if not isinstance(spec, WindowSpec):
        raise ConfigError(f"spec must be a lefo.windows.WindowSpec; got {type(spec).__name__}")
    return spec if spec.side == side else dataclasses.replace(spec, side=side)


def build(name: str, side: str, spec: WindowSpec | None = None, **params: Any) -> Predictor:
    """An unfitted predictor of ``name`` for ``side`` with the run's window spec."""
    method = get(name)
    if side not in SIDES:
        raise ConfigError(f"side must be one of {SIDES}; got {side!r}")
    if side not in method.sides:
        raise ConfigError(f"method {name!r} runs on the {' and '.join(method.sides)} side only; got side {side!r} "
                          "(pair it with another method on the other side, e.g. contact/ridge-direct)")
    if spec is None and method.window is not None:
        spec = WindowSpec(side, method.window)
    return method.build(run_spec(side, spec), **params)


def window_of(name: str, side: str, spec: WindowSpec | None = None) -> int:
    """The window (rows) ``name`` is built with for ``side``: the run's ``spec`` if given, else the
    method's own (:attr:`Method.window`), else the default :class:`WindowSpec`'s."""
    method = get(name)
    if spec is not None:
        return run_spec(side, spec).window
    return method.window if method.window is not None else WindowSpec(side).window


def fit(name: str, side: str, train: Trace, val: Trace | None = None, spec: WindowSpec | None = None,
        **params: Any) -> Predictor:
    """Build ``name`` for ``side`` with the run's window ``spec`` and fit it on ``train`` (``val``)."""
    return build(name, side, spec, **params).fit(train, val)


def _lefo_builder(method: str) -> Callable[..., Predictor]:
    def build_network_predictor(spec: WindowSpec, **params: Any) -> Predictor:
        # Deferred: PyTorch is heavy and only a network needs it; the baselines and the lean
        # streaming path use the registry without loading it.
        from .model.predictor import LefoPredictor

        return LefoPredictor(spec, method=method, **params)

    return build_network_predictor


register(Method("lefo", "LeFo networks trained with the leader-follower game (KL follower, MI leader)",
                _lefo_builder("lefo"), needs_checkpoint=True, fitted_on="train+val", title="LeFo"))
register(Method("mse", "the same networks trained with MSE (the ablation)", _lefo_builder("mse"),
                needs_checkpoint=True, fitted_on="train+val", title="MSE ablation"))
register(Method("hold", "zero-order hold: the newest sample of the other side", HoldLast, fitted_on="nothing",
                title="hold last"))
register(Method("extrapolation", "the least-squares line through the last samples, one step on",
                LinearExtrapolation, fitted_on="nothing", title="linear extrap."))
register(Method("kalman", "constant-velocity Kalman filter per feature, noise ratio fitted",
                KalmanCV, title="Kalman (CV)"))
register(Method("var", "vector autoregression of both sides' 18 signals (statsmodels), order by AIC",
                VARPredictor, title="VAR"))


# The burst concealers (issue 11): direct multi-step ridge on both sides, the operator-side
# environment model, the robot-side model of the operator's motion. Each fits with ``fit(train,
# val)`` on a trace and with ``fit_parts`` on what a receiver held in a loss-free closed loop.
register(Method("ridge-direct", "ridge per horizon 1…H on increments at the last received sample, gated to hold "
                "(validation shrinkage + training envelope); robot side: also its own force and a replica of the force "
                "the operator's device displays", DirectRidge, fitted_on="train+val", concealer=True, window=20,
                title="ridge-direct"))
register(Method("contact", "operator-side online contact model (RLS surface, stiffness, damping, friction) "
                "blended with ridge-direct, gated to hold", ContactModel, fitted_on="train+val", window=20,
                sides=("human",), concealer=True, title="contact model"))
register(Method("reach", "robot-side minimum-jerk model of the operator's reach, blended with ridge-direct, "
                "gated to hold", ReachModel, fitted_on="train+val", window=20, sides=("robot",), concealer=True,
                title="reach model"))
register(Method("mirror", "operator-side replica of the robot side (its deadband sender, link lag and finger proxy "
                "in the contact faces seen online), blended with ridge-direct, gated to hold", MirrorModel,
                fitted_on="train+val", window=20, sides=("human",), concealer=True, title="remote replica"))


# LeFo's networks with direct multi-horizon heads and a ridge-direct skip (issue 11): the game's
# utilities and the MSE ablation. They train on the spot (PyTorch, seconds per side), so they
# are out of the sweeps' default list; the paper's one-step networks above stay as they are.
def _direct_net_builder(method: str) -> Callable[..., Predictor]:
    def build_direct_net(spec: WindowSpec, **params: Any) -> Predictor:
        from .predictors.direct_net import DirectNet  # deferred: PyTorch, as for the one-step networks

        return DirectNet(spec, method=method, **params)

    return build_direct_net


register(Method("lefo-direct", "LeFo's networks (12 × 100 / 8 × 100 ReLU) with direct heads for horizons 1…H "
                "beside a ridge-direct skip, trained with the game's utilities (MI leader, KL follower), gated to "
                "hold", _direct_net_builder("lefo"), fitted_on="train+val", concealer=True, window=20,
                by_default=False, title="LeFo-direct"))
register(Method("mse-direct", "the same direct-head networks trained with MSE (the ablation of lefo-direct)",
                _direct_net_builder("mse"), fitted_on="train+val", concealer=True, window=20, by_default=False,
                title="MSE-direct"))
