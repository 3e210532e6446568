"""``sequence``: the next goal from the order of the task's goals (the third predictor of MPS).

Lasota & Shah, "A multiple-predictor approach to human motion prediction", ICRA 2017: a
task's goals follow an order that can be learned from task data, and so can the time spent at
each; with them a person's next destination (and when she leaves for it) is predicted before
she moves.

**Learned from the training episodes.** Transition probabilities from the goal sequences with
add-one smoothing, ``P(g | c) = (n_cg + 1) / (n_c + G)`` (:attr:`transition_probabilities`;
the smoothing also gives P(c | c) > 0: that share is predicted to stay at c). The dwell-time
distribution: the empirical durations of the complete dwells (an arrival to the next
departure) at each goal, or at every goal when a goal has fewer than ``min_dwells``. The mean
walk of every pair c -> g: the mean of its training walks at each normalised time u, with the
per-axis variance of the walks about it, var_cg(u), and the median duration T_cg (a pair with
no walk: a straight line at the typical speed).

**Dwelling** at c for d s so far: the remaining dwell r has the distribution of D - d over the
training dwells D > d (when none is that long, of D: a fresh dwell). With beta the share of
those r beyond the horizon H, the r < H are represented by ``dwell_points`` quantiles r_i. The
mixture has, for every r_i and goal g != c, weight P(g | c) (1 - beta) / n_r: still at her
position until r_i, then walking along the mean walk c -> g for T_cg, then standing at g; and
one component standing throughout, weight P(c | c) + (1 - P(c | c)) beta. So the chance she is
still there after t s is the dwell survival function given d.

**Walking** from c, t_w s since she left: the end goal is P(g | c) over g != c (renormalised;
not the observed path), the walk progressing along the mean walk from ``u_0 = min(t_w / T_cg,
1)`` for ``max(T_cg (1 - u_0), |g - q| / (1.5 v_typ))`` s, shifted to start at her position q
and blended to end on g (:func:`humans.prediction._walks.follow`), then standing at g.

Each component's covariance is ``(sigma_stand^2 + var_cg(u)) I + (rho t)^2 v v^T`` (standing
spread, the walks' spread about the mean walk, the pace uncertainty along the motion, as in
``goal``); the prediction is the mixture's mean and covariance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from humans.episodes import Episode
from humans.prediction import _walks
from humans.prediction._walks import ComplexArray, IntArray, Phase, PhaseConfig, Templates
from humans.prediction.base import Prediction, register
from humans.trajectory import FloatArray, Trajectory
from navstack.config import StrictConfig, param


@dataclass(frozen=True)
class SequenceConfig(StrictConfig):
    dwell_points: int = param(12, ge=1, le=10_000,
                              doc="remaining-dwell quantiles (within the horizon) of the "
                                  "dwelling mixture")
    min_dwells: int = param(5, ge=1, le=10_000,
                            doc="fewer dwells at a goal: use the dwells at every goal")
    default_dwell_s: float = param(5.0, gt=0.0, le=3600.0, unit="s",
                                   doc="the dwell when training has no complete dwell")
    samples: int = param(100, ge=10, le=10_000, doc="points per mean walk (normalised time)")
    stand_sigma_min_m: float = param(0.02, gt=0.0, le=10.0, unit="m",
                                     doc="floor of the standing spread")
    phase: PhaseConfig = PhaseConfig()


@dataclass(frozen=True)
class MeanWalks:
    """Per ordered pair (c, g): mean path (G, G, U) (complex), per-axis variance about it
    (G, G, U) and median duration (G, G) in s."""

    path_m: ComplexArray
    var_m2: FloatArray
    duration_s: FloatArray


def mean_walks(tpl: Templates, goals_m: FloatArray) -> MeanWalks:
    """The mean of each pair's recorded walks (its straight stand-in if it has none)."""
    n, samples = len(goals_m), tpl.path_m.shape[1]
    path = np.broadcast_to(_walks.as_complex(goals_m)[:, None, None], (n, n, samples)).copy()
    var, duration = np.zeros((n, n, samples)), np.ones((n, n))
    for a in range(n):
        for b in range(n):
            pair = tpl.of_pair(a, b)
            if a == b or not len(pair):
                continue
            if tpl.recorded[pair].any():
                pair = pair[tpl.recorded[pair]]
            path[a, b] = tpl.path_m[pair].mean(axis=0)
            var[a, b] = 0.5 * np.mean(np.abs(tpl.path_m[pair] - path[a, b]) ** 2, axis=0)
            duration[a, b] = float(np.median(tpl.duration_s[pair]))
    return MeanWalks(path, var, duration)


def dwell_samples(episodes: Sequence[Episode], n_goals: int, min_dwells: int,
                  default_s: float) -> list[FloatArray]:
    """Sorted complete dwell durations at each goal (every goal's when a goal has too few)."""
    dwells = _walks.dwell_durations(episodes)
    pooled = np.sort([d for _g, d in dwells]) if dwells else np.array([default_s])
    per_goal = [np.sort([d for g, d in dwells if g == goal]) for goal in range(n_goals)]
    return [d if len(d) >= min_dwells else pooled for d in per_goal]


