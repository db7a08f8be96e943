"""Predictors of the other side's next sample, all through one interface (:class:`Predictor`)."""

from .base import Predictor
from .baselines import BASELINES, HoldLast, KalmanCV, LinearExtrapolation
from .var import VARPredictor

__all__ = ["Predictor", "BASELINES", "HoldLast", "LinearExtrapolation", "KalmanCV", "VARPredictor"]
