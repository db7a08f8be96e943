"""Offline loss concealment: each side's received stream through a lossy channel, concealed
by every method through the same :class:`~lefo.realtime.streaming.StreamingPredictor` path.

For a receiver (the human side receives the robot's samples; the robot side the human's):

1. the sender's stream passes the channel (:mod:`lefo.network.channel`): Bernoulli loss
   when the mean burst is 1 sample, Gilbert–Elliott otherwise, plus delay and jitter;
   optionally a Weber deadband (:mod:`lefo.network.deadband`, per feature group) decides
   which samples are sent at all;
2. the receiver plays row t out at tick t + lag, where lag = the playout delay (default: the
   channel's constant delay, so only jitter beyond it and losses cause concealment; 0 makes
   the predictor bridge the whole delay). A packet that arrived by then is used ("arrived");
   otherwise the method's prediction is ("concealed"); a packet arriving after its row
   resynchronises the window;
3. the signal the receiver actually used is scored against the true one with the field's
   metrics (:func:`lefo.metrics.evaluate_all`): over all rows, the arrived rows, the
   concealed rows, and the concealed rows by the length of the loss run they sit in
   (1, 2–5, 6–20, > 20 rows).

The first ``warmup`` rows are always delivered (every method starts from a full window),
and all methods see the same loss schedule (one seeded channel per direction).
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from ..errors import ConfigError, DataError
from ..features import GROUPS, N_FEATURES, OTHER_SIDE, SIDES
from ..trace import Trace
from .streaming import StreamingPredictor

__all__ = ["ConcealConfig", "ConcealResult", "BURST_CLASSES", "channel_config", "receiver_schedule",
           "conceal_stream", "conceal_trace", "run_lengths", "score"]

log = logging.getLogger(__name__)

#: Burst-length classes (inclusive row counts) for the concealed rows.
BURST_CLASSES: tuple[tuple[str, int, int], ...] = (("1", 1, 1), ("2-5", 2, 5), ("6-20", 6, 20), (">20", 21, 2**62))


@dataclass(frozen=True)
class ConcealConfig:
    """One concealment setting (both directions use it, with seeds ``seed`` and ``seed + 1``).

    loss_rate: long-run fraction of packets lost (0 … <1).
    burst_mean: mean loss-run length in packets; 1 → Bernoulli, > 1 → Gilbert–Elliott.
    delay_ms, jitter_ms: constant one-way delay and mean extra (uniform) jitter, ms.
    playout_ms: the receiver's deadline after the send time, ms (None: ``delay_ms``).
    deadband_k: Weber fraction per feature group (None: every sample is sent).
    deadband_floor: the deadband's absolute floor (signal units).
    warmup: first rows always delivered (≥ the largest window of the methods).
    max_lag: rows a late packet may trail and still resynchronise the window.
    """

    loss_rate: float = 0.1
    burst_mean: float = 1.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    playout_ms: float | None = None
    deadband_k: float | None = None
    deadband_floor: float = 0.0
    seed: int = 0
    warmup: int = 32
    max_lag: int = 32

    def __post_init__(self) -> None:
        if not (0.0 <= self.loss_rate < 1.0):
            raise ConfigError(f"loss rate must be in [0, 1); got {self.loss_rate!r} (give --loss as a fraction, e.g. 0.1)")
        if not (self.burst_mean >= 1.0):
            raise ConfigError(f"mean burst length must be >= 1 sample; got {self.burst_mean!r}")
        if self.playout_ms is not None and self.playout_ms < 0:
            raise ConfigError(f"playout delay must be >= 0 ms; got {self.playout_ms!r}")
        if self.warmup < 0 or self.max_lag < 1:
            raise ConfigError(f"warmup must be >= 0 and max_lag >= 1; got {self.warmup}, {self.max_lag}")

    @property
    def lag(self) -> int:
        """Playout delay in rows (1 kHz ticks)."""
        return int(round(self.delay_ms if self.playout_ms is None else self.playout_ms))

    @property
    def model(self) -> str:
        if self.loss_rate == 0.0:
            return "none"
        return "bernoulli" if self.burst_mean == 1.0 else "gilbert_elliott"

    def to_json(self) -> dict[str, Any]:
        return {"loss_rate": self.loss_rate, "burst_mean": self.burst_mean, "loss_model": self.model,
                "delay_ms": self.delay_ms, "jitter_ms": self.jitter_ms, "playout_ms": self.lag,
                "deadband_k": self.deadband_k, "deadband_floor": self.deadband_floor, "seed": self.seed,
                "warmup": self.warmup, "max_lag": self.max_lag}


def channel_config(config: ConcealConfig, direction: int):
    """The :class:`lefo.network.ChannelConfig` of one direction (0: robot → human, 1: human → robot)."""
    from ..network import ChannelConfig

    return ChannelConfig(delay_ms=config.delay_ms, jitter_ms=config.jitter_ms, loss=config.model,
                         loss_rate=config.loss_rate, burst_mean=config.burst_mean, seed=config.seed + direction)


def receiver_schedule(sender: np.ndarray, config: ConcealConfig, direction: int) -> tuple[np.ndarray, np.ndarray]:
    """(sent bool (n,), arrival int64 (n,) tick or −1) of the packets of one sender stream."""
    from ..network import Channel, deadband_mask
    from ..network.deadband import DeadbandConfig

    n = sender.shape[0]
    arrival = Channel(channel_config(config, direction)).schedule(n)
    sent = np.ones(n, dtype=bool)
    if config.deadband_k is not None:
        db = DeadbandConfig(k=config.deadband_k, floor=config.deadband_floor)
        sent = np.zeros(n, dtype=bool)
        for sl in GROUPS.values():  # a packet carries all nine features; any group may trigger it
            sent |= deadband_mask(sender[:, sl], db)
    w = min(config.warmup, n)
    arrival[:w] = np.arange(w) + config.lag  # warm-up rows arrive exactly at their deadline
    sent[:w] = True
    arrival[~sent] = -1
    return sent, arrival


def conceal_stream(predictor: StreamingPredictor, own: np.ndarray, remote: np.ndarray, arrival: np.ndarray,
                   lag: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Run one receiver over a stream: (used (n, 9), arrived bool (n,)).

    Packet i (remote row i) is handed to the predictor when the receiver reaches row
    ``arrival[i] − lag`` (never: −1); row r is committed after its deliveries.
    """
    n = own.shape[0]
    if remote.shape != own.shape or arrival.shape != (n,):
        raise DataError(f"own {own.shape}, remote {remote.shape} and arrival {arrival.shape} do not match")
    predictor.reset()
    due = np.where(arrival >= 0, arrival - lag, -1)
    order = np.argsort(np.where(due >= 0, due, np.iinfo(np.int64).max), kind="stable")
    order = order[due[order] >= 0]
    due_sorted = due[order]
    starts = np.searchsorted(due_sorted, np.arange(n + 1))
    used = np.empty((n, N_FEATURES))
    arrived = np.zeros(n, dtype=bool)
    for r in range(n):
        predictor.push_own(own[r])
        for k in range(starts[r], starts[r + 1]):
            i = order[k]
            predictor.receive(int(i), remote[i])
        arrived[r] = predictor.has_real(r)
        used[r] = predictor.commit()
    return used, arrived


