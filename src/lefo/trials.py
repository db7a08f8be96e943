"""A dataset of many trials: one :class:`~lefo.trace.Trace` joined from them, split two ways.

Follow a folder of recordings: :func:`lefo.io.mapped.read_trials` gives one trace per trial;
:func:`join_trials` lays their parts end to end as train | validation | test and records
where each piece came from in ``params["segments"]`` and the boundaries in
``params["split_rows"]``, so everything downstream that calls ``trace.split()`` (training,
baselines, evaluation, concealment) works on the dataset unchanged. History never reaches
across a segment start: training windows and scored rows keep to
:meth:`Trace.continuous_rows`.

Split modes (a mapping's ``[split]``):

- ``chronological`` (default): every trial is split 70/10/20 in time (``fractions``), and the
  train parts of all trials, then their validation parts, then their test parts are joined:
  every trial and condition is in the test part.
- ``trials``: whole trials go to train, validation or test, named in the mapping
  (``train = [...]`` …) or drawn by ``seed`` (a permutation of the trials sorted by name;
  ``round(fraction × trials)`` each for validation and test, at least one, the rest train).

:func:`group_rows` gives the rows of each trial and each condition for per-trial and
per-condition results.
"""

from __future__ import annotations

import logging
from collections.abc import Sequence

import numpy as np

from .errors import ConfigError, DataError
from .features import SIDES
from .trace import Trace

__all__ = ["PARTS", "join_trials", "trial_parts", "group_rows", "scored_rows", "present_masks"]

log = logging.getLogger(__name__)

PARTS: tuple[str, str, str] = ("train", "validation", "test")


def trial_parts(names: Sequence[str], mode: str, fractions: tuple[float, float, float], seed: int,
                named: dict[str, tuple[str, ...]] | None, source: str = "mapping") -> dict[str, list[str]]:
    """Which trials go to which part (``mode == "trials"``), by name or by ``seed``."""
    names = sorted(names)
    if mode != "trials":
        raise ConfigError(f"trial_parts is for split.mode = 'trials'; got {mode!r}")
    if named is not None:
        parts = {p: list(named[p]) for p in PARTS}
        for part, listed in parts.items():
            unknown = [n for n in listed if n not in names]
            if unknown:
                raise ConfigError(f"{source}: split.{part}: trial {unknown[0]!r} is not in the folder; its trials "
                                  f"are {', '.join(names)}; fix the name")
        left = sorted(set(names) - {n for v in parts.values() for n in v})
        if left:
            log.info("%s: trials not named in any part are left out: %s", source, ", ".join(left))
        return parts
    if len(names) < 3:
        raise ConfigError(f"{source}: split.mode = 'trials' needs at least 3 trials (train, validation, test); "
                          f"found {len(names)}; use split.mode = 'chronological'")
    order = [names[i] for i in np.random.default_rng(seed).permutation(len(names))]
    n_val = max(1, int(round(fractions[1] * len(names))))
    n_test = max(1, int(round(fractions[2] * len(names))))
    if n_val + n_test >= len(names):
        n_val, n_test = 1, 1
    return {"test": order[:n_test], "validation": order[n_test:n_test + n_val], "train": order[n_test + n_val:]}


def _pieces(trials: list[Trace], mapping) -> dict[str, list[tuple[Trace, int]]]:
    """part -> [(piece, first row of the piece in its trial)]."""
    pieces: dict[str, list[tuple[Trace, int]]] = {p: [] for p in PARTS}
    if mapping.split_mode == "chronological":
        for t in trials:
            a, b = t.split_indices(mapping.fractions)
            for part, (lo, hi) in zip(PARTS, ((0, a), (a, b), (b, len(t)))):
                pieces[part].append((t.slice(lo, hi), lo))
        return pieces
    by_name = {t.name: t for t in trials}
    parts = trial_parts(list(by_name), "trials", mapping.fractions, mapping.seed, mapping.named, mapping.source)
    for part in PARTS:
        pieces[part] = [(by_name[n], 0) for n in parts[part]]
    return pieces


