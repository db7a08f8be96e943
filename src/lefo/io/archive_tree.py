"""The archive's folder tree ``Dataset/<condition>/<task>/`` and its task names.

The archive names tasks in CamelCase (``TappingMaxStiffnessZ``); lefo names datasets in
snake case (``tapping_max_stiffness_z``). :func:`dataset_name` maps one to the other and is
tolerant of case, separators and spacing, so ``reproduce`` can find a lefo dataset in a
user's archive. Conditions are compared the same way, with the archive's spelling
"Viscocity" treated as "Viscosity".
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from ..errors import DataError
from ..trace import Trace
from ._checks import ReadOptions
from .archive import CLIENT_SUFFIX, SERVER_SUFFIX, read_archive_pair

__all__ = ["ARCHIVE_TASKS", "ArchiveRecording", "dataset_name", "archive_task_name",
           "condition_key", "list_archive", "iter_archive", "read_archive"]

log = logging.getLogger(__name__)

#: The archive's task folders and the lefo datasets they correspond to.
ARCHIVE_TASKS: dict[str, str] = {
    "DragMaxStiffnessY": "drag_max_stiffness_y",
    "HorizontalMovementFast": "horizontal_movement_fast",
    "HorizontalMovementSlow": "horizontal_movement_slow",
    "TapAndHoldMaxStiffnessZFast": "tap_and_hold_max_stiffness_z_fast",
    "TapAndHoldMaxStiffnessZSlow": "tap_and_hold_max_stiffness_z_slow",
    "TappingMaxStiffnessYZ": "tapping_max_stiffness_yz",
    "TappingMaxStiffnessZ": "tapping_max_stiffness_z",
}

# Words of a CamelCase name: runs of capitals not followed by a lower-case letter ("YZ"),
# capitalised words ("Tapping"), lower-case words, digits.
_WORD = re.compile(r"[A-Z]+(?![a-z])|[A-Z][a-z]*|[a-z]+|[0-9]+")


def _key(name: str) -> str:
    return re.sub(r"[^a-z0-9]", "", name.lower())


_BY_KEY = {_key(k): v for k, v in ARCHIVE_TASKS.items()} | {_key(v): v for v in ARCHIVE_TASKS.values()}


def dataset_name(task: str) -> str:
    """lefo's dataset name of an archive task (or of any spelling of a dataset name).

    ``TappingMaxStiffnessZ``, ``tapping-max-stiffness-z`` and ``Tapping Max Stiffness Z`` all
    give ``tapping_max_stiffness_z``; names outside :data:`ARCHIVE_TASKS` are converted
    word by word (``HoldingStill`` → ``holding_still``).
    """
    known = _BY_KEY.get(_key(task))
    if known is not None:
        return known
    return "_".join(w.lower() for part in re.split(r"[^A-Za-z0-9]+", task) for w in _WORD.findall(part))


def archive_task_name(dataset: str) -> str | None:
    """The archive's task folder name of a lefo dataset, or ``None`` if the archive has none."""
    target = dataset_name(dataset)
    return next((k for k, v in ARCHIVE_TASKS.items() if v == target), None)


def condition_key(condition: str) -> str:
    """Comparable form of a condition name (``NoViscocity`` ≡ ``no_viscosity``)."""
    return _key(condition).replace("viscocity", "viscosity")


@dataclass(frozen=True)
class ArchiveRecording:
    """One recording found in an archive tree (files not yet read).

    Attributes:
        client, server: the pair's files.
        condition: first folder below ``Dataset/`` (e.g. ``NoViscocity``), or ``""``.
        task: the folder holding the pair (e.g. ``TappingMaxStiffnessZ``), or ``""``.
        stem: the file name without ``Client.csv``.
        name: ``condition/task/stem``, the name the trace gets.
        dataset: lefo's dataset name of the task (``tapping_max_stiffness_z``).
    """

    client: Path
    server: Path
    condition: str
    task: str
    stem: str
    name: str
    dataset: str


def _dataset_root(root: Path) -> Path:
    if not root.exists():
        raise DataError(f"{root}: no such folder (point at the archive's Dataset/ folder or its parent)")
    if not root.is_dir():
        raise DataError(f"{root}: expected the archive's Dataset/ folder, found a file")
    return root / "Dataset" if (root / "Dataset").is_dir() else root


