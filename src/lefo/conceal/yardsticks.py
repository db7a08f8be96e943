"""The field's yardsticks of concealment, computed from one :class:`~lefo.conceal.run.LoopRun`.

For every receiver (one side, one method) of a run, on its scored rows (after warm-up):

- **RMSE per feature group** (position m, velocity m/s, force N) of the values the receiver
  used against the remote side's true rows, on the concealed rows and on all scored rows.
  Its ratio to hold's in the same setting (:func:`ratio_to_hold`) is the headline figure.
- **JND fraction**: the fraction of concealed rows whose error is below the just-noticeable
  difference. Velocity and force use the Weber rule of the deadband
  (:mod:`lefo.network.deadband`, the parameters of :class:`lefo.sim.link.LinkParams`) on the
  *true* vector of the group: ‖used − true‖₂ ≤ max(k·‖true‖₂, floor); position an absolute
  threshold, ‖used − true‖₂ ≤ ``position_m`` (1 mm by default).
- **Error against horizon**: the RMSE at the k-th concealed row of a loss run, k = 1 … 200,
  per group, with the number of rows behind each value.
- **Per trial** (a recording joined from trials, :meth:`lefo.trace.Trace.trials`): the RMSE per
  group on each trial's concealed rows, so a table can say on how many trials a method beats
  hold, and how far above it the worst one is.
- **The paper's accuracy** (:func:`lefo.metrics.accuracy`) over the features that vary in the
  scored rows of the true remote signal (and that the recording has); any other feature is listed
  in ``constant_features`` and left out of the mean (never scored 0 % or 100 %).

For a closed-loop run (it carries the loss-free reference), also:

- the **force the operator felt** (the human row's force) against the reference run's, RMSE N;
- the **robot's tracking error**: RMSE of ‖robot position − human position‖ (m), beside the
  reference run's;
- a **passivity observer** at each port (Hannaford & Ryu 2002): the energy the teleoperator
  took in there, E(t) = −Σ_{s ≤ t} F(s)·v(s)·Δt (J), F and v that side's force and velocity
  rows (at the human port F is the force the device displays on the hand, so E is the work the
  hand did on the device). E < 0 means the system generated energy; ``generated_j`` = max(0,
  −min_t E(t)). The discrete loop is not passive by this measure even without loss, so a
  concealment is flagged **active** when it generates more than ``active_margin_j`` beyond
  the loss-free reference at that port.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError, DataError
from ..features import FEATURES, GROUPS, SIDES
from ..metrics import accuracy, scored_features
from ..network.deadband import DeadbandConfig
from ..sim.link import LinkParams
from .run import LoopRun, ReceiverRun

__all__ = ["JndConfig", "TrialError", "ReceiverYardsticks", "PortEnergy", "LoopYardsticks", "ClosedLoopYardsticks",
           "MAX_K", "yardsticks", "receiver_yardsticks", "ratio_to_hold", "port_energy", "EXACT_RMSE"]

#: Horizons of the error-against-horizon curve: k = 1 … MAX_K (ms at 1 kHz).
MAX_K = 200
_GROUPS = tuple(GROUPS)  # ("position", "velocity", "force")
_LINK = LinkParams()


@dataclass(frozen=True)
class JndConfig:
    """Just-noticeable differences and the passivity flag's margin.

    position_m: absolute position threshold (m): 1 mm, about the fingertip's position
        resolution; a stated choice, not a Weber rule (positions have no natural zero).
    velocity: Weber fraction and floor (m/s) — the forward deadband's (10 %, 0.01 m/s).
    force: Weber fraction and floor (N) — the backward deadband's (10 %, 0.05 N).
    active_margin_j: energy (J) a concealment may generate beyond the loss-free reference at
        a port before it is flagged active (1 mJ).
    """

    position_m: float = 1e-3
    velocity: DeadbandConfig = _LINK.velocity_deadband
    force: DeadbandConfig = _LINK.force_deadband
    active_margin_j: float = 1e-3

    def __post_init__(self) -> None:
        for name in ("position_m", "active_margin_j"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v) or v < 0:
                raise ConfigError(f"JndConfig.{name} must be a finite number >= 0; got {v!r}")
        for name in ("velocity", "force"):
            if not isinstance(getattr(self, name), DeadbandConfig):
                raise ConfigError(f"JndConfig.{name} must be a DeadbandConfig (Weber k, floor); "
                                  f"got {type(getattr(self, name)).__name__}")

    def to_json(self) -> dict[str, Any]:
        return {"position_m": self.position_m, "velocity": {"k": self.velocity.k, "floor_m_s": self.velocity.floor},
                "force": {"k": self.force.k, "floor_n": self.force.floor}, "active_margin_j": self.active_margin_j}


def _nan_to_none(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


@dataclass(frozen=True)
class TrialError:
    """One trial's concealed rows (scored ones) and their RMSE per group (NaN if none)."""

    trial: str
    start: int   # first row of the trial in the run
    stop: int
    rows_concealed: int
    rmse: dict[str, float]

    def to_json(self) -> dict[str, Any]:
        return {"trial": self.trial, "start": self.start, "stop": self.stop, "rows_concealed": self.rows_concealed,
                "rmse": {g: _nan_to_none(v) for g, v in self.rmse.items()}}