def join_trials(trials: list[Trace], mapping, *, name: str = "trials", window: int = 10) -> Trace:
    """One dataset from ``trials`` (same rate and present features), split by ``mapping``'s ``[split]``.

    Every piece must hold more than ``window`` rows (one full window and a target), else a
    :class:`DataError` names the trial and the fix.
    """
    if not trials:
        raise DataError("no trials to join")
    rate = trials[0].sample_rate_hz
    present = trials[0].params.get("present")
    for t in trials[1:]:
        if t.sample_rate_hz != rate or t.params.get("present") != present:
            raise DataError(f"trial {t.name!r} differs from {trials[0].name!r} in rate or present features; "
                            "read every trial through one mapping")
    pieces = _pieces(trials, mapping)
    segments, human, robot = [], [], []
    row = 0
    for part in PARTS:
        if not pieces[part]:
            raise DataError(f"{mapping.source}: the {part} part has no trial; name at least one (split.{part})")
        for piece, first in pieces[part]:
            if len(piece) <= window:
                raise DataError(
                    f"trial {piece.name!r}: its {part} part has {len(piece)} samples at {rate:g} Hz, too short for "
                    f"a window of {window} (needs at least {window + 1}); use longer trials, split.mode = 'trials' "
                    "in the mapping, or a smaller --window")
            segments.append({"trial": piece.name, "condition": piece.params.get("condition", "all"), "part": part,
                             "start": row, "stop": row + len(piece), "trial_row": int(first),
                             "file": piece.params.get("file")})
            human.append(piece.human)
            robot.append(piece.robot)
            row += len(piece)
    a = sum(len(p) for p, _ in pieces["train"])
    b = a + sum(len(p) for p, _ in pieces["validation"])
    first = trials[0].params
    params = {
        "source": "mapped-folder", "mapping": first.get("mapping"), "present": present, "segments": segments,
        "human_force": mapping.human_force,
        "split_rows": [a, b], "trials": len(trials),
        "split": {"mode": mapping.split_mode, "fractions": list(mapping.fractions), "seed": mapping.seed,
                  **{p: sorted({s["trial"] for s in segments if s["part"] == p}) for p in PARTS}},
        "resampling": {**first.get("resampling", {}),
                       "source_rates_hz": sorted({t.params.get("resampling", {}).get("source_rate_hz") for t in trials
                                                  if t.params.get("resampling")})},
        "columns": first.get("columns"),
    }
    return Trace(time=np.arange(row, dtype=np.float64) / rate, human=np.concatenate(human),
                 robot=np.concatenate(robot), name=name, sample_rate_hz=rate, seed=None, params=params)


def scored_rows(trace: Trace, start: int, lookback: int) -> np.ndarray:
    """(n − start,) bool: the rows from ``start`` on that are scored (full history in their segment)."""
    return trace.continuous_rows(lookback)[start:]


def group_rows(trace: Trace, start: int = 0) -> dict[str, dict[str, np.ndarray]]:
    """``{"trial": {name: rows}, "condition": {name: rows}}``: row indices from ``start`` on (relative to it).

    Empty for a trace of one piece; a single mapped file is its own trial and condition.
    """
    n = len(trace) - start
    segments = trace.params.get("segments")
    if not segments:
        if trace.params.get("source") == "mapped":
            rows = np.arange(n)
            return {"trial": {trace.params["trial"]: rows}, "condition": {trace.params["condition"]: rows}}
        return {}
    out: dict[str, dict[str, list[np.ndarray]]] = {"trial": {}, "condition": {}}
    for seg in segments:
        lo, hi = max(seg["start"], start) - start, seg["stop"] - start
        if hi <= lo:
            continue
        rows = np.arange(lo, hi)
        out["trial"].setdefault(seg["trial"], []).append(rows)
        out["condition"].setdefault(seg["condition"], []).append(rows)
    return {kind: {k: np.concatenate(v) for k, v in groups.items()} for kind, groups in out.items()}


def present_masks(trace: Trace) -> dict[str, np.ndarray]:
    """Per side, its (9,) present-feature mask."""
    return {side: trace.present_mask(side) for side in SIDES}
