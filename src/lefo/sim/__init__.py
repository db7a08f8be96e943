"""Closed-loop teleoperation simulator of the paper's datasets (Falcon + Chai3D at 1 kHz).

>>> import lefo
>>> trace = lefo.simulate("tapping_max_stiffness_z", seed=0)   # doctest: +SKIP
>>> [name for name, _ in lefo.list_datasets()][:2]
['drag_max_stiffness_y', 'horizontal_movement_fast']

Modules: :mod:`~lefo.sim.operator` (intent, impedance, tremor), :mod:`~lefo.sim.device`
(Falcon), :mod:`~lefo.sim.proxy` (finger-proxy with friction), :mod:`~lefo.sim.link`
(deadbands and channels of both directions), :mod:`~lefo.sim.loop` (the jitted 1 kHz loop),
:mod:`~lefo.sim.scenarios` (the nine datasets), :mod:`~lefo.sim.runner` (one run).
"""

from __future__ import annotations

from ..errors import DataError
from ..trace import Trace
from .device import FalconParams
from .link import LinkParams
from .operator import OperatorParams
from .proxy import Box, ContactParams, FingerProxy, Plane, Scene
from .runner import SimResult, run
from .scenarios import DATASETS, Scenario

__all__ = [
    "simulate", "simulate_full", "list_datasets", "get_scenario", "DATASETS", "Scenario",
    "SimResult", "OperatorParams", "FalconParams", "ContactParams", "LinkParams",
    "Plane", "Box", "Scene", "FingerProxy",
]


def get_scenario(name: str) -> Scenario:
    """The :class:`Scenario` called ``name``; a :class:`DataError` lists the valid names."""
    try:
        return DATASETS[name]
    except (KeyError, TypeError):
        raise DataError(
            f"unknown dataset {name!r}; expected one of: {', '.join(DATASETS)} "
            "(see `lefo datasets`)"
        ) from None


def simulate_full(name: str, seed: int = 0, duration: float | None = None, **params) -> SimResult:
    """Like :func:`simulate`, returning the :class:`SimResult` with the loop's internal signals.

    Keyword arguments ``operator``, ``device``, ``contact``, ``link`` replace the default
    parameter sets (:class:`OperatorParams`, :class:`FalconParams`, :class:`ContactParams`,
    :class:`LinkParams`).
    """
    return run(get_scenario(name), seed, duration, **params)


def simulate(name: str, seed: int = 0, duration: float | None = None) -> Trace:
    """Simulate dataset ``name`` with ``seed`` for ``duration`` s (default: the dataset's length).

    The same (name, seed, duration) gives the same trace, bit for bit.
    """
    return simulate_full(name, seed, duration).trace


def list_datasets() -> list[tuple[str, str]]:
    """(name, one-line description) of every dataset, in order."""
    return [(s.name, s.description) for s in DATASETS.values()]
