"""The haptic trace: one time axis and the two aligned 9-feature signals.

A :class:`Trace` is what every other part of lefo consumes: the simulator makes one, the
readers load one, windows, training, evaluation, concealment and the report all take one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import DataError
from .features import FEATURES, N_FEATURES, SIDES

__all__ = ["Trace", "SPLIT_FRACTIONS"]

#: Chronological split used everywhere: 70 % train, 10 % validation, 20 % test.
SPLIT_FRACTIONS: tuple[float, float, float] = (0.7, 0.1, 0.2)


@dataclass(frozen=True, eq=False)
class Trace:
    """A haptic teleoperation trace.

    Attributes:
        time: (n,) seconds, strictly increasing.
        human: (n, 9) operator side: device position (m), velocity (m/s), displayed force (N).
        robot: (n, 9) remote side: proxy position (m), velocity (m/s), contact force (N).
        name: dataset or file name.
        sample_rate_hz: nominal sample rate (1000 Hz for every lefo trace).
        seed: the seed that made a simulated trace, ``None`` for recordings.
        params: the parameters that made it (scenario, physics, network), JSON-serialisable.
            Three keys have a meaning here (all optional, all kept by I/O and :meth:`slice`):
            ``"present"``: ``{"human": [feature names], "robot": [...]}``, the features the
            recording has (the others were declared absent: constant 0, never scored, see
            :meth:`present_mask`); ``"segments"``: the trials a dataset of many trials was joined
            from, ``[{"trial", "condition", "part", "start", "stop", ...}]`` in rows of this trace
            (history does not reach across a segment start, see :meth:`continuous_rows`);
            ``"split_rows"``: ``[a, b]``, the dataset's own train / validation / test boundaries
            (a split by trial), used by :meth:`split_indices` in place of the 70/10/20 fractions.
    """

    time: np.ndarray
    human: np.ndarray
    robot: np.ndarray
    name: str = "trace"
    sample_rate_hz: float = 1000.0
    seed: int | None = None
    params: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        where = f"trace {self.name!r}"
        time = np.array(self.time, dtype=np.float64, copy=True, order="C")  # own copy: never freeze the caller's array
        if time.ndim != 1:
            raise DataError(f"{where}: time must have shape (n,); got {time.shape}")
        n = time.shape[0]
        arrays = {}
        for side in SIDES:
            a = np.array(getattr(self, side), dtype=np.float64, copy=True, order="C")
            if a.ndim != 2 or a.shape[1] != N_FEATURES:
                raise DataError(
                    f"{where}: {side} must have shape (n, {N_FEATURES}) with columns "
                    f"{FEATURES[0]}..{FEATURES[-1]}; got shape {a.shape}"
                )
            if a.shape[0] != n:
                raise DataError(
                    f"{where}: {side} has {a.shape[0]} rows but time has {n}; "
                    "the two sides must be aligned on one time axis"
                )
            bad = ~np.isfinite(a)
            if bad.any():
                row, col = np.argwhere(bad)[0]
                raise DataError(
                    f"{where}: {side} {FEATURES[col]} at row {row} is {a[row, col]!r}; "
                    "expected a finite number (drop or interpolate the sample)"
                )
            a.setflags(write=False)
            arrays[side] = a
        if n and not np.isfinite(time).all():
            row = int(np.flatnonzero(~np.isfinite(time))[0])
            raise DataError(f"{where}: time at row {row} is {time[row]!r}; expected a finite number")
        if n > 1:
            dt = np.diff(time)
            if (dt <= 0).any():
                row = int(np.flatnonzero(dt <= 0)[0]) + 1
                raise DataError(
                    f"{where}: time must be strictly increasing; row {row} has "
                    f"{time[row]!r} after {time[row - 1]!r} (duplicate or out-of-order timestamp)"
                )
        if not (self.sample_rate_hz > 0):
            raise DataError(f"{where}: sample_rate_hz must be > 0; got {self.sample_rate_hz!r}")
        time.setflags(write=False)
        object.__setattr__(self, "time", time)
        object.__setattr__(self, "human", arrays["human"])
        object.__setattr__(self, "robot", arrays["robot"])
        object.__setattr__(self, "params", dict(self.params))
        self._check_layout(where, n)

    def _check_layout(self, where: str, n: int) -> None:
        present = self.params.get("present")
        if present is not None:
            if not isinstance(present, dict) or set(present) != set(SIDES):
                raise DataError(f"{where}: params['present'] must map both sides to feature names; got {present!r}")
            for side, names in present.items():
                bad = [f for f in names if f not in FEATURES] if isinstance(names, list) else [names]
                if bad or not names:
                    raise DataError(f"{where}: params['present'][{side!r}] must be a non-empty list of "
                                    f"{', '.join(FEATURES)}; got {names!r}")
        split = self.params.get("split_rows")
        if split is not None and not (isinstance(split, list) and len(split) == 2 and 0 < split[0] < split[1] < n):
            raise DataError(f"{where}: params['split_rows'] must be [a, b] with 0 < a < b < {n}; got {split!r}")
        for seg in self.params.get("segments", []):
            if not (0 <= seg["start"] < seg["stop"] <= n):
                raise DataError(f"{where}: segment {seg.get('trial')!r} rows {seg['start']}:{seg['stop']} "
                                f"lie outside the trace's {n} rows")

    def __len__(self) -> int:
        return int(self.time.shape[0])

    def __repr__(self) -> str:
        return f"Trace(name={self.name!r}, n={len(self)}, duration={self.duration:.3f} s, seed={self.seed})"

    @property
    def duration(self) -> float:
        """Seconds from the first to one sample past the last sample."""
        return len(self) / self.sample_rate_hz

    def side(self, side: str) -> np.ndarray:
        """The (n, 9) array of ``"human"`` or ``"robot"``."""
        if side not in SIDES:
            raise DataError(f"side must be one of {SIDES}; got {side!r}")
        return self.human if side == "human" else self.robot

    def present_mask(self, side: str) -> np.ndarray:
        """(9,) bool: the features of ``side`` the recording has (all of them unless declared absent)."""
        self.side(side)  # checks the name
        names = self.params.get("present", {}).get(side)
        if names is None:
            return np.ones(N_FEATURES, dtype=bool)
        return np.array([f in names for f in FEATURES], dtype=bool)

    def segment_starts(self) -> tuple[int, ...]:
        """The rows 0 … n − 1 where a segment (``params["segments"]``) begins, ascending (none for a
        trace of one piece)."""
        n = len(self)
        starts = {int(seg["start"]) for seg in self.params.get("segments", [])}
        return tuple(sorted(s for s in starts if 0 <= s < n))

    def trials(self) -> tuple[tuple[str, int, int], ...]:
        """(name, start, stop) of each trial a dataset was joined from (``params["segments"]``),
        in row order, clipped to the rows 0 … n; none for a trace of one piece."""
        n = len(self)
        out = []
        for seg in self.params.get("segments", []):
            start, stop = max(0, int(seg["start"])), min(n, int(seg["stop"]))
            if start < stop:
                out.append((str(seg.get("trial", f"rows {start}-{stop}")), start, stop))
        return tuple(sorted(out, key=lambda t: t[1]))

    def continuous_rows(self, lookback: int) -> np.ndarray:
        """(n,) bool: rows whose ``lookback`` previous rows lie in their own segment.

        All true for a trace of one piece (no ``"segments"``); for a dataset joined from trials,
        the first ``lookback`` rows of each segment are false: their history would reach into
        another trial. Training windows and scored rows keep to the true rows.
        """
        ok = np.ones(len(self), dtype=bool)
        for seg in self.params.get("segments", []):
            ok[seg["start"]:min(seg["start"] + lookback, seg["stop"])] = False
        return ok

    def slice(self, start: int, stop: int, name: str | None = None) -> "Trace":
        """Rows ``start:stop`` as a new trace (metadata kept; segments re-counted, the split dropped)."""
        start, stop, _ = slice(start, stop).indices(len(self))
        params = {k: v for k, v in self.params.items() if k != "split_rows"}
        if "segments" in params:
            params["segments"] = [{**seg, "start": max(seg["start"], start) - start,
                                   "stop": min(seg["stop"], stop) - start}
                                  for seg in params["segments"] if seg["stop"] > start and seg["start"] < stop]
        return Trace(
            time=self.time[start:stop], human=self.human[start:stop], robot=self.robot[start:stop],
            name=name or self.name, sample_rate_hz=self.sample_rate_hz, seed=self.seed,
            params=params,
        )

    def split_indices(self, fractions: tuple[float, float, float] = SPLIT_FRACTIONS) -> tuple[int, int]:
        """Row indices (a, b) where train = [0, a), validation = [a, b), test = [b, n).

        A dataset split by trial (``params["split_rows"]``) returns its own boundaries when the
        default fractions are asked for.
        """
        split = self.params.get("split_rows")
        if split is not None and tuple(fractions) == SPLIT_FRACTIONS:
            return int(split[0]), int(split[1])
        if len(fractions) != 3 or any(f <= 0 for f in fractions) or abs(sum(fractions) - 1) > 1e-9:
            raise DataError(f"split fractions must be three positive numbers summing to 1; got {fractions}")
        n = len(self)
        a = int(round(n * fractions[0]))
        b = int(round(n * (fractions[0] + fractions[1])))
        return a, b

    def split(self, fractions: tuple[float, float, float] = SPLIT_FRACTIONS) -> tuple["Trace", "Trace", "Trace"]:
        """Chronological train / validation / test parts (never shuffled: windows overlap)."""
        a, b = self.split_indices(fractions)
        return (self.slice(0, a, f"{self.name}[train]"), self.slice(a, b, f"{self.name}[val]"),
                self.slice(b, len(self), f"{self.name}[test]"))

    def require_length(self, n_min: int, purpose: str) -> None:
        """Raise a :class:`DataError` naming ``purpose`` when the trace has fewer than ``n_min`` rows."""
        if len(self) < n_min:
            raise DataError(
                f"trace {self.name!r} has {len(self)} samples; {purpose} needs at least {n_min} "
                f"(use a longer trace, or a smaller window / horizon)"
            )