@dataclass(frozen=True, eq=False)
class ReceiverYardsticks:
    """The yardsticks of one receiver (see the module docstring); NaN where no row counts."""

    side: str
    method: str
    rows_scored: int
    rows_concealed: int          # concealed among the scored rows
    rmse_concealed: dict[str, float]
    rmse_all: dict[str, float]
    jnd_fraction: dict[str, float]   # of the concealed rows
    horizon_rmse: np.ndarray = field(repr=False)   # (MAX_K, 3): row k − 1, columns position/velocity/force
    horizon_count: np.ndarray = field(repr=False)  # (MAX_K,) rows at each horizon
    accuracy_concealed: float = math.nan  # mean over the varying features
    accuracy_all: float = math.nan
    accuracy_features: dict[str, dict[str, float]] = field(default_factory=dict)
    constant_features: tuple[str, ...] = ()
    trials: tuple[TrialError, ...] = ()  # a run over a recording joined from trials: one per trial

    def to_json(self) -> dict[str, Any]:
        last = int(np.flatnonzero(self.horizon_count)[-1]) + 1 if self.horizon_count.any() else 0
        return {
            "side": self.side, "method": self.method, "rows_scored": self.rows_scored,
            "rows_concealed": self.rows_concealed,
            "rmse_concealed": {g: _nan_to_none(v) for g, v in self.rmse_concealed.items()},
            "rmse_all": {g: _nan_to_none(v) for g, v in self.rmse_all.items()},
            "jnd_fraction": {g: _nan_to_none(v) for g, v in self.jnd_fraction.items()},
            "accuracy_concealed": _nan_to_none(self.accuracy_concealed),
            "accuracy_all": _nan_to_none(self.accuracy_all),
            "accuracy_features": {f: {k: _nan_to_none(v) for k, v in d.items()} for f, d in self.accuracy_features.items()},
            "constant_features": list(self.constant_features),
            "trials": [t.to_json() for t in self.trials],
            "horizon": {"count": self.horizon_count[:last].tolist(),
                        **{g: [_nan_to_none(v) for v in self.horizon_rmse[:last, i]] for i, g in enumerate(_GROUPS)}},
        }


@dataclass(frozen=True)
class PortEnergy:
    """Passivity observer at one port (J); see the module docstring for the sign."""

    side: str
    final_j: float            # E at the last row
    generated_j: float        # max(0, −min_t E(t))
    reference_generated_j: float
    active: bool              # generated beyond the reference by more than the margin