def run_lengths(missing: np.ndarray) -> np.ndarray:
    """int (n,): for each missing row the length of the run of missing rows it is in (else 0)."""
    missing = np.asarray(missing, dtype=bool)
    out = np.zeros(missing.shape[0], dtype=np.int64)
    if not missing.any():
        return out
    edges = np.diff(np.concatenate([[0], missing.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    for a, b in zip(starts, stops):
        out[a:b] = b - a
    return out


def _json_floats(values: Any) -> list[float | None]:
    """A metric array as a JSON list; ±inf / NaN (e.g. PSNR of an exact match) become None."""
    return [float(v) if np.isfinite(v) else None for v in np.asarray(values, dtype=np.float64).ravel()]


def score(used: np.ndarray, true: np.ndarray, arrived: np.ndarray) -> dict[str, Any]:
    """Metrics of the used signal against the truth per subset (all, arrived, concealed, bursts)."""
    from ..metrics import evaluate_all

    runs = run_lengths(~arrived)
    subsets = {"all": np.ones(arrived.shape[0], dtype=bool), "arrived": arrived, "concealed": ~arrived}
    for label, lo, hi in BURST_CLASSES:
        subsets[f"burst {label}"] = (runs >= lo) & (runs <= hi)
    out: dict[str, Any] = {}
    for name, mask in subsets.items():
        count = int(mask.sum())
        entry: dict[str, Any] = {"rows": count}
        if count >= 2:
            metrics = evaluate_all(used[mask], true[mask])
            entry["metrics"] = {k: _json_floats(v) for k, v in metrics.items()}
            err = used[mask] - true[mask]
            entry["rmse_group"] = {g: float(np.sqrt(np.mean(err[:, sl] ** 2))) for g, sl in GROUPS.items()}
        out[name] = entry
    return out


@dataclass(frozen=True)
class ConcealResult:
    """Per receiving side and method: the used signal's scores, plus the channel statistics."""

    config: ConcealConfig
    trace_name: str
    rows: int
    scores: dict[str, dict[str, Any]]          # side → method → score(...)
    channel: dict[str, dict[str, Any]] = field(default_factory=dict)  # side → counts
    used: dict[str, dict[str, np.ndarray]] = field(default_factory=dict, repr=False)  # side → method → (n, 9)
    arrived: dict[str, np.ndarray] = field(default_factory=dict, repr=False)
    true: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    def to_json(self) -> dict[str, Any]:
        return {"trace": self.trace_name, "rows": self.rows, "config": self.config.to_json(),
                "channel": self.channel, "scores": self.scores}

    def summary_rows(self) -> list[dict[str, Any]]:
        """Flat rows (side, method, subset, rows, mean accuracies, per-group RMSE) for tables."""
        rows = []
        for side, methods in self.scores.items():
            for method, subsets in methods.items():
                for subset, entry in subsets.items():
                    row = {"receiver": side, "method": method, "subset": subset, "rows": entry["rows"]}
                    if "metrics" in entry:
                        for name in ("accuracy", "range_accuracy", "nrmse_accuracy"):
                            vals = [v for v in entry["metrics"].get(name, []) if v is not None]
                            if vals:
                                row[name] = float(np.mean(vals))
                        row.update({f"rmse_{g}": v for g, v in entry["rmse_group"].items()})
                    rows.append(row)
        return rows

    def to_markdown(self) -> str:
        head = (f"Concealment on {self.trace_name} ({self.rows} rows): loss {self.config.loss_rate:.0%} "
                f"({self.config.model}, mean burst {self.config.burst_mean:g}), delay {self.config.delay_ms:g} ms, "
                f"jitter {self.config.jitter_ms:g} ms, playout {self.config.lag} ms\n\n")
        cols = ["receiver", "method", "subset", "rows", "accuracy", "range_accuracy", "nrmse_accuracy",
                "rmse_position", "rmse_velocity", "rmse_force"]
        lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
        for row in self.summary_rows():
            cells = []
            for c in cols:
                v = row.get(c, "")
                cells.append(f"{v:.4g}" if isinstance(v, float) else str(v))
            lines.append("| " + " | ".join(cells) + " |")
        return head + "\n".join(lines) + "\n"


def conceal_trace(trace: Trace, predictors: Mapping[str, Mapping[str, StreamingPredictor]],
                  config: ConcealConfig, keep_signals: bool = False) -> ConcealResult:
    """Conceal both receivers of ``trace`` (usually its test part) with every method.

    ``predictors``: side → method name → StreamingPredictor of that side (its max_lag should
    be ≥ ``config.max_lag``). Returns scores per side and method.
    """
    n = len(trace)
    if n <= config.warmup + 1:
        raise DataError(f"trace {trace.name!r} has {n} rows; concealment needs more than the {config.warmup} warm-up rows")
    scores: dict[str, dict[str, Any]] = {}
    channel: dict[str, dict[str, Any]] = {}
    used_all: dict[str, dict[str, np.ndarray]] = {}
    arrived_all: dict[str, np.ndarray] = {}
    true_all: dict[str, np.ndarray] = {}
    for direction, side in enumerate(SIDES):
        if side not in predictors:
            continue
        own, remote = trace.side(side), trace.side(OTHER_SIDE[side])
        sent, arrival = receiver_schedule(remote, config, direction)
        eval_rows = slice(config.warmup, n)
        side_scores: dict[str, Any] = {}
        arrived_ref = None
        for method, sp in predictors[side].items():
            if sp.side != side:
                raise ConfigError(f"the {method} predictor given for the {side} receiver belongs to the {sp.side} side")
            if sp.spec.window > config.warmup:
                raise ConfigError(f"the {method} predictor's window ({sp.spec.window}) is longer than the "
                                  f"{config.warmup} warm-up rows; raise ConcealConfig.warmup")
            used, arrived = conceal_stream(sp, own, remote, arrival, config.lag)
            if arrived_ref is None:
                arrived_ref = arrived
            elif not np.array_equal(arrived, arrived_ref):
                raise AssertionError("methods saw different delivery patterns")  # same schedule by construction
            side_scores[method] = score(used[eval_rows], remote[eval_rows], arrived[eval_rows])
            if keep_signals:
                used_all.setdefault(side, {})[method] = used
            log.debug("%s receiver, %s: %d concealed of %d", side, method, sp.n_concealed, n)
        assert arrived_ref is not None
        lost = (arrival < 0) & sent
        from ..network import burst_lengths

        bursts = burst_lengths(~arrived_ref[eval_rows])
        late = (arrival >= 0) & (arrival - config.lag > np.arange(n))
        channel[side] = {"rows": n - config.warmup, "sent": int(sent[eval_rows].sum()),
                         "lost": int(lost[eval_rows].sum()), "late": int(late[eval_rows].sum()),
                         "concealed": int((~arrived_ref[eval_rows]).sum()),
                         "mean_burst": float(bursts.mean()) if bursts.size else 0.0,
                         "max_burst": int(bursts.max()) if bursts.size else 0}
        scores[side] = side_scores
        arrived_all[side] = arrived_ref
        true_all[side] = remote
    return ConcealResult(config=config, trace_name=trace.name, rows=n, scores=scores, channel=channel,
                         used=used_all, arrived=arrived_all, true=true_all)