def list_archive(root: str | os.PathLike, *, condition: str | None = None,
                 task: str | None = None) -> list[ArchiveRecording]:
    """Every Client/Server pair below ``root`` (``Dataset/`` or its parent), sorted by name.

    ``condition`` and ``task`` filter tolerantly (``task="tapping_max_stiffness_z"`` matches
    ``TappingMaxStiffnessZ``). A Client without its Server (or the reverse), no recordings
    at all, or filters that match nothing raise a :class:`DataError`.
    """
    base = _dataset_root(Path(root))
    found: list[ArchiveRecording] = []
    servers = {p for p in base.rglob(f"*{SERVER_SUFFIX}") if p.is_file()}
    for client in sorted(p for p in base.rglob(f"*{CLIENT_SUFFIX}") if p.is_file()):
        stem = client.name[: -len(CLIENT_SUFFIX)]
        server = client.with_name(stem + SERVER_SUFFIX)
        if server not in servers:
            raise DataError(f"{client}: its partner {server.name} is missing in {client.parent}; "
                            f"each recording needs *{CLIENT_SUFFIX} and *{SERVER_SUFFIX}")
        servers.discard(server)
        parts = client.relative_to(base).parts[:-1]
        cond = parts[0] if len(parts) >= 2 else ""
        tsk = parts[-1] if parts else ""
        name = "/".join([*parts, stem or tsk or "recording"])
        found.append(ArchiveRecording(client, server, cond, tsk, stem, name, dataset_name(tsk) if tsk else ""))
    if servers:
        orphan = sorted(servers)[0]
        partner = orphan.name[: -len(SERVER_SUFFIX)] + CLIENT_SUFFIX
        raise DataError(f"{orphan}: its partner {partner} is missing in {orphan.parent}; "
                        f"each recording needs *{CLIENT_SUFFIX} and *{SERVER_SUFFIX}")
    if not found:
        raise DataError(f"{base}: no recordings (*{CLIENT_SUFFIX} / *{SERVER_SUFFIX} pairs) found; "
                        "expected Dataset/<condition>/<task>/ folders")
    selected = [r for r in found
                if (condition is None or condition_key(r.condition) == condition_key(condition))
                and (task is None or (r.task and dataset_name(r.task) == dataset_name(task)))]
    if not selected:
        conditions = sorted({r.condition for r in found})
        tasks = sorted({r.task for r in found})
        raise DataError(f"{base}: no recording matches condition={condition!r}, task={task!r}; "
                        f"conditions here: {', '.join(conditions)}; tasks here: {', '.join(tasks)}")
    return selected


def iter_archive(root: str | os.PathLike, *, condition: str | None = None, task: str | None = None,
                 client_side: str = "human", sample_rate_hz: float = 1000.0,
                 options: ReadOptions | None = None) -> Iterator[tuple[ArchiveRecording, Trace]]:
    """Yield ``(recording, trace)`` one at a time (lazy: one trace in memory at once)."""
    for rec in list_archive(root, condition=condition, task=task):
        log.debug("reading %s", rec.name)
        trace = read_archive_pair(rec.client, client_side=client_side,
                                  sample_rate_hz=sample_rate_hz, name=rec.name, options=options)
        params = {**trace.params, "condition": rec.condition, "task": rec.task, "dataset": rec.dataset}
        yield rec, Trace(time=trace.time, human=trace.human, robot=trace.robot, name=trace.name,
                         sample_rate_hz=trace.sample_rate_hz, seed=None, params=params)


def read_archive(root: str | os.PathLike, *, condition: str | None = None, task: str | None = None,
                 client_side: str = "human", sample_rate_hz: float = 1000.0,
                 options: ReadOptions | None = None) -> list[Trace]:
    """Every recording below ``root`` as a trace named ``condition/task/stem``, sorted by name."""
    return [trace for _, trace in iter_archive(root, condition=condition, task=task, client_side=client_side,
                                               sample_rate_hz=sample_rate_hz, options=options)]