@dataclass(frozen=True)
class ClosedLoopYardsticks:
    """What a closed-loop run did to both ends, against its loss-free reference."""

    felt_force_rmse_n: float          # human force row vs the reference's, RMSE of the 3-vector norm
    felt_force_max_n: float           # its largest deviation
    tracking_rmse_m: float            # ‖robot position − human position‖, RMS
    reference_tracking_rmse_m: float
    ports: dict[str, PortEnergy]

    @property
    def active(self) -> bool:
        return any(p.active for p in self.ports.values())

    def to_json(self) -> dict[str, Any]:
        return {"felt_force_rmse_n": self.felt_force_rmse_n, "felt_force_max_n": self.felt_force_max_n,
                "tracking_rmse_m": self.tracking_rmse_m, "reference_tracking_rmse_m": self.reference_tracking_rmse_m,
                "active": self.active, "ports": {s: p.__dict__.copy() for s, p in self.ports.items()}}


@dataclass(frozen=True, eq=False)
class LoopYardsticks:
    """Every receiver's yardsticks of one run, and (closed loop) the loop's."""

    mode: str
    receivers: tuple[ReceiverYardsticks, ...]
    closed_loop: ClosedLoopYardsticks | None
    jnd: JndConfig
    config: dict[str, Any]

    def receiver(self, side: str, method: str | None = None) -> ReceiverYardsticks:
        for r in self.receivers:
            if r.side == side and (method is None or r.method == method):
                return r
        raise KeyError(f"no receiver {side!r}/{method!r} in this run; it has "
                       + ", ".join(f"{r.side}/{r.method}" for r in self.receivers))

    def to_json(self) -> dict[str, Any]:
        return {"mode": self.mode, "jnd": self.jnd.to_json(), "config": self.config,
                "receivers": [r.to_json() for r in self.receivers],
                "closed_loop": None if self.closed_loop is None else self.closed_loop.to_json()}


#: Below this RMSE (in the group's unit: m, m/s, N) hold is exact up to round-off: a ratio to it
#: would be noise over noise (1e16 was seen where hold's error was 1e-20 m), so it is undefined.
EXACT_RMSE = 1e-9


def ratio_to_hold(value: float, hold: float) -> float:
    """value / hold, with 0 / 0 = 1 (both exact) and x / 0 = inf; NaN if either is NaN, and NaN
    (undefined, left out of every mean) when hold is exact up to round-off (< EXACT_RMSE) but
    the value is not."""
    if math.isnan(value) or math.isnan(hold):
        return math.nan
    if hold == 0.0:
        return 1.0 if value == 0.0 else math.inf
    if abs(hold) < EXACT_RMSE:
        return 1.0 if abs(value) < EXACT_RMSE else math.nan
    return float(value) / float(hold)


def _rmse_groups(err: np.ndarray) -> dict[str, float]:
    """(m, 9) errors → RMSE per group over the m rows and the group's 3 features (NaN if m = 0)."""
    if err.shape[0] == 0:
        return {g: math.nan for g in _GROUPS}
    return {g: float(np.sqrt(np.mean(err[:, sl] ** 2))) for g, sl in GROUPS.items()}


def _jnd(used: np.ndarray, true: np.ndarray, jnd: JndConfig) -> dict[str, float]:
    """Fraction of rows within the JND, per group (NaN if no row)."""
    if used.shape[0] == 0:
        return {g: math.nan for g in _GROUPS}
    out = {}
    for g, sl in GROUPS.items():
        err = np.linalg.norm(used[:, sl] - true[:, sl], axis=1)
        if g == "position":
            thr = np.full_like(err, jnd.position_m)
        else:
            db = jnd.velocity if g == "velocity" else jnd.force
            thr = np.maximum(db.k * np.linalg.norm(true[:, sl], axis=1), db.floor)
        out[g] = float(np.mean(err <= thr))  # the deadband sends when err > thr: within = not sent
    return out


