"""Predictors of the other side's next sample, all through one interface (:class:`Predictor`)."""

from .base import Predictor

__all__ = ["Predictor"]
