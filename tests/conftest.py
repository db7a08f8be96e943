"""Shared test fixtures: the synthetic traces the tests build (one place, known properties).

Each builder is a plain function (import it: ``from conftest import smooth_trace``) so a test
can choose its length and seed; all are deterministic for a given seed.
"""

from __future__ import annotations

import importlib.util
import os
from pathlib import Path

# One BLAS / OpenMP thread per test process, as lefo's own workers run (the suite runs two
# processes on two cores): threads beside a second worker oversubscribe the cores, and the
# ridge fits' 400 x 400 eigendecompositions ran 2x slower on two threads even on an idle core.
# The variables reach the commands the tests start; the user's own settings win.
for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import numpy as np  # noqa: E402
from threadpoolctl import threadpool_limits  # noqa: E402

# pytest's plugins load NumPy before this file, so its BLAS read none of them: limit it here
_threads = os.environ["OMP_NUM_THREADS"]
threadpool_limits(int(_threads) if _threads.isdigit() and int(_threads) > 0 else 1)

from lefo.trace import Trace  # noqa: E402


def trace_of(human: np.ndarray, robot: np.ndarray, name: str = "synthetic") -> Trace:
    """A trace of the given (n, 9) arrays at 1 kHz."""
    return Trace(time=np.arange(len(human)) / 1000.0, human=human, robot=robot, name=name)


def smooth_trace(n: int = 3000, seed: int = 0, scale: float = 1e-5) -> Trace:
    """A smooth random human signal (doubly integrated noise of std ``scale``) and a delayed
    (3 ticks), scaled (0.9), slightly noisy (std ``scale`` / 10) robot response."""
    rng = np.random.default_rng(seed)
    human = np.cumsum(np.cumsum(rng.normal(scale=scale, size=(n, 9)), axis=0), axis=0)
    robot = np.roll(human, 3, axis=0) * 0.9 + rng.normal(scale=scale / 10, size=(n, 9))
    return Trace(np.arange(n) / 1000.0, human, robot, name="smooth")


def sine_lag_trace(n: int = 1200, seed: int = 0) -> Trace:
    """Smooth coupled signals: the robot follows the human with a lag, plus a little noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    freqs = rng.uniform(0.5, 3.0, size=9)
    phase = rng.uniform(0, 2 * np.pi, size=9)
    human = np.sin(2 * np.pi * freqs * t[:, None] + phase) + 0.01 * rng.standard_normal((n, 9))
    robot = 0.8 * np.roll(human, 5, axis=0) + 0.01 * rng.standard_normal((n, 9))
    return Trace(time=t, human=human, robot=robot, name="synthetic")


def tiny_trace(n: int = 900, seed: int = 0) -> Trace:
    """Sines on positions and velocities, noisy forces (one zero half of the time), and a robot
    one sample behind the human plus noise."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    human = np.zeros((n, 9))
    for d in range(6):
        human[:, d] = np.sin(2 * np.pi * rng.uniform(1, 3) * t + rng.uniform(0, 6)) * 0.01
    human[:, 6:] = rng.standard_normal((n, 3)) * 0.1
    human[:, 8] = np.maximum(0, human[:, 2]) * 100.0  # a force that is zero half of the time
    robot = np.vstack([human[:1], human[:-1]]) + rng.standard_normal((n, 9)) * 1e-3
    return Trace(t, human, robot, name="tiny", seed=seed)


def delayed_trace(n: int = 3000, delay: int = 2, seed: int = 0) -> Trace:
    """A smooth human signal and a robot that repeats it ``delay`` samples later."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / 1000.0
    human = np.zeros((n, 9))
    for d in range(6):
        for f in rng.uniform(0.5, 4.0, 3):
            human[:, d] += rng.uniform(0.5, 1.0) * np.sin(2 * np.pi * f * t + rng.uniform(0, 6))
    robot = np.vstack([np.repeat(human[:1], delay, 0), human[:n - delay]])
    return Trace(t, human, robot, name="delayed", seed=seed)


def random_walk_trace(n: int = 3000, seed: int = 0) -> Trace:
    """Unpredictable increments, and a robot that follows the human at once: R(t) = H(t)."""
    rng = np.random.default_rng(seed)
    human = np.cumsum(rng.standard_normal((n, 9)), axis=0)
    return Trace(np.arange(n) / 1000.0, human, human.copy(), name="walk")


def random_trace(n: int = 120, seed: int = 0, force_zero: bool = False) -> Trace:
    """Two independent random walks (steps of 0.01); ``force_zero``: forces zero on both sides."""
    rng = np.random.default_rng(seed)
    human = np.cumsum(rng.standard_normal((n, 9)), axis=0) * 0.01
    robot = np.cumsum(rng.standard_normal((n, 9)), axis=0) * 0.01
    if force_zero:
        human[:, 6:] = 0.0
        robot[:, 6:] = 0.0
    return Trace(np.arange(n) / 1000.0, human, robot, name="random")


def noise_trace(n: int = 20) -> Trace:
    """White noise on both sides (seed 0), named "bad": a valid trace for the error tests."""
    rng = np.random.default_rng(0)
    return Trace(np.arange(n) / 1000.0, rng.normal(size=(n, 9)), rng.normal(size=(n, 9)), name="bad")


def magnitudes_trace(n: int = 300, seed: int = 1, name: str = "demo") -> Trace:
    """Values spanning many magnitudes (a lossy float format would show) and nested params."""
    rng = np.random.default_rng(seed)
    scale = np.array([1e-3, 1e-3, 1e-3, 1e-1, 1e-1, 1e-1, 1.0, 1.0, 1e2])
    return Trace(time=np.arange(n) / 1000.0, human=rng.normal(size=(n, 9)) * scale,
                 robot=rng.normal(size=(n, 9)) * scale / 3, name=name, seed=seed,
                 params={"scenario": "x", "stiffness_n_per_m": 1200.0, "nested": {"a": [1, 2]}})


def load_script(path: Path):
    """A script outside the package (scripts/, benchmarks/) imported as a module."""
    spec = importlib.util.spec_from_file_location(path.stem, path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
