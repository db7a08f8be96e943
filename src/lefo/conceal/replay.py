"""Replay of a recorded trace with an information boundary: loss concealment where the loop cannot
be closed.

A recording was made without loss, so each side's own samples contain what a loss would have hidden
(the human's displayed force is the robot force it received; the robot's proxy followed the human
positions it received). During a loss run a receiver therefore sees its own samples only for the
features that do not depend on the lost stream (:class:`Boundary`):

- default, human side: it keeps its own position and velocity (the hand moves on its own), not its
  own force: in its place, the force its device would have shown — its own concealment of the
  robot's force at the tick before — where the force column is the rendered force (a mapping's
  ``[boundary] human_force = "displayed"``, the default, and the simulator's traces), or its value
  at the last row before the run where it is not (``"held"``: a hand-force sensor);
- default, robot side: none of its own samples until the run ends (its own rows stay at the last
  one before the run: the kernels read own rows up to ``o`` only).

Every row of the recording is one packet (no deadband), received at its own tick unless lost; a
receiver knows at once that a row is missing (sequence numbers) and conceals it with its kernel
through ``k_reset`` / ``k_observe`` / ``k_predict``; a concealment at tick t reads its own rows up
to t − 1 at most, as in the closed loop (and as the concealers are fitted). Losses are drawn per direction from the
channel's seeded Bernoulli or Gilbert–Elliott process.

A trace joined from several trials (``trace.params["segments"]``, e.g. a folder of recordings read
through a mapping) is replayed segment by segment: at each segment start both receivers restart
(``k_reset``, empty history, the first row received), so no window and no loss run spans a join;
the first :data:`RESTART_ROWS` rows of every segment are not scored (the receiver's history fills).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numba as nb
import numpy as np

from ..errors import ConfigError
from ..features import FEATURES, GROUPS, SIDES
from ..io.mapping import HUMAN_FORCE_KINDS
from ..network.channel import LOSS_MODELS, Channel, ChannelConfig
from ..trace import Trace
from .kernel import MAX_HORIZON, RING, ConcealKernel, fill_run, hold_kernel, k_observe, k_predict, k_reset
from .loop import WARMUP_S, _run_position
from .run import LoopRun, ReceiverRun

__all__ = ["Boundary", "replay_run", "replay_receiver", "segment_bounds", "DEFAULT_BOUNDARY", "RESTART_ROWS"]

#: Rows after a receiver's (re)start that are not scored: its history fills (more than any
#: registered concealer's window, 20 rows).
RESTART_ROWS = 64


@dataclass(frozen=True)
class Boundary:
    """Feature groups ("position", "velocity", "force") of its own rows a receiving side may not
    see during a loss run. A side that hides all three sees none of its own rows until the run ends;
    the human side's hidden force is replaced by its own concealment of the robot force (what its
    device showed), any other hidden feature by its value at the last row before the run."""

    human: tuple[str, ...] = ("force",)
    robot: tuple[str, ...] = ("position", "velocity", "force")
    #: the human side's hidden force: "displayed" (its own concealment), "held" (its last value), or
    #: None: as the trace says (``params["human_force"]``, from its mapping; "displayed" without one)
    human_force: str | None = None

    def __post_init__(self) -> None:
        if self.human_force not in (None, *HUMAN_FORCE_KINDS):
            raise ConfigError(f"Boundary.human_force must be one of {', '.join(HUMAN_FORCE_KINDS)} or None; "
                              f"got {self.human_force!r}")
        for side in SIDES:
            groups = tuple(getattr(self, side))
            bad = [g for g in groups if g not in GROUPS]
            if bad:
                raise ConfigError(f"Boundary.{side}: unknown feature group(s) {bad}; expected some of "
                                  f"{', '.join(GROUPS)}")
            object.__setattr__(self, side, groups)

    def mask(self, side: str) -> np.ndarray:
        """bool (9,): the own features hidden during a loss run."""
        m = np.zeros(len(FEATURES), dtype=np.bool_)
        for g in getattr(self, side):
            m[GROUPS[g]] = True
        return m

    def displayed(self, trace: Trace) -> bool:
        """Whether the human side's hidden force is replaced by its own concealment on ``trace``."""
        kind = self.human_force or trace.params.get("human_force", "displayed")
        if kind not in HUMAN_FORCE_KINDS:
            raise ConfigError(f"trace {trace.name!r}: params['human_force'] must be one of "
                              f"{', '.join(HUMAN_FORCE_KINDS)}; got {kind!r}")
        return kind == "displayed"

    def describe(self, trace: Trace | None = None) -> dict[str, Any]:
        out = {}
        shown = "its own concealment" if trace is None or self.displayed(trace) else "held"
        for side in SIDES:
            m = self.mask(side)
            out[side] = {"hidden_own_features": [f for f, h in zip(FEATURES, m) if h],
                         "during_a_loss_run": ("none of its own rows" if m.all() else
                                               "its own rows, hidden features replaced"
                                               + (f" (force: {shown})" if side == "human" else ""))}
        return out


DEFAULT_BOUNDARY = Boundary()


