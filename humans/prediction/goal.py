"""``goal``: time-series classification of the goal she walks to, and prediction along the
training walks to it (the second predictor of MPS).

Lasota & Shah, "A multiple-predictor approach to human motion prediction", ICRA 2017: the
partial trajectory of a walk is classified among the task's goals by comparing it with the
task's training walks, and the motion is predicted along the walks to the likely goals.

**Where she is** (:func:`humans.prediction._walks.locate`): dwelling at a goal, or walking
since she left goal c. While dwelling she is predicted to stay where she is (this predictor
does not know when she leaves): mean her position, covariance the standing variance.

**Classification.** The walk observed since she left c, q_m at path lengths s_m from c
(``match_points`` samples spread evenly over it), is compared with every training walk j that
left c *at the same progress* (path length), which makes the match blind to her pace:

    D_j = mean_m |q_m - P_j(s_m)|^2,      log L_j = -D_j / (2 sigma^2),
    log L_g = log mean_{j: c -> g} L_j,   P(g | walk) ∝ prior(g | c) L_g   (g != c).

The prior is uniform over the goals other than c, or (``prior = "transitions"``) the add-one
transition probabilities of the training goal sequences, P(g | c) renormalised over g != c
(the ``sequence`` model's). sigma is learned: the value on a log grid that maximises the
leave-one-out log posterior of the true goal over the training walks (up to 100 per start
goal), each observed for 10, 20, ..., 90 % of its duration.

**Prediction.** For each goal g, its ``walks_per_goal`` best-matching training walks j, with
weights ``w_j = P(g | walk) L_j / sum_{top j of g} L_j``, are followed from the matched point
u_j (the normalised time at which walk j had walked s_now) for its remaining
``T_rem = max(T_j (1 - u_j), |g - q| / (1.5 v_typ))`` s, shifted to start at her position q
and blended to end on g, then standing at g (:func:`humans.prediction._walks.follow`). Each
component's covariance is ``sigma_stand^2 I + (rho t)^2 v v^T``: her standing spread plus the
pace uncertainty along the motion (rho the relative spread of the durations of the training
walks of a pair, v the component's velocity, zero once arrived). The prediction is the
mixture's mean and covariance.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import logsumexp

from humans.episodes import Episode
from humans.prediction import _walks
from humans.prediction._walks import ComplexArray, IntArray, Phase, PhaseConfig, Templates
from humans.prediction.base import Prediction, register
from humans.trajectory import FloatArray, Trajectory
from navstack.config import StrictConfig, param
from navstack.errors import ConfigError

CALIBRATION_FRACTIONS = (0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9)
SIGMA_GRID_POINTS = 31
CALIBRATION_WALKS = 100     # per start goal: the leave-one-out queries of the sigma search
WEIGHT_FLOOR = 1e-9         # mixture components lighter than this are dropped


@dataclass(frozen=True)
class GoalConfig(StrictConfig):
    prior: str = param("uniform", choices=("uniform", "transitions"),
                       doc="prior over the end goal given the start goal")
    match_points: int = param(16, ge=2, le=1000,
                              doc="observed positions compared with each training walk")
    walks_per_goal: int = param(8, ge=1, le=10_000,
                                doc="best-matching training walks followed per goal")
    samples: int = param(100, ge=10, le=10_000, doc="points per training walk (normalised time)")
    progress_step_m: float = param(0.02, gt=0.0, le=1.0, unit="m",
                                   doc="path-length step of the walks' progress tables")
    sigma_min_m: float = param(0.02, gt=0.0, le=10.0, unit="m",
                               doc="smallest matching sigma searched")
    sigma_max_m: float = param(2.0, gt=0.0, le=100.0, unit="m",
                               doc="largest matching sigma searched")
    stand_sigma_min_m: float = param(0.02, gt=0.0, le=10.0, unit="m",
                                     doc="floor of the standing spread")
    phase: PhaseConfig = PhaseConfig()

    def validate(self) -> None:
        if self.sigma_min_m > self.sigma_max_m:
            raise ConfigError(f"sigma_min_m: expected <= sigma_max_m ({self.sigma_max_m:g} m), "
                              f"got {self.sigma_min_m:g} m")


class GoalPredictor(_walks.PhasePredictor):
    """Classifies the goal of the walk under way and predicts along the walks to it."""

    name = "goal"

    def __init__(self, config: GoalConfig | None = None) -> None:
        self.config = config or GoalConfig()
        self.sigma_m = float("nan")
        self._goals: FloatArray | None = None

    def fit(self, train: Sequence[Episode], validation: Sequence[Episode]) -> None:
        c = self.config
        goals = _walks.task_goals(train, c.phase.goal_radius_m)
        self._templates = _walks.walk_templates(train, goals, c.samples, c.progress_step_m)
        self._from = [np.flatnonzero(self._templates.start == g) for g in range(len(goals))]
        self._speed = self._templates.typical_speed_m_s
        self._pace = self._templates.pace_spread()
        self._stand_var = _walks.standing_variance(train, c.stand_sigma_min_m)
        self._log_prior = _log_prior(goals, train, c.prior)
        self._goals, self._goals_z = goals, _walks.as_complex(goals)
        self.sigma_m = self._calibrate()

    def goal_probabilities(self, history: Trajectory) -> FloatArray:
        """P(end goal) (G,) of the walk under way; while dwelling, 1 at the goal she is at."""
        phase = self.phase(history)
        if phase.dwelling:
            return np.eye(len(self.goals_m))[phase.goal]
        return np.exp(self._match(history, phase)[0])

    def predict_in_phase(self, history: Trajectory, phase: Phase, t_k: FloatArray
                         ) -> Prediction:
        """:meth:`predict` at times t_k with her phase already located."""
        if phase.dwelling:
            return _stay(phase, t_k, self._stand_var)
        log_post, log_lik, members, s_now = self._match(history, phase)
        chosen, weights = self._components(log_post, log_lik, members)
        tpl = self._templates
        u0 = _at_progress(tpl.u_at_progress[chosen], s_now, tpl.progress_step_m)
        goal, here = self._goals_z[tpl.end[chosen]], complex(*phase.here_m)
        remaining = np.maximum(tpl.duration_s[chosen] * (1.0 - u0),
                               np.abs(goal - here) / (_walks.CATCH_UP * self._speed))
        followed = _walks.follow(tpl.path_m[chosen], u0, np.maximum(remaining, 1e-3), t_k,
                                 here, goal)
        covs = _walks.component_cov(followed, t_k, self._pace, self._stand_var)
        mean, cov = _walks.mixture(weights, followed.mean_m, covs)
        return Prediction(t_k, mean, cov)

    def _match(self, history: Trajectory, phase: Phase
               ) -> tuple[FloatArray, FloatArray, IntArray, float]:
        """log P(g | walk) (G,), log L_j of the walks from her start goal, their indices,
        and the path length she has walked."""
        xy, s = _walks.walked_progress(history, phase)
        pick = np.unique(np.rint(np.linspace(0, len(s) - 1, self.config.match_points))
                         .astype(np.int64))
        members = self._from[phase.goal]
        msd = _mean_square_distance(self._templates, members,
                                    _walks.as_complex(xy[pick])[None], s[pick][None])
        log_lik = -msd[0] / (2.0 * self.sigma_m**2)
        log_post = self._log_posterior(phase.goal, self._templates.end[members], log_lik[None])
        return log_post[0], log_lik, members, float(s[-1])

    def _log_posterior(self, start: int, ends: IntArray, log_lik: FloatArray) -> FloatArray:
        """log P(g | walk) (..., G) from log L_j (..., n) of walks ending at ``ends`` (n,)."""
        out = np.full((*log_lik.shape[:-1], len(self.goals_m)), -np.inf)
        for g in range(len(self.goals_m)):
            cols = ends == g
            if g != start and cols.any():
                out[..., g] = (logsumexp(log_lik[..., cols], axis=-1) - np.log(cols.sum())
                               + self._log_prior[start, g])
        return out - logsumexp(out, axis=-1, keepdims=True)

    def _components(self, log_post: FloatArray, log_lik: FloatArray, members: IntArray
                    ) -> tuple[IntArray, FloatArray]:
        """The best walks of each likely goal and their mixture weights."""
        chosen, weights = [], []
        ends = self._templates.end[members]
        for g in np.flatnonzero(np.exp(log_post) > WEIGHT_FLOOR):
            cols = np.flatnonzero(ends == g)
            best = cols[np.argsort(-log_lik[cols], kind="stable")[:self.config.walks_per_goal]]
            w = np.exp(log_lik[best] - log_lik[best].max())
            chosen.append(members[best])
            weights.append(np.exp(log_post[g]) * w / w.sum())
        return np.concatenate(chosen), np.concatenate(weights)

    def _calibrate(self) -> float:
        """The sigma of the grid with the best leave-one-out log posterior of the true goal."""
        c = self.config
        grid = np.geomspace(c.sigma_min_m, max(c.sigma_max_m, c.sigma_min_m), SIGMA_GRID_POINTS)
        score = np.zeros(len(grid))
        tpl = self._templates
        for start, members in enumerate(self._from):
            queries = _calibration_walks(tpl, members)
            if not len(queries):
                continue
            position = np.searchsorted(members, queries)
            for fraction in CALIBRATION_FRACTIONS:
                u = np.broadcast_to(np.linspace(0.0, fraction, c.match_points),
                                    (len(queries), c.match_points))
                q = _walks.interpolate(tpl.path_m[queries], u)
                s = _walks.interpolate(tpl.progress_m[queries], u)
                msd = _mean_square_distance(tpl, members, q, s)
                msd[np.arange(len(queries)), position] = np.inf
                log_lik = -msd[None] / (2.0 * grid[:, None, None] ** 2)
                log_post = self._log_posterior(start, tpl.end[members], log_lik)
                true = log_post[:, np.arange(len(queries)), tpl.end[queries]]
                score += np.maximum(true, np.log(1e-12)).sum(axis=1)
        return float(grid[int(np.argmax(score))]) if score.any() else 0.3


def _log_prior(goals: FloatArray, train: Sequence[Episode], prior: str) -> FloatArray:
    n = len(goals)
    p = (_walks.transition_probabilities(train, n) if prior == "transitions"
         else np.ones((n, n)))
    p = p * (1.0 - np.eye(n))
    with np.errstate(divide="ignore"):
        return np.log(p / p.sum(axis=1, keepdims=True))


def _calibration_walks(tpl: Templates, members: IntArray) -> IntArray:
    """The recorded walks among ``members`` whose pair has another recorded walk (at most
    ``CALIBRATION_WALKS``, evenly spread)."""
    keep = np.array([j for j in members if tpl.recorded[j]
                     and (tpl.recorded[tpl.of_pair(tpl.start[j], tpl.end[j])]).sum() >= 2],
                    dtype=np.int64)
    if len(keep) > CALIBRATION_WALKS:
        keep = keep[np.linspace(0, len(keep) - 1, CALIBRATION_WALKS).round().astype(np.int64)]
    return keep


def _at_progress(table: NDArray, s_m: FloatArray | float, step_m: float) -> NDArray:
    """Rows of a progress table (n, S) at path lengths s_m (any shape), linear between its
    entries: (n, *shape)."""
    x = np.clip(np.asarray(s_m) / step_m, 0.0, table.shape[1] - 1.0)
    k = np.minimum(x.astype(np.int64), table.shape[1] - 2)
    lo, hi = np.take(table, k, axis=1), np.take(table, k + 1, axis=1)
    return lo + (hi - lo) * (x - k)


def _mean_square_distance(tpl: Templates, members: IntArray, q_m: ComplexArray,
                          s_m: FloatArray) -> FloatArray:
    """D (Q, n): mean over m of |q_m - P_j(s_m)|^2 for queries q (Q, M) at s (Q, M)."""
    at = _at_progress(tpl.at_progress_m[members], s_m, tpl.progress_step_m)
    d = at - q_m[None]
    return np.mean(d.real**2 + d.imag**2, axis=-1).T


def _stay(phase: Phase, t_k: FloatArray, stand_var_m2: float) -> Prediction:
    return Prediction(t_k, np.tile(phase.here_m, (len(t_k), 1)),
                      np.tile(stand_var_m2 * np.eye(2), (len(t_k), 1, 1)))


register("goal", GoalPredictor)
