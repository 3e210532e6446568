"""``cv``: velocity-based position projection (the first predictor of MPS).

Lasota & Shah, "A multiple-predictor approach to human motion prediction", ICRA 2017: the
person keeps the velocity she has now. With the history's samples (t_i, p_i) in the last
``window_s`` (those with ``t_i >= t_now - window_s``, at least two), the velocity is the
least-squares slope

    v = sum_i (t_i - t_mean)(p_i - p_mean) / sum_i (t_i - t_mean)^2,

and t s after now

    mu(t) = p_now + v t,        C(t) = (s_0^2 + (s_v t)^2) I.

Standing (v ~ 0) gives a fixed point. :meth:`CvPredictor.fit` learns s_0 and s_v by
non-negative least squares: at query times every ``fit_query_step_s`` of the training episodes
(once ``min_history_s`` is seen) and prediction times t_k every ``fit_step_s`` up to 10 s, the
per-axis mean squared error ``m_k = mean |mu(t_k) - x(t + t_k)|^2 / 2`` is fitted by
``s_0^2 + s_v^2 t_k^2`` (every t_k weighted by its number of queries). Without training data
the config's defaults stay.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import nnls

from humans.episodes import Episode
from humans.prediction._walks import window_start, window_sums
from humans.prediction.base import MAX_HORIZON_S, Prediction, prediction_times, register
from humans.trajectory import FloatArray, Trajectory
from navstack.config import StrictConfig, param


@dataclass(frozen=True)
class CvConfig(StrictConfig):
    window_s: float = param(0.5, gt=0.0, le=10.0, unit="s",
                            doc="the velocity is fitted over this much of the history")
    sigma0_m: float = param(0.1, ge=0.0, le=10.0, unit="m",
                            doc="position spread at t = 0 until fitted")
    sigma_speed_m_s: float = param(0.5, ge=0.0, le=10.0, unit="m/s",
                                   doc="growth of the spread per second until fitted")
    fit_query_step_s: float = param(0.5, gt=0.0, le=60.0, unit="s",
                                    doc="time between two fitting queries of an episode")
    fit_step_s: float = param(0.1, gt=0.0, le=1.0, unit="s",
                              doc="time between two prediction times when fitting")
    min_history_s: float = param(1.0, ge=0.0, le=60.0, unit="s",
                                 doc="history seen before the first fitting query")


def ls_velocity(t_s: FloatArray, xy_m: FloatArray, window_s: float) -> FloatArray:
    """Least-squares velocity (2,) over the samples in the last ``window_s`` (at least two)."""
    first = window_start(t_s, window_s)
    t = t_s[first:] - t_s[first:].mean()
    p = xy_m[first:] - xy_m[first:].mean(axis=0)
    return t @ p / (t @ t)


def _windowed_ls_velocities(t_s: FloatArray, xy_m: FloatArray, first: NDArray[np.int64],
                            last: NDArray[np.int64]) -> FloatArray:
    """:func:`ls_velocity` (Q, 2) over the samples first..last (inclusive) of each query, by
    prefix sums (t_s starting near 0 keeps them well conditioned)."""
    def window(x: FloatArray) -> FloatArray:
        return window_sums(x, first, last + 1)

    n = (last - first + 1).astype(float)
    st, stt = window(t_s), window(t_s**2)
    sp, stp = window(xy_m), window(t_s[:, None] * xy_m)
    return (stp - st[:, None] * sp / n[:, None]) / (stt - st**2 / n)[:, None]


class CvPredictor:
    """Constant velocity from a least-squares fit over the recent history."""

    name = "cv"

    def __init__(self, config: CvConfig | None = None) -> None:
        self.config = config or CvConfig()
        self.sigma0_m = self.config.sigma0_m
        self.sigma_speed_m_s = self.config.sigma_speed_m_s

    def fit(self, train: Sequence[Episode], validation: Sequence[Episode]) -> None:
        t_k = prediction_times(MAX_HORIZON_S, self.config.fit_step_s)
        sq_sum, count = np.zeros(len(t_k)), np.zeros(len(t_k))
        for episode in train:
            sq, n = self._squared_errors(episode, t_k)
            sq_sum += sq
            count += n
        used = count > 0
        if used.sum() < 2:
            return
        weight = np.sqrt(count[used])
        design = np.stack([np.ones(used.sum()), t_k[used] ** 2], axis=1) * weight[:, None]
        (var0, var_speed), _ = nnls(design, sq_sum[used] / count[used] * weight)
        self.sigma0_m, self.sigma_speed_m_s = float(np.sqrt(var0)), float(np.sqrt(var_speed))

    def _squared_errors(self, episode: Episode, t_k: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Summed per-axis squared errors |mu(t_k) - x(t + t_k)|^2 / 2 (K,) over the episode's
        fitting queries, and the number of queries whose future is known at each t_k."""
        c = self.config
        t, xy = episode.trajectory.t_s, episode.trajectory.xy_m
        queries = np.arange(t[0] + c.min_history_s, t[-1], c.fit_query_step_s)
        last = np.searchsorted(t, queries + 1e-9, side="right") - 1
        last = last[last >= 1]
        first = np.minimum(np.searchsorted(t, t[last] - c.window_s - 1e-9), last - 1)
        velocity = _windowed_ls_velocities(t - t[0], xy, first, last)
        future = t[last][:, None] + t_k[None]
        seen = future <= t[-1] + 1e-9
        mean = xy[last][:, None] + velocity[:, None] * t_k[None, :, None]
        truth = episode.trajectory.position_at(future.ravel()).reshape(mean.shape)
        sq = 0.5 * np.sum((mean - truth) ** 2, axis=2) * seen
        return sq.sum(axis=0), seen.sum(axis=0).astype(float)

    def _mean(self, t_s: FloatArray, xy_m: FloatArray, t_k: FloatArray) -> FloatArray:
        return xy_m[-1] + t_k[:, None] * ls_velocity(t_s, xy_m, self.config.window_s)

    def predict(self, history: Trajectory, horizon_s: float = MAX_HORIZON_S,
                step_s: float = 0.1) -> Prediction:
        t_k = prediction_times(horizon_s, step_s)
        var = self.sigma0_m**2 + (self.sigma_speed_m_s * t_k) ** 2
        return Prediction(t_k, self._mean(history.t_s, history.xy_m, t_k),
                          var[:, None, None] * np.eye(2))


register("cv", CvPredictor)
