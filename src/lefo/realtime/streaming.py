"""The streaming predictor: one side's receiver that conceals missing remote samples.

A :class:`StreamingPredictor` belongs to one side (``spec.side``) and keeps ring buffers of
both sides' rows: its own (always known locally) and the remote side's (received, or
concealed). Rows are numbered by the sender's sequence number t. Per row:

1. ``push_own(sample)``: the local side's sample of row t;
2. ``receive(seq, sample)``: any remote packets that came in (on time: seq = t; late:
   seq < t; early: seq > t); ``push_remote(sample)`` is ``receive(t, sample)``;
3. ``commit()``: the remote value the receiver uses for row t — the real sample if it has
   arrived, else the prediction (concealment) — and advance to row t + 1.

``step(own, remote_or_None)`` does all three for the common case. A 1 kHz loop may call
``prepare()`` between 1 and 2 (before the tick's deadline, when every input of row t is
known): the concealment is then computed ahead and ``commit`` reuses it unless a late
sample or a new own sample changed the windows in between.

The windows mirror :class:`lefo.windows.WindowSpec` exactly: predicting remote row t, the
human side (leader) sees its own rows t−w+1 … t (its own next move) and the robot's rows
t−w … t−1; the robot side sees both sides' rows t−w … t−1. Over a burst the predictor keeps
predicting on its own outputs (they fill the remote window). When a late real sample of
row s arrives it replaces the prediction in the window and the predictions of rows
s+1 … t−1 are recomputed from it before the next prediction (resynchronisation; at most
``max_lag`` extra forward passes, so every tick's work stays bounded).

Warm-up: rows t < w have no full window; a missing one holds the newest remote value
(zeros before any arrived).

Engines: a concealer kernel (:class:`~lefo.conceal.kernel.ConcealKernel`, the protocol the
closed-loop simulator and the replay use too: ``k_reset`` / ``k_observe`` / ``k_predict``, no
PyTorch, no allocation per tick, the whole commit in one compiled call) via :meth:`from_kernel`,
:meth:`from_lean` (LeFo's network, :mod:`lefo.conceal.k_lean`) or :meth:`from_checkpoint`; or any
:class:`~lefo.predictors.base.Predictor` (the PyTorch LeFo network included) through its
``predict_batch`` via :meth:`from_predictor` — the same buffers and the same rules, so every
concealment comparison runs one code path. A kernel conceals row t from the newest real remote
row before it (j) and the own rows pushed so far (o); the rows between are its own concealments.
"""

from __future__ import annotations

import logging
import os
from typing import Any

import numba as nb
import numpy as np

from ..conceal.k_lean import lean_kernel
from ..conceal.kernel import (MAX_HORIZON, RING, ConcealKernel, envelope_prefix, fill_run, guard_clip, k_observe,
                              k_predict, k_reset, k_sent)
from ..errors import ConfigError, DataError
from ..features import N_FEATURES
from ..windows import WindowSpec
from .lean import LeanModel

__all__ = ["StreamingPredictor", "ACCEPTED", "LATE", "EARLY", "DUPLICATE", "STALE", "TOO_EARLY", "MISSING"]

log = logging.getLogger(__name__)

#: ``receive`` results: on time; late but inside the window (resynchronises); ahead of the
#: current row (kept for its row); a second copy of a row already real; too old to matter
#: (older than ``max_lag`` rows); too far ahead (more than ``max_early`` rows); and
#: ``push_remote(None)``'s answer: nothing came.
ACCEPTED, LATE, EARLY, DUPLICATE, STALE, TOO_EARLY, MISSING = range(7)


@nb.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
def _kernel_row(own, rem, real, row_of, row, o, w, back, kind, ip, fp, wp, st, sw, si, env, out):  # pragma: no cover
    """The concealment of one row (or the warm-up hold): the kernel's prediction from the newest
    real remote row before it (j) and own rows up to o, kept inside the guard env (a kernel's
    guard prefix: its change from rem[j] and its value)."""
    ring = rem.shape[0]
    if row < w:
        for f in range(out.shape[0]):
            out[f] = rem[(row - 1) % ring, f] if row > 0 else 0.0
        return
    j = _anchor(real, row_of, row, back, ring)
    if j < 0:  # nothing real within reach: hold the previous concealment
        for f in range(out.shape[0]):
            out[f] = rem[(row - 1) % ring, f]
        return
    k_predict(kind, ip, fp, wp, st, sw, si, own, rem, j, o, row, out)
    guard_clip(env, rem, j, out)


