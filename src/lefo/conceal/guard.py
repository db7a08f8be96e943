"""The guard of a concealer: how far a concealment may move from the newest real remote row.

A roll-out or an extrapolating model can run away over a long burst. Every kernel clips the
change of its concealment from the newest real remote row ``j`` into per-feature bounds
(:func:`lefo.conceal.kernel.guard_clip`): the lowest and highest change the remote signal
actually made, in training, within :data:`~lefo.conceal.kernel.MAX_HORIZON` rows of what the
receiver then held, widened by ``guard`` × their width. The bounds are changes, not
positions: hold (no change) is always inside them, and a recording of the same task elsewhere in
the workspace (another seed, another session) is guarded the same way. A feature that never
changed in training stays held.

The force features are also bounded in value: a concealed force stays inside the range the remote
force took in training (not widened), or between that range and the newest real row where that row
is outside it (so hold is never changed). A contact force is the environment's: it does not pull
past the free-air level or press beyond what the task ever pressed, while a linear model that maps
the operator's motion to force changes keeps going (measured on the TU/e recordings: a lever
leaving the foam, 136 rows lost, predicted −1.86 N against a floor of −0.4 N). Positions and
velocities are not: the motion goes where the operator takes it.
"""

from __future__ import annotations

import numpy as np

from ..errors import ConfigError, DataError
from ..features import GROUPS, N_FEATURES
from .kernel import MAX_HORIZON

__all__ = ["guard_bounds"]


def guard_bounds(view: np.ndarray, true: np.ndarray, guard: float | None,
                 horizon: int = MAX_HORIZON) -> tuple[np.ndarray | None, np.ndarray | None]:
    """(lo, hi) (18,) each (None: unguarded). ``lo[:9]`` ≤ 0 ≤ ``hi[:9]``: the range of
    ``true[t + h] − view[t]`` over the rows t and 1 ≤ h ≤ ``horizon`` of a training part,
    widened by ``guard`` × its width; ``lo[9:]``, ``hi[9:]``: the range of ``true`` itself on the
    force features, −inf / inf on the others (see the module docstring).

    ``view`` is the remote signal as the receiver held it, ``true`` the remote side's rows (the
    same array in replay), both (n, 9)."""
    if guard is None:
        return None, None
    if not (isinstance(guard, (int, float)) and np.isfinite(guard) and guard >= 0):
        raise ConfigError(f"the guard margin (--guard) must be a number >= 0 (a fraction of the training "
                          f"changes' range); got {guard!r}")
    view = np.asarray(view, dtype=np.float64)
    true = np.asarray(true, dtype=np.float64)
    if view.shape != true.shape or view.ndim != 2 or view.shape[1] != N_FEATURES or len(view) < 2:
        raise DataError(f"guard_bounds needs two (n, {N_FEATURES}) arrays with n >= 2; got {view.shape}, {true.shape}")
    h = int(min(horizon, len(true) - 1))
    ahead = np.lib.stride_tricks.sliding_window_view(true[1:], h, axis=0)  # (n − h, 9, h): rows t+1 … t+h
    base = view[: ahead.shape[0]]
    lo = (ahead.min(axis=2) - base).min(axis=0)
    hi = (ahead.max(axis=2) - base).max(axis=0)
    if not (np.isfinite(lo).all() and np.isfinite(hi).all()):
        raise DataError("guard_bounds: the training part has non-finite values; clean or drop those rows first")
    width = hi - lo
    vlo, vhi = np.full(N_FEATURES, -np.inf), np.full(N_FEATURES, np.inf)
    force = GROUPS["force"]
    vlo[force], vhi[force] = true[:, force].min(axis=0), true[:, force].max(axis=0)
    return (np.concatenate([np.minimum(lo - guard * width, 0.0), vlo]),
            np.concatenate([np.maximum(hi + guard * width, 0.0), vhi]))
