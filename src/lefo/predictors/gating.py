"""Fallback toward hold for every learned or model-based concealer: shrinkage and envelope.

Two guards, both fitted from data the predictor was allowed to see:

- **Shrinkage toward hold**, per horizon and feature: the concealment is
  ``hold + α · (prediction − hold)`` with α ∈ [0, 1] the least-squares factor on the
  validation part, α = clip(Σ Δ̂·Δ / Σ Δ̂², 0, 1), where Δ̂ is the predicted and Δ the true
  change since the last received sample. α = 0 is hold itself, so on the validation part the
  gated predictor's squared error is never above hold's (per horizon and feature).
- **Envelope**: the range of every input feature on the training part, widened by a margin;
  an input outside it means the model would extrapolate, and the concealment is hold.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError

__all__ = ["shrinkage", "Envelope", "blend", "consistent_gain", "MIN_GAIN"]


#: A model must cut hold's validation error by at least this fraction, per horizon and feature,
#: to be used at all (else α = 0: hold). A small gain on validation is noise, not skill.
MIN_GAIN = 0.05


def shrinkage(pred_delta: np.ndarray, true_delta: np.ndarray, min_gain: float = MIN_GAIN) -> np.ndarray:
    """(…, 9) α minimising Σ (α Δ̂ − Δ)² over the first axis, clipped to [0, 1]; 0 where the
    best α does not cut hold's squared error (Σ Δ²) by ``min_gain`` on both halves of the rows.

    Args:
        pred_delta: (m, …) predicted changes from hold on the validation part.
        true_delta: (m, …) the true changes.
    """
    pred_delta = np.asarray(pred_delta, dtype=np.float64)
    true_delta = np.asarray(true_delta, dtype=np.float64)
    if pred_delta.shape != true_delta.shape or pred_delta.shape[0] == 0:
        raise ConfigError(f"shrinkage needs two equal, non-empty shapes; got {pred_delta.shape} and {true_delta.shape}")
    num = (pred_delta * true_delta).sum(axis=0)
    den = (pred_delta * pred_delta).sum(axis=0)
    alpha = np.clip(np.divide(num, den, out=np.zeros_like(num), where=den > 0), 0.0, 1.0)
    return np.where(consistent_gain(alpha * pred_delta, true_delta, min_gain), alpha, 0.0)


def blend(pred_a: np.ndarray, pred_b: np.ndarray, true_delta: np.ndarray,
          min_gain: float = MIN_GAIN) -> tuple[np.ndarray, np.ndarray]:
    """(β_a, β_b) ≥ 0 with β_a + β_b ≤ 1 minimising Σ (β_a Δ̂_a + β_b Δ̂_b − Δ)² per column.

    Two candidate changes from hold (e.g. a contact model and a direct predictor), mixed on the
    validation part; (0, 0) is hold. Solved exactly over the corners and edges of the triangle
    (the 2 × 2 least-squares problem with box constraints), so the mix is never worse than
    hold, than a alone or than b alone on the validation part; (0, 0) where the best mix cuts
    hold's squared error by ``min_gain`` on both halves of the rows.
    """
    a = np.asarray(pred_a, dtype=np.float64)
    b = np.asarray(pred_b, dtype=np.float64)
    y = np.asarray(true_delta, dtype=np.float64)
    if not (a.shape == b.shape == y.shape) or a.shape[0] == 0:
        raise ConfigError(f"blend needs three equal, non-empty shapes; got {a.shape}, {b.shape}, {y.shape}")
    saa, sbb, sab = (a * a).sum(0), (b * b).sum(0), (a * b).sum(0)
    say, sby = (a * y).sum(0), (b * y).sum(0)

    def cost(ba, bb):  # Σ (ba a + bb b − y)² − Σ y²
        return ba * ba * saa + bb * bb * sbb + 2 * ba * bb * sab - 2 * ba * say - 2 * bb * sby

    cands = [(np.zeros_like(saa), np.zeros_like(saa))]
    cands.append((np.clip(np.divide(say, saa, out=np.zeros_like(say), where=saa > 0), 0, 1), np.zeros_like(saa)))
    cands.append((np.zeros_like(saa), np.clip(np.divide(sby, sbb, out=np.zeros_like(sby), where=sbb > 0), 0, 1)))
    det = saa * sbb - sab * sab
    ok = det > 1e-12 * np.maximum(saa * sbb, 1e-300)
    fa = np.divide(say * sbb - sby * sab, det, out=np.zeros_like(det), where=ok)
    fb = np.divide(sby * saa - say * sab, det, out=np.zeros_like(det), where=ok)
    inside = ok & (fa >= 0) & (fb >= 0) & (fa + fb <= 1)
    cands.append((np.where(inside, fa, 0.0), np.where(inside, fb, 0.0)))
    # the edge β_a + β_b = 1: β_a = t, β_b = 1 − t, t ∈ [0, 1]
    d = saa + sbb - 2 * sab
    t = np.clip(np.divide(say - sby - sab + sbb, d, out=np.zeros_like(d), where=d > 0), 0, 1)
    cands.append((t, 1 - t))
    best_a, best_b = cands[0]
    best = cost(best_a, best_b)
    for ca, cb in cands[1:]:
        c = cost(ca, cb)
        better = c < best
        best_a, best_b, best = np.where(better, ca, best_a), np.where(better, cb, best_b), np.minimum(c, best)
    used = consistent_gain(best_a * a + best_b * b, y, min_gain)
    return np.where(used, best_a, 0.0), np.where(used, best_b, 0.0)


def consistent_gain(pred_delta: np.ndarray, true_delta: np.ndarray, min_gain: float = MIN_GAIN) -> np.ndarray:
    """(…) bool: the prediction cuts hold's squared error by ``min_gain`` on each chronological
    half of the rows (a gain that only one half shows is a lucky stretch, not skill).

    A half where the signal is silent (hold's squared error there at most ``min_gain`` of the
    whole part's, e.g. no contact in that half, so no force change) can show neither skill nor
    luck: there the prediction must only not add more than ``min_gain`` of the whole part's
    hold error; the gain must then hold on the whole part."""
    half = pred_delta.shape[0] // 2
    total = (true_delta * true_delta).sum(axis=0)
    ok = ((pred_delta - true_delta) ** 2).sum(axis=0) <= (1.0 - min_gain) * total
    for sl in (slice(0, half), slice(half, None)):
        p, y = pred_delta[sl], true_delta[sl]
        err, hold = ((p - y) ** 2).sum(axis=0), (y * y).sum(axis=0)
        silent = (hold <= min_gain * total) & (err <= min_gain * total)
        ok &= (err <= (1.0 - min_gain) * hold) | silent
    return ok


@dataclass(frozen=True)
class Envelope:
    """Per-feature input range (training min/max widened by ``margin`` × range on each side)."""

    lo: np.ndarray
    hi: np.ndarray

    @classmethod
    def of(cls, x: np.ndarray, margin: float = 0.25) -> "Envelope":
        """The envelope of rows x (m, D)."""
        if not (np.isfinite(margin) and margin >= 0):
            raise ConfigError(f"envelope margin must be a finite number >= 0; got {margin!r}")
        x = np.asarray(x, dtype=np.float64)
        lo, hi = x.min(axis=0), x.max(axis=0)
        span = hi - lo
        return cls(lo - margin * span, hi + margin * span)

    def union(self, other: "Envelope") -> "Envelope":
        return Envelope(np.minimum(self.lo, other.lo), np.maximum(self.hi, other.hi))

    def inside(self, x: np.ndarray) -> np.ndarray:
        """(m,) bool: every feature of the row within the envelope."""
        return ((x >= self.lo) & (x <= self.hi)).all(axis=-1)