def _horizon(err: np.ndarray, k: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(MAX_K, 3) RMSE per group at horizon k = 1 … MAX_K and the (MAX_K,) row counts."""
    keep = (k >= 1) & (k <= MAX_K)
    idx = k[keep] - 1
    count = np.bincount(idx, minlength=MAX_K).astype(np.int64)
    out = np.full((MAX_K, len(_GROUPS)), np.nan)
    for i, sl in enumerate(GROUPS.values()):
        sq = (err[keep][:, sl] ** 2).mean(axis=1)  # (m,) mean square over the group's features
        total = np.bincount(idx, weights=sq, minlength=MAX_K)
        with np.errstate(invalid="ignore", divide="ignore"):
            out[:, i] = np.where(count > 0, np.sqrt(total / np.maximum(count, 1)), np.nan)
    return out, count


def _accuracy(used: np.ndarray, true: np.ndarray, scored: np.ndarray, concealed: np.ndarray,
              present: np.ndarray | None):
    """Per-feature LeFo accuracy on the concealed and on the scored rows, scored features only
    (:func:`lefo.metrics.scored_features`: present in the recording and varying in the scored rows)."""
    varying = scored_features(true[scored], present)
    constant = tuple(FEATURES[i] for i in np.flatnonzero(~varying))
    per: dict[str, dict[str, float]] = {}
    means = {}
    for subset, mask in (("concealed", scored & concealed), ("all", scored)):
        cols = np.flatnonzero(varying)
        if not mask.any() or cols.size == 0:
            vals = np.full(cols.size, np.nan)
        else:
            vals = accuracy(used[mask][:, cols], true[mask][:, cols])
        for c, v in zip(cols, vals):
            per.setdefault(FEATURES[c], {})[subset] = float(v)
        means[subset] = float(np.mean(vals)) if vals.size and np.isfinite(vals).all() else math.nan
    return means, per, constant


def _check_receiver(rr: ReceiverRun) -> None:
    """Shapes and the horizon are checked by ReceiverRun itself; here: values a metric can use."""
    if not (np.isfinite(rr.used).all() and np.isfinite(rr.true).all()):
        row = int(np.flatnonzero(~(np.isfinite(rr.used).all(axis=1) & np.isfinite(rr.true).all(axis=1)))[0])
        raise DataError(f"receiver {rr.side}/{rr.method}: row {row} of used/true is not finite "
                        "(the concealer produced NaN or inf)")


def _trial_errors(err: np.ndarray, mask: np.ndarray, trials: tuple[tuple[str, int, int], ...]) -> tuple[TrialError, ...]:
    """Each trial's RMSE per group over its rows in ``mask`` (none for fewer than two trials)."""
    if len(trials) < 2:
        return ()
    out = []
    for name, start, stop in trials:
        m = mask[start:stop]
        out.append(TrialError(trial=name, start=start, stop=stop, rows_concealed=int(m.sum()),
                              rmse=_rmse_groups(err[start:stop][m])))
    return tuple(out)


def receiver_yardsticks(rr: ReceiverRun, jnd: JndConfig = JndConfig(),
                        present: np.ndarray | None = None,
                        trials: tuple[tuple[str, int, int], ...] = ()) -> ReceiverYardsticks:
    """The yardsticks of one receiver (see the module docstring); ``present`` (9,) bool: the remote
    features the recording has (all by default); ``trials``: (name, start, stop) of the trials the
    run's rows were joined from (:meth:`lefo.trace.Trace.trials`), scored one by one when two or more."""
    _check_receiver(rr)
    used = np.asarray(rr.used, dtype=np.float64)
    true = np.asarray(rr.true, dtype=np.float64)
    scored = np.asarray(rr.scored, dtype=bool)
    concealed = np.asarray(rr.concealed, dtype=bool)
    err = used - true
    mask = scored & concealed
    horizon = np.where(scored, np.asarray(rr.horizon, dtype=np.int64), 0)
    h_rmse, h_count = _horizon(err, horizon)
    means, per, constant = _accuracy(used, true, scored, concealed, present)
    return ReceiverYardsticks(
        side=rr.side, method=rr.method, rows_scored=int(scored.sum()), rows_concealed=int(mask.sum()),
        rmse_concealed=_rmse_groups(err[mask]), rmse_all=_rmse_groups(err[scored]),
        jnd_fraction=_jnd(used[mask], true[mask], jnd), horizon_rmse=h_rmse, horizon_count=h_count,
        accuracy_concealed=means["concealed"], accuracy_all=means["all"], accuracy_features=per,
        constant_features=constant, trials=_trial_errors(err, mask, trials))


def port_energy(force: np.ndarray, velocity: np.ndarray, dt_s: float) -> np.ndarray:
    """E(t) = −Σ_{s ≤ t} F(s)·v(s)·Δt (J), the energy the port took in; (n, 3) N and m/s → (n,)."""
    return -np.cumsum(np.einsum("ij,ij->i", force, velocity)) * dt_s


def _generated(e: np.ndarray) -> float:
    return float(max(0.0, -float(e.min()))) if e.size else 0.0


def _closed_loop(run: LoopRun, scored: np.ndarray, jnd: JndConfig) -> ClosedLoopYardsticks:
    tr, ref = run.trace, run.reference
    if len(ref) != len(tr):
        raise DataError(f"closed-loop run: the reference has {len(ref)} rows, the run {len(tr)}; they must align")
    f = GROUPS["force"]
    p = GROUPS["position"]
    v = GROUPS["velocity"]
    felt = np.linalg.norm(tr.human[scored, f] - ref.human[scored, f], axis=1)
    track = np.linalg.norm(tr.robot[scored, p] - tr.human[scored, p], axis=1)
    ref_track = np.linalg.norm(ref.robot[scored, p] - ref.human[scored, p], axis=1)
    dt = 1.0 / tr.sample_rate_hz
    ports = {}
    for side in SIDES:
        e = port_energy(tr.side(side)[:, f], tr.side(side)[:, v], dt)
        e_ref = port_energy(ref.side(side)[:, f], ref.side(side)[:, v], dt)
        gen, gen_ref = _generated(e), _generated(e_ref)
        ports[side] = PortEnergy(side=side, final_j=float(e[-1]) if e.size else 0.0, generated_j=gen,
                                 reference_generated_j=gen_ref, active=gen > gen_ref + jnd.active_margin_j)

    def rms(x: np.ndarray) -> float:
        return float(np.sqrt(np.mean(x**2))) if x.size else math.nan

    return ClosedLoopYardsticks(felt_force_rmse_n=rms(felt), felt_force_max_n=float(felt.max()) if felt.size else math.nan,
                                tracking_rmse_m=rms(track), reference_tracking_rmse_m=rms(ref_track), ports=ports)


def yardsticks(run: LoopRun, jnd: JndConfig = JndConfig()) -> LoopYardsticks:
    """Every yardstick of ``run`` (see the module docstring)."""
    if run.mode not in ("closed-loop", "replay"):
        raise DataError(f"LoopRun.mode must be 'closed-loop' or 'replay'; got {run.mode!r}")
    if not run.receivers:
        raise DataError("the run has no receiver to measure")
    trials = run.trace.trials()
    recs = tuple(receiver_yardsticks(rr, jnd, run.trace.present_mask(rr.remote), trials)
                 for rr in run.receivers.values())
    loop = None
    if run.mode == "closed-loop":
        if run.reference is None:
            raise DataError("a closed-loop run must carry its loss-free reference (LoopRun.reference is None)")
        scored = np.ones(len(run.trace), dtype=bool)
        for rr in run.receivers.values():
            scored &= rr.scored
        loop = _closed_loop(run, scored, jnd)
    return LoopYardsticks(mode=run.mode, receivers=recs, closed_loop=loop, jnd=jnd, config=dict(run.config))