def replay_run(trace: Trace, kernels: dict[str, ConcealKernel] | None = None, *, loss: str = "gilbert_elliott",
               loss_rate: float = 0.1, burst_mean: float = 5.0, seed: int = 0,
               boundary: Boundary = DEFAULT_BOUNDARY, warmup_s: float = WARMUP_S) -> LoopRun:
    """Conceal the losses of a replayed recording, both receivers, behind ``boundary``."""
    if loss not in LOSS_MODELS:
        raise ConfigError(f"loss must be one of {', '.join(LOSS_MODELS)}; got {loss!r}")
    if not isinstance(boundary, Boundary):
        raise ConfigError(f"boundary must be a lefo.conceal.replay.Boundary; got {type(boundary).__name__}")
    n = len(trace)
    fwd_ss, bwd_ss = np.random.SeedSequence(int(seed)).spawn(2)
    kw = {"loss": loss, "loss_rate": loss_rate if loss != "none" else 0.0,
          "burst_mean": burst_mean if loss == "gilbert_elliott" else 1.0}
    channels = {"forward": ChannelConfig(seed=int(fwd_ss.generate_state(1)[0]), **kw),
                "backward": ChannelConfig(seed=int(bwd_ss.generate_state(1)[0]), **kw)}
    lost = {d: Channel(c).loss_mask(n) for d, c in channels.items()}
    bounds = segment_bounds(trace)
    for start, _ in bounds:  # a (re)start: the first row is the receivers' common start
        lost["forward"][start] = lost["backward"][start] = False
    scored = trace.time - trace.time[0] >= warmup_s
    for start, stop in bounds:  # the receiver's history fills after each (re)start
        scored[start:min(start + RESTART_ROWS, stop)] = False
    receivers, stats = {}, {}
    for side, direction in (("human", "backward"), ("robot", "forward")):
        kern = (kernels or {}).get(side) or hold_kernel(side)
        if kern.side != side:
            raise ConfigError(f"kernels[{side!r}] is a {kern.side}-side concealer ({kern.name})")
        own = trace.human if side == "human" else trace.robot
        rem = trace.robot if side == "human" else trace.human
        conc = side == "human" and boundary.displayed(trace)
        used = np.concatenate([replay_receiver(kern, own[a:b], rem[a:b], lost[direction][a:b], boundary.mask(side),
                                               conc) for a, b in bounds])
        receivers[side] = ReceiverRun(side=side, method=kern.name, used=used, true=rem, concealed=lost[direction],
                                      horizon=_run_position(lost[direction]), scored=scored)
        stats[direction] = {"scheme": "every row", "packets": int(n), "lost": int(lost[direction].sum()),
                            "channel": dataclasses.asdict(channels[direction])}
    config = {"trace": trace.name, "rows": int(n), "seed": int(seed), "loss": loss, "loss_rate": float(kw["loss_rate"]),
              "burst_mean": float(kw["burst_mean"]), "warmup_s": float(warmup_s),
              "segments": len(bounds), "restart_rows_unscored": RESTART_ROWS,
              "methods": {s: r.method for s, r in receivers.items()}}
    return LoopRun(mode="replay", trace=trace, receivers=receivers, reference=None, transport=stats,
                   boundary=boundary.describe(trace), config=config)


def segment_bounds(trace: Trace) -> list[tuple[int, int]]:
    """[(start, stop)] rows of each trial the trace was joined from, in order, covering every row
    (one piece: [(0, n)]); a receiver restarts at each start."""
    starts = sorted({0, *trace.segment_starts()})
    return list(zip(starts, [*starts[1:], len(trace)]))


def replay_receiver(kern: ConcealKernel, own: np.ndarray, rem: np.ndarray, lost: np.ndarray,
                    hidden: np.ndarray, force_from_concealment: bool) -> np.ndarray:
    """(n, 9) the remote rows one receiver used: real where received, else its concealment."""
    st, sw, si = kern.buffers()
    used = np.zeros_like(rem)
    _replay(kern.kind, kern.ip, kern.fp, kern.wp, st, sw, si, np.ascontiguousarray(own, dtype=np.float64),
            np.ascontiguousarray(rem, dtype=np.float64), np.ascontiguousarray(lost), hidden,
            bool(hidden.all()), force_from_concealment, used)
    return used


@nb.njit(cache=True, nogil=True)
def _replay(kind, ip, fp, wp, st, sw, si, own_rows, rem_rows, lost, hidden, hide_all, force_conc,
            used):  # pragma: no cover - compiled
    n = own_rows.shape[0]
    own = np.zeros((RING, 9))
    rem = np.zeros((RING, 9))
    out = np.zeros(9)
    k_reset(kind, ip, fp, wp, st, sw, si)
    j = 0
    o = 0
    for t in range(n):
        tt = t % RING
        if not lost[t]:
            for f in range(9):
                own[tt, f] = own_rows[t, f]
                rem[tt, f] = rem_rows[t, f]
            if t > 0 and lost[t - 1]:  # the run ended: its rows filled in, its own rows visible
                fill_run(rem, j, t)
                for q in range(j + 1, t):
                    for f in range(9):
                        if hide_all or not (force_conc and f >= 6 and hidden[f]):
                            own[q % RING, f] = own_rows[q, f]
            j = t
            o = t
            k_observe(kind, ip, fp, wp, st, sw, si, own, rem, j, o)
            for f in range(9):
                used[t, f] = rem_rows[t, f]
            continue
        if not hide_all:  # own row t with its hidden features replaced
            for f in range(9):
                if not hidden[f]:
                    own[tt, f] = own_rows[t, f]
                elif force_conc and f >= 6:
                    own[tt, f] = used[t - 1, f]  # the force its device showed
                else:
                    own[tt, f] = own_rows[j, f]
            o = t - 1  # a concealment at tick t reads own rows up to t − 1, as in the closed loop
        if t - j < MAX_HORIZON:  # beyond it: the last concealment is held
            k_predict(kind, ip, fp, wp, st, sw, si, own, rem, j, o, t, out)
        for f in range(9):
            rem[tt, f] = out[f]
            used[t, f] = out[f]
