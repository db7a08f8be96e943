"""A folder of training runs: ``DIR/manifest.json``, ``DIR/trace.parquet`` and
``DIR/run-XX/{human,robot}/`` checkpoints (one pair per seed).

The manifest records where the trace came from (a simulated dataset with its seed and
duration, or a file with its SHA-256), the trace's own fingerprint, the method, the
training config and the seeds. A copy of the trace is kept in the folder, so evaluation
reads exactly the samples training split, whatever happens to the source later.

:func:`read_manifest` is the one reader of ``manifest.json`` (the streaming receiver uses it
too); PyTorch is imported only by the functions that train or load networks, so reading a
manifest does not load it.
"""

from __future__ import annotations

import hashlib
import logging
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np

from . import _files
from .errors import CheckpointError, ConfigError, DataError
from .io import read_trace, write_trace
from .sim import simulate
from .trace import Trace

__all__ = ["MANIFEST", "TRACE_FILE", "RunSet", "load_source", "trace_fingerprint", "train_runs",
           "read_manifest", "read_runs", "find_siblings"]

log = logging.getLogger(__name__)

MANIFEST = "manifest.json"
TRACE_FILE = "trace.parquet"
FORMAT = "lefo-runs"
FORMAT_VERSION = 1


def trace_fingerprint(trace: Trace) -> str:
    """SHA-256 of the trace's samples (time, human, robot as float64)."""
    h = hashlib.sha256()
    for a in (trace.time, trace.human, trace.robot):
        h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
    return h.hexdigest()


def load_source(dataset: str | None = None, trace_path: str | os.PathLike | None = None,
                sim_seed: int = 0, duration_s: float | None = None, mapping: str | os.PathLike | None = None,
                window: int = 10) -> tuple[Trace, dict[str, Any]]:
    """The trace to train on and a JSON description of its source (exactly one of the two).

    ``mapping``: a mapping file (:mod:`lefo.io.mapping`) to read ``trace_path`` (a recording,
    or a folder of trials) through; ``window`` the history its trial parts must hold.
    """
    if (dataset is None) == (trace_path is None):
        raise ConfigError("give exactly one of a dataset name (--dataset) or a trace file (--trace)")
    if mapping is not None:
        if trace_path is None:
            raise ConfigError("--map reads a recording: give it with --trace FILE_OR_FOLDER, not --dataset")
        from .io.mapped import read_mapped

        path, map_path = Path(trace_path).resolve(), Path(mapping).resolve()
        trace = read_mapped(path, map_path, window=window)
        return trace, {"kind": "file", "path": str(path), "dataset": trace.name, "seed": None,
                       "mapping": str(map_path), "mapping_sha256": hashlib.sha256(map_path.read_bytes()).hexdigest()}
    if dataset is not None:
        trace = simulate(dataset, seed=sim_seed, duration=duration_s)
        return trace, {"kind": "dataset", "dataset": dataset, "seed": sim_seed, "duration_s": duration_s}
    path = Path(trace_path).resolve()
    trace = read_trace(path)
    return trace, {"kind": "file", "path": str(path), "dataset": trace.name, "seed": trace.seed}


@dataclass(frozen=True, eq=False)
class RunSet:
    """A read runs folder: its manifest, the trace, and (seed, human, robot) per run."""

    folder: Path
    manifest: dict[str, Any]
    trace: Trace
    runs: list[tuple[int, Any, Any]]

    @property
    def method(self) -> str:
        """Table name: the method, with the non-default target form / asymmetry appended."""
        cfg = self.manifest.get("config", {})
        name = self.manifest["method"]
        if cfg.get("target", "residual") != "residual":
            name += f"-{cfg['target']}"
        if not cfg.get("leader_sees_next", True):
            name += "-noleadnext"
        return name


def train_runs(trace: Trace, source: dict[str, Any], out: str | os.PathLike, runs: int = 1, seed: int = 0,
               method: str = "lefo", config: Any = None,
               progress: Callable[[int, int], Callable[[dict], None] | None] | None = None) -> Path:
    """Train ``runs`` pairs with seeds ``seed … seed+runs−1`` into ``out``; returns the folder.

    ``progress(run_index, seed)`` may return a per-iteration callback for that run.
    The manifest is rewritten after every finished run, so an interrupted job keeps its runs.
    """
    from .model.checkpoint import save_checkpoint  # deferred: PyTorch (see the module note)
    from .model.train import TrainConfig, train_pair

    if not isinstance(runs, int) or runs < 1:
        raise ConfigError(f"runs must be an integer >= 1; got {runs!r}")
    config = config or TrainConfig()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_trace(trace, out / TRACE_FILE)
    manifest: dict[str, Any] = {
        "format": FORMAT, "format_version": FORMAT_VERSION, "method": method, "source": source,
        "trace": {"name": trace.name, "samples": len(trace), "seed": trace.seed,
                  "sha256": trace_fingerprint(trace), "file": TRACE_FILE},
        "config": config.to_json(), "runs": [],
    }
    for i in range(runs):
        s = seed + i
        callback = progress(i, s) if progress else None
        result = train_pair(trace, config, seed=s, method=method, progress=callback)
        folder = out / f"run-{i:02d}"
        save_checkpoint(result.human, folder / "human")
        save_checkpoint(result.robot, folder / "robot")
        manifest["runs"].append({"name": folder.name, "seed": s,
                                 "best_iteration": result.history["best_iteration"],
                                 "best_value": result.history["best_value"],
                                 "stopped": result.history["stopped"]})
        _files.write_json(out / MANIFEST, manifest)
        log.info("run %d/%d (seed %d) saved to %s", i + 1, runs, s, folder)
    return out


def read_manifest(folder: str | os.PathLike) -> dict[str, Any]:
    """The manifest of the runs folder ``folder`` (checked: format, version, at least one run)."""
    path = Path(folder) / MANIFEST
    if not path.is_file():
        raise DataError(f"{path} is missing: {folder} is not a runs folder (make one with `lefo train --out {folder}`)")
    manifest = _files.read_versioned(path, FORMAT, FORMAT_VERSION, "runs manifest",
                                     f"retrain with `lefo train --out {folder}`")
    if not manifest.get("runs"):
        raise CheckpointError(f"{path} lists no finished runs")
    return manifest


def read_runs(folder: str | os.PathLike) -> RunSet:
    """Read a runs folder: manifest, trace (checked against its fingerprint), checkpoints."""
    from .model.checkpoint import load_checkpoint  # deferred: PyTorch (see the module note)

    folder = Path(folder)
    manifest = read_manifest(folder)
    trace = read_trace(folder / manifest["trace"]["file"])
    if trace_fingerprint(trace) != manifest["trace"]["sha256"]:
        raise CheckpointError(f"{folder / manifest['trace']['file']} differs from the trace the runs were trained on")
    runs = [(int(r["seed"]), load_checkpoint(folder / r["name"] / "human"),
             load_checkpoint(folder / r["name"] / "robot")) for r in manifest["runs"]]
    return RunSet(folder, manifest, trace, runs)


def find_siblings(folder: str | os.PathLike) -> list[Path]:
    """Other runs folders beside ``folder`` trained on the same trace (e.g. the mse ablation)."""
    folder = Path(folder).resolve()
    sha = read_manifest(folder)["trace"]["sha256"]
    found = []
    for other in sorted(folder.parent.iterdir()):
        if other == folder or not (other / MANIFEST).is_file():
            continue
        try:
            if read_manifest(other)["trace"]["sha256"] == sha:
                found.append(other)
        except (DataError, CheckpointError, KeyError):
            continue
    return found