class SequencePredictor(_walks.PhasePredictor):
    """Next goal from the task order, leaving time from the dwell-time distribution."""

    name = "sequence"

    def __init__(self, config: SequenceConfig | None = None) -> None:
        self.config = config or SequenceConfig()
        self._goals: FloatArray | None = None

    @property
    def transition_probabilities(self) -> FloatArray:
        """P(next | current) (G, G), add-one smoothed; rows sum to 1."""
        _walks.fitted(self._goals, self.name)
        return self._transitions

    def fit(self, train: Sequence[Episode], validation: Sequence[Episode]) -> None:
        c = self.config
        goals = _walks.task_goals(train, c.phase.goal_radius_m)
        tpl = _walks.walk_templates(train, goals, c.samples, progress_step_m=0.05)
        self._walks = mean_walks(tpl, goals)
        self._speed = tpl.typical_speed_m_s
        self._pace = tpl.pace_spread()
        self._stand_var = _walks.standing_variance(train, c.stand_sigma_min_m)
        self._transitions = _walks.transition_probabilities(train, len(goals))
        self._dwells = dwell_samples(train, len(goals), c.min_dwells, c.default_dwell_s)
        self._goals, self._goals_z = goals, _walks.as_complex(goals)

    def remaining_dwell_s(self, goal: int, dwelt_s: float, horizon_s: float = np.inf
                          ) -> tuple[FloatArray, float]:
        """After ``dwelt_s`` at ``goal``: equally likely remaining dwell times shorter than
        ``horizon_s`` (at most ``dwell_points`` quantiles), and the chance that she stays
        longer than the horizon."""
        dwells = self._dwells[goal]
        longer = dwells[dwells > dwelt_s]
        remaining = longer - dwelt_s if len(longer) else dwells
        within = remaining[remaining < horizon_s]
        beyond = 1.0 - len(within) / len(remaining)
        points = self.config.dwell_points
        if len(within) > points:
            within = np.quantile(within, (np.arange(points) + 0.5) / points)
        return within, beyond

    def predict_in_phase(self, history: Trajectory, phase: Phase, t_k: FloatArray
                         ) -> Prediction:
        """:meth:`predict` at times t_k with her phase already located."""
        parts = self._dwelling(phase, t_k) if phase.dwelling else self._walking(phase, t_k)
        return Prediction(t_k, *_walks.mixture(*parts))

    def _dwelling(self, phase: Phase, t_k: FloatArray
                  ) -> tuple[FloatArray, ComplexArray, _walks.Covariance]:
        c, n = phase.goal, len(self.goals_m)
        here, p = complex(*phase.here_m), self._transitions[c]
        r, beyond = self.remaining_dwell_s(c, phase.elapsed_s, float(t_k[-1]))
        stay_mean = np.full((1, len(t_k)), here)
        stay_cov = _walks.Covariance.isotropic(np.full((1, len(t_k)), self._stand_var))
        stay_weight = p[c] + (1.0 - p[c]) * beyond
        if not len(r):
            return np.array([1.0]), stay_mean, stay_cov
        goals = np.repeat(np.array([g for g in range(n) if g != c]), len(r))
        t = np.tile(t_k[None] - r[:, None], (n - 1, 1))
        means, covs = self._along(c, goals, np.zeros(len(goals)),
                                  self._walks.duration_s[c, goals], t, here)
        weights = np.concatenate([p[goals] * (1.0 - beyond) / len(r), [stay_weight]])
        return weights, np.concatenate([means, stay_mean]), _walks.concat([covs, stay_cov])

    def _walking(self, phase: Phase, t_k: FloatArray
                 ) -> tuple[FloatArray, ComplexArray, _walks.Covariance]:
        c, n = phase.goal, len(self.goals_m)
        goals = np.array([g for g in range(n) if g != c])
        duration = self._walks.duration_s[c, goals]
        u0 = np.clip(phase.elapsed_s / duration, 0.0, 1.0)
        here = complex(*phase.here_m)
        distance = np.abs(self._goals_z[goals] - here)
        remaining = np.maximum(duration * (1.0 - u0), distance / (_walks.CATCH_UP * self._speed))
        means, covs = self._along(c, goals, u0, np.maximum(remaining, 1e-3), t_k, here)
        return self._transitions[c, goals], means, covs

    def _along(self, start: int, goals: IntArray, u0: FloatArray, remaining_s: FloatArray,
               t_s: FloatArray, here_m: complex) -> tuple[ComplexArray, _walks.Covariance]:
        """Means and covariances of following the mean walks start -> goals."""
        w = self._walks
        followed = _walks.follow(w.path_m[start, goals], u0, remaining_s, t_s, here_m,
                                 self._goals_z[goals])
        spread = _walks.interpolate(w.var_m2[start, goals], followed.u)
        covs = _walks.component_cov(followed, t_s, self._pace, self._stand_var, spread)
        return followed.mean_m, covs


register("sequence", SequencePredictor)
