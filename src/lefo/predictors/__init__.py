"""Predictors of the other side's next sample, all through one interface (:class:`Predictor`).

They are registered by name in :mod:`lefo.registry` (the one list of methods)."""

from .base import Predictor
from .baselines import HoldLast, KalmanCV, LinearExtrapolation
from .var import VARPredictor

__all__ = ["Predictor", "HoldLast", "LinearExtrapolation", "KalmanCV", "VARPredictor"]
