"""Running one cell: in this process, in a spawned worker process, or as a Ray task.

A cell travels to where it runs as a JSON *task* (plain data only: kind, key, parameters,
configuration and its inputs' folders), never as a Python object, so local workers and Ray
workers see exactly the same thing. The computation ``func(params, inputs, ctx) -> dict``
gets its dependencies' :class:`~lefo.reproduce.cache.CellResult` objects as ``inputs`` and
writes its own files into ``ctx.workdir``.

- local: :func:`run_local_task` computes into a temporary folder of the cache and commits it
  (``done`` last, then a rename), so the parent only learns *that* it finished;
- Ray: :func:`run_ray_task` computes in a scratch folder of the worker node and returns the
  result and the files as bytes; the driver commits them into the same cache
  (:meth:`~lefo.reproduce.cache.Cache.store_files`), so the cluster needs no shared disk.
"""

from __future__ import annotations

import ctypes
import json
import logging
import os
import shutil
import signal
import socket
import sys
import tempfile
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

from .cache import Cache, CellResult, atomic_write_text, read_json, to_jsonable
from .grid import Cell, Kind

__all__ = ["CellContext", "TaskSpec", "make_task", "run_local_task", "run_ray_task", "init_worker"]

log = logging.getLogger(__name__)

#: Seconds between two progress reports of a running cell (the bar does not need more).
PROGRESS_INTERVAL_S = 0.3


@dataclass
class CellContext:
    """What a computation gets besides its parameters and inputs.

    Attributes:
        workdir: folder for the cell's own files (it becomes the cache folder).
        key: the cell's configuration hash.
        label: the cell's readable name.
    """

    workdir: Path
    key: str
    label: str
    sink: Callable[[int, int, str], None] | None = None
    _last: float = field(default=0.0, repr=False)

    def progress(self, done: int, total: int, what: str = "") -> None:
        """Report ``done`` of ``total`` steps (throttled; the last step always goes through)."""
        if self.sink is None:
            return
        now = time.monotonic()
        if done < total and now - self._last < PROGRESS_INTERVAL_S:
            return
        self._last = now
        self.sink(int(done), int(total), what)


@dataclass(frozen=True)
class TaskSpec:
    """A cell as plain data (what :class:`~lefo.reproduce.cache.Cache` needs of a cell)."""

    kind: Kind
    key: str
    label: str
    params: dict[str, Any]
    config: dict[str, Any]
    inputs: dict[str, dict[str, str]]  # name -> {"kind", "key", "dir"}


def make_task(cell: Cell, cache: Cache, progress_file: Path | None, log_file: Path | None) -> str:
    """The JSON task of ``cell`` (its dependencies must be finished in ``cache``)."""
    return json.dumps({
        "kind": {"name": cell.kind.name, "func": cell.kind.func, "version": cell.kind.version,
                 "cost_s": cell.kind.cost_s},
        "key": cell.key, "label": cell.label, "params": cell.params, "config": cell.config,
        "inputs": {name: {"kind": dep.kind.name, "key": dep.key, "dir": str(cache.dir(dep))}
                   for name, dep in sorted(cell.deps.items())},
        "cache_root": str(cache.root),
        "progress_file": str(progress_file) if progress_file else None,
        "log_file": str(log_file) if log_file else None,
    }, sort_keys=True)


def _spec(task: dict[str, Any]) -> TaskSpec:
    return TaskSpec(kind=Kind(**task["kind"]), key=task["key"], label=task["label"],
                    params=task["params"], config=task["config"], inputs=task["inputs"])


def _load_input(info: dict[str, str], folder: Path) -> CellResult:
    return CellResult(key=info["key"], kind=info["kind"], result=read_json(folder / "result.json"),
                      meta=read_json(folder / "meta.json"), dir=folder)


def _file_sink(path: str | None) -> Callable[[int, int, str], None] | None:
    if not path:
        return None

    def sink(done: int, total: int, what: str) -> None:
        try:
            atomic_write_text(Path(path), json.dumps({"done": done, "total": total, "what": what}))
        except OSError:  # a Ray node without the driver's disk: no intra-cell progress
            pass

    return sink


def _limit_threads() -> None:
    if "torch" in sys.modules:
        sys.modules["torch"].set_num_threads(1)


def compute(spec: TaskSpec, inputs: dict[str, CellResult], workdir: Path,
            sink: Callable[[int, int, str], None] | None) -> tuple[dict[str, Any], dict[str, Any]]:
    """Run the computation of ``spec``; returns its JSON result and the run's metadata."""
    func = spec.kind.resolve()
    _limit_threads()
    ctx = CellContext(workdir=workdir, key=spec.key, label=spec.label, sink=sink)
    started = time.time()
    t0 = time.perf_counter()
    log.info("cell %s/%s start: %s", spec.kind.name, spec.key, spec.label)
    result = func(dict(spec.params), inputs, ctx)
    _limit_threads()  # the computation may have imported torch itself
    wall_s = time.perf_counter() - t0
    if not isinstance(result, dict):
        raise TypeError(f"{spec.kind.func} returned {type(result).__name__}; a cell must return a dict")
    result = to_jsonable(result)
    log.info("cell %s/%s done in %.2f s", spec.kind.name, spec.key, wall_s)
    meta = {"wall_s": wall_s, "host": socket.gethostname(), "pid": os.getpid(), "started": started,
            "label": spec.label}
    return result, meta