@nb.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
def _anchor(real, row_of, row, back, ring):  # pragma: no cover - compiled
    """The newest real remote row before ``row`` within ``back`` rows (none: −1)."""
    j = row - 1
    while j > row - 1 - back and j >= 0 and not (real[j % ring] and row_of[j % ring] == j):
        j -= 1
    if j <= row - 1 - back or j < 0:
        return -1
    return j


@nb.njit(cache=True, fastmath=False, boundscheck=False, nogil=True)
def _kernel_commit(own, rem, real, row_of, sc, kind, ip, fp, wp, st, sw, si, env, pred, used):  # pragma: no cover
    """StreamingPredictor.commit for a kernel in one compiled call (same rules as the Python path:
    resynchronise the rows after a late sample, then conceal row t if missing; ``prepared``:
    ``pred`` already holds row t's concealment from unchanged windows). The scalars travel in
    ``sc`` = [t, o, dirty, max_lag, w, back, prepared, concealed] (int64; boxing a dozen Python
    ints per call allocated); dirty and concealed come back in it."""
    t, o, dirty, max_lag, w, back, prepared = sc[0], sc[1], sc[2], sc[3], sc[4], sc[5], sc[6] != 0
    ring = rem.shape[0]
    s = t % ring
    concealed = 0
    if not (real[s] and row_of[s] == t):
        if prepared:
            pass
        elif dirty >= 0:
            first = max(dirty, t - max_lag)
            for j in range(first, t):
                sj = j % ring
                if (not real[sj]) and row_of[sj] == j:
                    _kernel_row(own, rem, real, row_of, j, o, w, back, kind, ip, fp, wp, st, sw, si, env, pred)
                    for f in range(pred.shape[0]):
                        rem[sj, f] = pred[f]
            dirty = -1
        if not prepared:
            _kernel_row(own, rem, real, row_of, t, o, w, back, kind, ip, fp, wp, st, sw, si, env, pred)
        for f in range(pred.shape[0]):
            rem[s, f] = pred[f]
        real[s] = False
        row_of[s] = t
        concealed = 1
    for f in range(used.shape[0]):
        used[f] = rem[s, f]
    sc[2] = dirty
    sc[7] = concealed


class _KernelEngine:
    """Concealments from a :class:`ConcealKernel` (no PyTorch, no allocation)."""

    compiled = True

    def __init__(self, kernel: ConcealKernel, ring: int) -> None:
        if ring != RING:
            raise ConfigError(f"window + max_lag + max_early + 2 must be at most {RING} rows for a kernel; "
                              f"lower max_lag / max_early")
        self.kernel = kernel
        self.st, self.sw, self.si = kernel.buffers()
        self.sc = np.zeros(8, dtype=np.int64)
        self.reset()

    def reset(self) -> None:
        k = self.kernel
        self.st[:] = k.st0
        k_reset(k.kind, k.ip, k.fp, k.wp, self.st, self.sw, self.si)

    def observe(self, sp: "StreamingPredictor", seq: int) -> None:
        k = self.kernel
        k_observe(k.kind, k.ip, k.fp, k.wp, self.st, self.sw, self.si, sp._own, sp._rem, seq, sp._own_row)

    def sent(self, row: int) -> None:
        k = self.kernel
        k_sent(k.kind, k.ip, k.fp, k.wp, self.st, self.sw, self.si, row)

    def predict(self, sp: "StreamingPredictor", row: int, out: np.ndarray) -> None:
        k = self.kernel
        _kernel_row(sp._own, sp._rem, sp._real, sp._row_of, row, sp._own_row, sp.spec.window,
                    sp._reach, k.kind, k.ip, k.fp, k.wp, self.st, self.sw, self.si, sp._env, out)

    def bind(self, sp: "StreamingPredictor") -> None:
        """The predictor's constants in ``sc`` (max_lag, window, reach: fixed with its ring) and
        the compiled commit's arguments (the same arrays for the predictor's life), once."""
        k, sc = self.kernel, self.sc
        sc[3], sc[4], sc[5] = sp.max_lag, sp.spec.window, sp._reach
        self._args = (sp._own, sp._rem, sp._real, sp._row_of, sc, k.kind, k.ip, k.fp, k.wp, self.st, self.sw,
                      self.si, sp._env, sp._pred, sp._used)

    def commit(self, sp: "StreamingPredictor", t: int) -> tuple[int, int]:
        sc = self.sc
        sc[0], sc[1], sc[2], sc[6] = t, sp._own_row, sp._dirty, sp._prepared == t
        _kernel_commit(*self._args)
        return int(sc[2]), int(sc[7])


