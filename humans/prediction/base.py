"""The predictor seam: time-indexed predictions of where a person will be.

A predictor looks at what has been observed of a person (a :class:`Trajectory` up to now) and
returns a :class:`Prediction`: at each future time t_k (s after the last observation, up to
10 s) a mean position (m, W) and a 2x2 covariance (m^2). Predictors learn from task data
(:meth:`Predictor.fit`: training episodes, and validation episodes for anything tuned on
held-out data) and are registered by name so that a study or the command line can say
``predictor = "mps"``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from humans.episodes import Episode
from humans.errors import DataError
from humans.trajectory import FloatArray, Trajectory

MAX_HORIZON_S = 10.0


@dataclass(frozen=True)
class Prediction:
    """Mean (T, 2) in m and covariance (T, 2, 2) in m^2 at times ``t_s`` (T,) after now."""

    t_s: FloatArray
    mean_m: FloatArray
    cov_m2: FloatArray

    def __post_init__(self) -> None:
        t = np.asarray(self.t_s, float).reshape(-1)
        mean = np.asarray(self.mean_m, float).reshape(-1, 2)
        cov = np.asarray(self.cov_m2, float).reshape(-1, 2, 2)
        if not (len(t) == len(mean) == len(cov)):
            raise ValueError(f"prediction: {len(t)} times, {len(mean)} means, {len(cov)} "
                             "covariances")
        if len(t) and not (np.diff(t) > 0.0).all():
            raise ValueError("prediction: times must increase strictly")
        for name, value in (("t_s", t), ("mean_m", mean), ("cov_m2", cov)):
            object.__setattr__(self, name, value)

    @property
    def horizon_s(self) -> float:
        return float(self.t_s[-1]) if len(self.t_s) else 0.0

    def mean_at(self, t_s: float) -> FloatArray:
        """Mean position at ``t_s`` after now (linear between the prediction's times)."""
        return np.array([np.interp(t_s, self.t_s, self.mean_m[:, 0]),
                         np.interp(t_s, self.t_s, self.mean_m[:, 1])])


def prediction_times(horizon_s: float, step_s: float) -> FloatArray:
    """step, 2 step, ... up to the horizon (which is included when it is a whole step)."""
    if not 0.0 < horizon_s <= MAX_HORIZON_S + 1e-9:
        raise ValueError(f"horizon_s: expected 0 < horizon <= {MAX_HORIZON_S:g} s, "
                         f"got {horizon_s:g}")
    if not 0.0 < step_s <= horizon_s:
        raise ValueError(f"step_s: expected 0 < step <= horizon, got {step_s:g}")
    return np.arange(1, round(horizon_s / step_s) + 1) * step_s


class Predictor(Protocol):
    """Where will the person be? Fitted once on task data, then asked many times."""

    name: str

    def fit(self, train: Sequence[Episode], validation: Sequence[Episode]) -> None:
        """Learn from training episodes (and tune on validation ones, if it tunes anything)."""
        ...

    def predict(self, history: Trajectory, horizon_s: float = MAX_HORIZON_S,
                step_s: float = 0.1) -> Prediction:
        """The prediction at ``prediction_times(horizon_s, step_s)`` after the last sample of
        ``history`` (uniformly sampled, the newest sample last)."""
        ...


PredictorFactory = Callable[[], Predictor]
_REGISTRY: dict[str, PredictorFactory] = {}


def register(name: str, factory: PredictorFactory) -> None:
    """Make a predictor available by name (called by each predictor module on import)."""
    _REGISTRY[name] = factory


def predictor_names() -> tuple[str, ...]:
    from humans import prediction  # noqa: F401  (the package imports every built-in)

    return tuple(_REGISTRY)


def make_predictor(name: str) -> Predictor:
    """A new, unfitted predictor by its registered name."""
    names = predictor_names()
    if name not in _REGISTRY:
        raise DataError(f"predictor: expected one of {', '.join(names)}, got {name!r}")
    return _REGISTRY[name]()