_PR_SET_PDEATHSIG = 1  # linux/prctl.h


def _die_with_parent(parent_pid: int) -> None:
    """End this worker when the process that started it ends, however it ends (SIGKILL included).

    Linux: the kernel sends SIGKILL when the parent dies (``prctl(PR_SET_PDEATHSIG)``);
    everywhere: a daemon thread checks once a second that the parent is still the one.
    """
    if sys.platform.startswith("linux"):
        try:
            ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL), 0, 0, 0)
        except (OSError, AttributeError):  # no libc prctl: the watchdog below still runs
            pass
    if os.getppid() != parent_pid:  # the parent died before the line above ran
        os._exit(1)

    def watch() -> None:
        while True:
            time.sleep(1.0)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, name="lefo-parent-watch", daemon=True).start()


def init_worker(log_file: str | None, level: int = logging.INFO, parent_pid: int | None = None) -> None:
    """Initializer of a spawned worker process: dies with ``parent_pid``, one thread per numeric library, a log file."""
    if parent_pid is not None:
        _die_with_parent(parent_pid)
    for var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS", "NUMBA_NUM_THREADS"):
        os.environ[var] = "1"
    if log_file:
        handler = logging.FileHandler(log_file, mode="a", encoding="utf-8")
        handler.setFormatter(logging.Formatter("%(asctime)s %(processName)s %(levelname)s %(name)s: %(message)s"))
        root = logging.getLogger("lefo")
        root.addHandler(handler)
        root.setLevel(level)


def run_local_task(task_json: str, sink: Callable[[int, int, str], None] | None = None) -> str:
    """Compute one task into the cache on this machine; returns ``{"key", "wall_s"}`` or ``{"error"}``.

    Errors come back as text (traceback included), not as exception objects.
    """
    task = json.loads(task_json)
    spec = _spec(task)
    cache = Cache(Path(task["cache_root"]))
    workdir = cache.new_workdir(spec)
    try:
        inputs = {name: _load_input(info, Path(info["dir"])) for name, info in spec.inputs.items()}
        result, meta = compute(spec, inputs, workdir, sink or _file_sink(task["progress_file"]))
        cache.commit(spec, workdir, result, meta)
        return json.dumps({"key": spec.key, "wall_s": meta["wall_s"]})
    except Exception as exc:  # reported by the runner; the cell stays unfinished
        shutil.rmtree(workdir, ignore_errors=True)
        log.error("cell %s/%s failed: %s", spec.kind.name, spec.key, exc)
        return json.dumps({"key": spec.key, "error": f"{type(exc).__name__}: {exc}",
                           "traceback": traceback.format_exc()})


def _read_files(folder: Path) -> dict[str, bytes]:
    skip = {"done", "result.json", "meta.json", "cell.json"}
    return {str(p.relative_to(folder)): p.read_bytes()
            for p in sorted(folder.rglob("*")) if p.is_file() and p.name not in skip}


def run_ray_task(task_json: str, input_files: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Body of a Ray task: inputs arrive as ``{name: {"result", "meta", "files"}}``; returns the same."""
    init_worker(None)
    task = json.loads(task_json)
    spec = _spec(task)
    scratch = Path(tempfile.mkdtemp(prefix="lefo-cell-"))
    try:
        inputs = {}
        for name, info in spec.inputs.items():
            folder = scratch / "inputs" / name
            payload = input_files[name]
            for rel, data in payload["files"].items():
                (folder / rel).parent.mkdir(parents=True, exist_ok=True)
                (folder / rel).write_bytes(data)
            folder.mkdir(parents=True, exist_ok=True)
            inputs[name] = CellResult(key=info["key"], kind=info["kind"], result=payload["result"],
                                      meta=payload["meta"], dir=folder)
        workdir = scratch / "out"
        workdir.mkdir()
        try:
            result, meta = compute(spec, inputs, workdir, _file_sink(task["progress_file"]))
        except Exception as exc:
            return {"error": f"{type(exc).__name__}: {exc}", "traceback": traceback.format_exc()}
        return {"result": result, "meta": meta, "files": _read_files(workdir)}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)


def ray_payload(result: CellResult) -> dict[str, Any]:
    """A finished cell as a Ray task's input: its result, metadata and files as bytes."""
    return {"result": result.result, "meta": result.meta, "files": _read_files(result.dir)}