class _PredictorEngine:
    """Predictions from any :class:`Predictor` through ``predict_batch`` on (1, w, 9) windows."""

    compiled = False

    def __init__(self, predictor: Any, ring: int) -> None:
        spec = predictor.spec
        self.predictor = predictor
        w = spec.window
        self.ring = ring
        shift = int(spec.sees_own_next)
        self.h_off = np.arange(-w + shift, shift)  # human rows relative to the predicted row
        self.r_off = np.arange(-w, 0)
        self.own_is_human = spec.side == "human"

    def reset(self) -> None:
        return

    def observe(self, sp: "StreamingPredictor", seq: int) -> None:
        return

    def sent(self, row: int) -> None:
        return

    def predict(self, sp: "StreamingPredictor", row: int, out: np.ndarray) -> None:
        own, rem = sp._own, sp._rem
        h_src, r_src = (own, rem) if self.own_is_human else (rem, own)
        hw = h_src[(row + self.h_off) % self.ring][None]  # (1, w, 9)
        rw = r_src[(row + self.r_off) % self.ring][None]
        out[:] = self.predictor.predict_batch(hw, rw)[0]


class StreamingPredictor:
    """One side's concealing receiver (see the module docstring for the per-row protocol).

    Args:
        spec: the side and window (from the model).
        make_engine: internal, ``make_engine(ring) -> engine``; use the ``from_*`` constructors.
        name: the method's short name (``lefo``, ``hold`` …).
        max_lag: rows a late sample may trail the current row and still be used (≥ 1).
        max_early: rows an early sample may lead the current row and be kept (≥ 0).
        bounds: optional (lo, hi) per-feature guard, physical units: (9,) each, lo ≤ 0 ≤ hi, every
            concealed value's change from the newest real remote row is clipped into it (a guard
            against a rollout that runs away over a long burst); or (18,) each, those changes and
            then the lowest and highest value (widened to include the newest real row):
            :func:`lefo.conceal.guard.guard_bounds` gives both from training. Applied the same way
            to every engine; None: no guard.
    """

    def __init__(self, spec: WindowSpec, make_engine: Any, name: str, max_lag: int = 32, max_early: int = 32,
                 bounds: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        for label, value, low in (("max_lag", max_lag, 1), ("max_early", max_early, 0)):
            if not isinstance(value, (int, np.integer)) or value < low:
                raise ConfigError(f"{label} must be an integer >= {low}; got {value!r}")
        self.spec = spec
        self.name = name
        self.max_lag = int(max_lag)
        self.max_early = int(max_early)
        needed = spec.window + self.max_lag + self.max_early + 2
        self.ring = RING if getattr(make_engine, "kernel", False) else needed
        if needed > self.ring:
            raise ConfigError(f"window + max_lag + max_early + 2 = {needed} rows exceed the kernel ring of "
                              f"{RING}; lower max_lag / max_early")
        self._engine = make_engine(self.ring)
        #: rows back a concealment looks for the newest real remote row (its anchor and the guard's);
        #: beyond them the previous concealment is held
        self._reach = min(MAX_HORIZON, self.ring - spec.window - 1)
        # the guard travels as one array, the layout of a kernel's guard prefix: with lo and hi
        # apart, the 20-argument commit kernel leaked ~400 B per call under numba 0.68 (seen with
        # tracemalloc)
        if bounds is None:
            self._env = envelope_prefix()
        else:
            try:
                self._env = envelope_prefix(*bounds)
            except (ConfigError, TypeError, ValueError) as e:
                raise ConfigError(f"bounds must be (lo, hi), each ({N_FEATURES},) changes from the newest real row "
                                  f"with lo <= 0 <= hi, or ({2 * N_FEATURES},) changes then values: {e}") from None
        self.guarded = bounds is not None
        self._fast = self._engine if self._engine.compiled else None
        self._needs_own = spec.sees_own_next
        self._own = np.zeros((self.ring, N_FEATURES))
        self._rem = np.zeros((self.ring, N_FEATURES))
        self._real = np.zeros(self.ring, dtype=bool)  # slot holds a received sample …
        self._row_of = np.full(self.ring, -1, dtype=np.int64)  # … of this row
        self._used = np.zeros(N_FEATURES)
        self._pred = np.zeros(N_FEATURES)
        self._used_view = self._used.view()
        self._used_view.flags.writeable = False
        self._pred_view = self._pred.view()
        self._pred_view.flags.writeable = False
        if self._fast is not None:
            self._fast.bind(self)
        self.reset()

    # --- constructors ------------------------------------------------------------------
    @classmethod
    def from_kernel(cls, kernel: ConcealKernel, spec: WindowSpec | None = None, **kwargs: Any) -> "StreamingPredictor":
        """A concealer kernel (``predictor.kernel(lo, hi)``); ``spec`` gives its window (default:
        the kernel's, the leader seeing its own next sample on the human side)."""
        if not isinstance(kernel, ConcealKernel):
            raise ConfigError(f"from_kernel needs a ConcealKernel (a predictor's .kernel()); got {type(kernel).__name__}")
        spec = spec or WindowSpec(kernel.side, max(int(kernel.window), 1))
        name = kwargs.pop("name", kernel.name)

        def make(ring: int) -> _KernelEngine:
            return _KernelEngine(kernel, ring)

        make.kernel = True  # type: ignore[attr-defined]
        return cls(spec, make, name, **kwargs)

    @classmethod
    def from_lean(cls, model: LeanModel, **kwargs: Any) -> "StreamingPredictor":
        """The lean kernel of an exported network (:mod:`lefo.conceal.k_lean`)."""
        spec = WindowSpec(model.side, model.window, model.leader_sees_next)
        name = kwargs.pop("name", model.method)
        return cls.from_kernel(lean_kernel(model, name=name), spec, name=name, **kwargs)

    @classmethod
    def from_checkpoint(cls, path: str | os.PathLike, **kwargs: Any) -> "StreamingPredictor":
        """The lean LeFo predictor of a checkpoint folder (or a ``lean.safetensors`` export)."""
        return cls.from_lean(LeanModel.from_checkpoint(path), **kwargs)

    @classmethod
    def from_predictor(cls, predictor: Any, **kwargs: Any) -> "StreamingPredictor":
        """Any fitted :class:`~lefo.predictors.base.Predictor` (baselines, PyTorch LeFo)."""
        name = kwargs.pop("name", getattr(predictor, "name", "predictor"))
        return cls(predictor.spec, lambda ring: _PredictorEngine(predictor, ring), name, **kwargs)

    # --- state -------------------------------------------------------------------------
    def reset(self) -> None:
        """Forget everything; the next row is 0."""
        self._own.fill(0.0)
        self._rem.fill(0.0)
        self._real.fill(False)
        self._row_of.fill(-1)
        self._t = 0
        self._own_row = -1
        self._dirty = -1  # first row whose stored prediction is stale (−1: none)
        self._prepared = -1  # row whose prediction _pred holds from unchanged windows (−1: none)
        self.n_concealed = 0
        self.n_resynced = 0
        self._engine.reset()

    @property
    def side(self) -> str:
        return self.spec.side

    @property
    def row(self) -> int:
        """The row the next :meth:`commit` produces."""
        return self._t

    @property
    def ready(self) -> bool:
        """Whether the current row has a full window behind it (else concealment holds)."""
        return self._t >= self.spec.window

    def has_real(self, row: int) -> bool:
        s = row % self.ring
        return bool(self._real[s] and self._row_of[s] == row)

    # --- per row -----------------------------------------------------------------------
    def push_own(self, sample: np.ndarray) -> None:
        """The local side's sample of the current row (always known)."""
        s = self._t % self.ring
        self._own[s] = sample
        self._own_row = self._t
        self._prepared = -1

    def mark_sent(self) -> None:
        """This side's sender sent the own sample last given to :meth:`push_own` in a data packet
        (a deadband update, or a re-send carrying it). The robot side's concealers that rebuild the
        force the operator's device displays read which own samples went out
        (:mod:`lefo.conceal.k_replica`); a receiver never told copies the backward deadband's rule
        instead, which misses the transport's re-sends."""
        if self._own_row < 0:
            raise ConfigError("StreamingPredictor.mark_sent: no own sample has been pushed yet; call "
                              "push_own(sample) for the row first, then mark_sent() if it was sent")
        self._engine.sent(self._own_row)
        self._prepared = -1

    def receive(self, seq: int, sample: np.ndarray) -> int:
        """A remote sample of row ``seq`` arrived; returns ACCEPTED, LATE, EARLY, DUPLICATE, STALE or TOO_EARLY."""
        t = self._t
        if seq < t - self.max_lag:
            return STALE
        if seq > t + self.max_early:
            return TOO_EARLY
        s = seq % self.ring
        if self._real[s] and self._row_of[s] == seq:
            return DUPLICATE
        self._rem[s] = sample
        self._real[s] = True
        self._row_of[s] = seq
        p = (seq - 1) % self.ring
        if 0 < seq <= t and not (self._real[p] and self._row_of[p] == seq - 1):
            # the run before this row ended: later windows read it filled in, as every receiver does
            # (a late row fills the gap before it; the rows after it are concealed again)
            a = _anchor(self._real, self._row_of, seq, self._reach, self.ring)
            if 0 <= a < seq - 1:
                fill_run(self._rem, a, seq)
        self._engine.observe(self, seq)
        if seq < t:
            if self._dirty < 0 or seq + 1 < self._dirty:
                self._dirty = seq + 1
            self._prepared = -1
            self.n_resynced += 1
            return LATE
        return ACCEPTED if seq == t else EARLY

    def push_remote(self, sample: np.ndarray | None) -> int:
        """The remote sample of the current row, or ``None`` when it is missing."""
        if sample is None:
            return MISSING
        return self.receive(self._t, sample)

    def predict_next(self) -> np.ndarray:
        """(9,) read-only view: the prediction of the current remote row from the windows
        (after resynchronising on late samples). Valid until the next call.

        It is also kept as the row's concealment: if no late sample or new own sample comes
        before :meth:`commit`, a missing row costs no second forward pass. A 1 kHz loop
        calls it (as :meth:`prepare`) while it waits for the tick's deadline, taking the
        network off the critical path."""
        self._resync()
        self._predict(self._t, self._pred)
        self._prepared = self._t
        return self._pred_view

    prepare = predict_next

    def commit(self) -> np.ndarray:
        """(9,) read-only view: the remote value used for the current row; advances a row."""
        t = self._t
        if self._fast is not None:  # the lean engine: the whole commit in one compiled call
            if self._needs_own and self._own_row < t and t >= self.spec.window:
                self._predict(t, self._pred)  # raises the missing-own-sample error
            self._dirty, concealed = self._fast.commit(self, t)
            self.n_concealed += concealed
            self._t = t + 1
            self._prepared = -1
            return self._used_view
        s = t % self.ring
        if not (self._real[s] and self._row_of[s] == t):
            if self._prepared != t:
                self._resync()
                self._predict(t, self._pred)
            self._rem[s] = self._pred
            self._real[s] = False
            self._row_of[s] = t
            self.n_concealed += 1
        self._used[:] = self._rem[s]
        self._t = t + 1
        self._prepared = -1
        return self._used_view

    def step(self, own: np.ndarray, remote: np.ndarray | None = None) -> np.ndarray:
        """push_own(own); push_remote(remote); commit(): the value used for this row."""
        self.push_own(own)
        if remote is not None:
            self.receive(self._t, remote)
        return self.commit()

    def run(self, own: np.ndarray, remote: np.ndarray, arrived: np.ndarray) -> np.ndarray:
        """(n, 9) the values used over a whole stream, a remote row arriving on time where
        ``arrived`` is True and missing otherwise (a convenience loop over :meth:`step`)."""
        own = np.asarray(own, dtype=np.float64)
        remote = np.asarray(remote, dtype=np.float64)
        arrived = np.asarray(arrived, dtype=bool)
        if own.shape != remote.shape or own.ndim != 2 or own.shape[1] != N_FEATURES or arrived.shape != own.shape[:1]:
            raise DataError(f"own and remote must be (n, {N_FEATURES}) and arrived (n,); got "
                            f"{own.shape}, {remote.shape}, {arrived.shape}")
        out = np.empty_like(own)
        for i in range(own.shape[0]):
            out[i] = self.step(own[i], remote[i] if arrived[i] else None)
        return out

    # --- internals ---------------------------------------------------------------------
    def _predict(self, row: int, out: np.ndarray) -> None:
        if row < self.spec.window:  # warm-up: hold the newest remote value
            out[:] = self._rem[(row - 1) % self.ring] if row > 0 else 0.0
            return
        if self.spec.sees_own_next and self._own_row < row:
            raise ConfigError(
                f"the {self.side} side sees its own sample of row {row} when predicting it: "
                f"call push_own(sample) for row {row} first"
            )
        j = _anchor(self._real, self._row_of, row, self._reach, self.ring)
        if j < 0:  # nothing real within reach: hold the previous concealment
            out[:] = self._rem[(row - 1) % self.ring]
            return
        self._engine.predict(self, row, out)
        guard_clip(self._env, self._rem, j, out)  # the compiled path's guard, the same call

    def _resync(self) -> None:
        """Recompute the predictions of the rows after a late real sample (resynchronisation)."""
        first = self._dirty
        if first < 0:
            return
        t = self._t
        first = max(first, t - self.max_lag)
        for j in range(first, t):
            s = j % self.ring
            if not self._real[s] and self._row_of[s] == j:
                self._predict(j, self._pred)
                self._rem[s] = self._pred
        self._dirty = -1
