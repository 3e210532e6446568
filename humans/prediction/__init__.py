"""Human motion predictors, registered by name (see :mod:`humans.prediction.base`).

Importing the package registers every built-in predictor: ``cv``, ``goal``, ``sequence`` and
``mps``.
"""

from humans.prediction import cv, goal, mps, sequence

__all__ = ["cv", "goal", "mps", "sequence"]
