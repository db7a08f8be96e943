"""lefo: Leader-Follower (LeFo) haptic signal prediction for the Tactile Internet.

A haptic trace (:class:`Trace`) holds both sides of a teleoperation at 1 kHz: the human
operator's device and the remote robot, 9 features each (position m, velocity m/s, force N).
Every predictor belongs to one side and predicts the other side's next sample; concealment
replaces the samples a lossy link drops. docs/api.md walks through all of it.

Public API (``lefo.<name>``):

Data
    Trace               -- a trace: time (s), human (n, 9), robot (n, 9), frozen and read-only
    simulate            -- simulate a dataset by name, seed and duration (s): a Trace
    list_datasets       -- (name, description) of every simulated dataset
    read_trace          -- read a trace file (CSV, Parquet, npy folder, recorded archive)
    write_trace         -- write a trace file, atomically, by its suffix
Methods
    make_predictor      -- an unfitted Estimator of a registered method for one side
    Estimator           -- fit(trace), predict(windows), predict_series(trace), get_params(), streaming()
    methods             -- the names make_predictor, evaluate and conceal accept
    load                -- side -> fitted Estimator from a folder ``lefo train`` saved
    StreamingPredictor  -- one side's concealing receiver for a 1 kHz loop
Experiments
    evaluate            -- score methods on a trace's test part beside hold: an Evaluation
    conceal             -- conceal both receivers of a lossy link with every method: a Concealment
    Evaluation          -- evaluate's frozen result: to_frame(), to_json(), plot()
    Concealment         -- conceal's frozen result: to_frame(), to_json(), plot()
    mutual_information  -- the KSG estimate of I(X; Y) in nats
    accuracy            -- the paper's LeFo accuracy per feature
Errors
    LefoError           -- the base of every error lefo raises on purpose
    DataError           -- a trace, file or array is missing, malformed or unfit for its use
    ConfigError         -- an argument or configuration value is out of range or inconsistent
    CheckpointError     -- a checkpoint is missing, corrupt, truncated or of another layout
    MissingExtraError   -- an optional dependency is missing; names the pip install to run

Public names are imported lazily so that ``import lefo`` stays light (PyTorch loads only
when a network is used). Heavy optional parts are extras: ``pip install 'lefo[ray]'`` for
``lefo reproduce --backend ray``, ``'lefo[bench]'`` for ``lefo bench``, ``'lefo[test]'``.
"""

from __future__ import annotations

import importlib
from typing import Any

from . import _numba_cache

__version__ = "0.1.0"

_numba_cache.configure()  # before any kernel compiles: see _numba_cache for why

_EXPORTS = {
    "Trace": "lefo.trace",
    "simulate": "lefo.sim",
    "list_datasets": "lefo.sim",
    "read_trace": "lefo.io",
    "write_trace": "lefo.io",
    "make_predictor": "lefo.estimator",
    "Estimator": "lefo.estimator",
    "methods": "lefo.estimator",
    "load": "lefo.api",
    "StreamingPredictor": "lefo.realtime.streaming",
    "evaluate": "lefo.api",
    "conceal": "lefo.api",
    "Evaluation": "lefo.results",
    "Concealment": "lefo.results",
    "mutual_information": "lefo.mi",
    "accuracy": "lefo.metrics",
    "LefoError": "lefo.errors",
    "DataError": "lefo.errors",
    "ConfigError": "lefo.errors",
    "CheckpointError": "lefo.errors",
    "MissingExtraError": "lefo.errors",
}

#: Public functions that are also the names of a module: ``lefo.<name>`` is that module, made
#: callable as the function (see lefo._callable for why).
_CALLABLE_MODULES = ("conceal", "evaluate")

__all__ = ["__version__", *_EXPORTS]


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'lefo' has no attribute {name!r}")
    if name in _CALLABLE_MODULES:
        value = importlib.import_module(f"{__name__}.{name}")
    else:
        value = getattr(importlib.import_module(module), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(__all__)
