"""``mps``: the multiple-predictor system, learning which predictor is best at each look-ahead.

Lasota & Shah, "A multiple-predictor approach to human motion prediction", ICRA 2017: the
velocity-based projection (``cv``), the goal classifier (``goal``) and the goal-sequence model
(``sequence``) are each best at some look-ahead, and which one can be learned from task data.

**Fit.** The components are fitted on the training episodes (``goal`` with the transition
prior, so it knows the task order before the walk tells). Then, on the validation episodes
(the training ones if none are given), at query times every ``query_step_s`` (once
``min_history_s`` is seen; at most ``max_queries`` of them, evenly spread), each component
predicts at t_k = ``fit_step_s``, 2 ``fit_step_s``, ... 10 s, with residuals
``r_ik = mu_i(t_k) - x(t + t_k)``. Per phase
(``walking`` or ``dwelling`` at the query, located from the history as at prediction time,
with the ``goal`` component's phase settings: standing, ``cv`` cannot know that she will
leave, walking, ``sequence`` ignores where she heads) and per horizon, the weights are the
point of the simplex grid ``w in {0, step, ..., 1}^3, sum w = 1`` with the least loss of the
combined mean over the queries at the horizons within ``smooth_s`` (pooled, which smooths
the weights across neighbouring horizons):

    distance (default): L_k(w) = sum_{q, |t_j - t_k| <= smooth_s} |sum_i w_i r_qij|,
    squared:            L_k(w) = sum_{q, |t_j - t_k| <= smooth_s} |sum_i w_i r_qij|^2
                               = w^T (sum_{q, j} R_qj) w,     R_qj = [r_qij . r_qi'j]_{i i'}.

``distance`` minimises what the displacement errors (ADE, FDE) measure; the squared loss needs
only the 3 x 3 Gram matrices of the residuals but pulls the mean of a two-outcome future
("still here" or "gone") between the outcomes, near neither (on the held-out real-data
episodes its ADE is 15-25 % higher). A phase with no query at a horizon
takes the weights of both phases pooled, and with no query at all, ``cv``.

**Predict.** The components' predictions mixed with the weights of her phase, linear between
the fitted horizons: ``mu = sum_i w_i mu_i``, ``C = sum_i w_i (C_i + (mu_i - mu)(mu_i -
mu)^T)``. :attr:`MpsPredictor.weights` holds the learned weights for the report.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from humans.episodes import Episode
from humans.prediction import _walks
from humans.prediction._walks import ComplexArray, IntArray
from humans.prediction.base import MAX_HORIZON_S, Prediction, prediction_times, register
from humans.prediction.cv import CvConfig, CvPredictor
from humans.prediction.goal import GoalConfig, GoalPredictor
from humans.prediction.sequence import SequenceConfig, SequencePredictor
from humans.trajectory import FloatArray, Trajectory
from navstack.config import StrictConfig, param
from navstack.errors import ConfigError

COMPONENTS = ("cv", "goal", "sequence")
PHASES = ("walking", "dwelling")


@dataclass(frozen=True)
class MpsConfig(StrictConfig):
    query_step_s: float = param(0.5, gt=0.0, le=60.0, unit="s",
                                doc="time between two weight-fitting queries of an episode")
    min_history_s: float = param(1.0, ge=0.0, le=60.0, unit="s",
                                 doc="history seen before the first weight-fitting query")
    max_queries: int = param(2000, ge=1, le=1_000_000,
                             doc="at most this many weight-fitting queries, evenly spread")
    fit_step_s: float = param(0.1, gt=0.0, le=1.0, unit="s",
                              doc="time between two horizons with their own weights")
    grid_step: float = param(0.05, gt=0.0, le=1.0, doc="step of the simplex grid of weights")
    smooth_s: float = param(0.5, ge=0.0, le=MAX_HORIZON_S, unit="s",
                            doc="horizons this close share their errors when fitting weights")
    per_phase: bool = param(True, doc="separate weights while walking and while dwelling")
    loss: str = param("distance", choices=("squared", "distance"),
                      doc="minimised over the validation queries: squared or plain "
                          "displacement error of the combined mean")
    cv: CvConfig = CvConfig()
    goal: GoalConfig = GoalConfig(prior="transitions")
    sequence: SequenceConfig = SequenceConfig()

    def validate(self) -> None:
        if abs(1.0 / self.grid_step - round(1.0 / self.grid_step)) > 1e-9:
            raise ConfigError(f"grid_step: expected 1 / n for a whole n, got {self.grid_step:g}")


@dataclass(frozen=True)
class MpsWeights:
    """Convex weights (K, 3) of the components at horizons ``t_s`` (K,) for each phase."""

    t_s: FloatArray
    components: tuple[str, ...]
    by_phase: dict[str, FloatArray]

    def at(self, phase: str, t_s: FloatArray) -> FloatArray:
        """Weights (T, 3) at times t_s, linear between the fitted horizons."""
        w = self.by_phase[phase]
        return np.stack([np.interp(t_s, self.t_s, w[:, i]) for i in range(w.shape[1])], axis=1)


def simplex_grid(step: float, k: int = len(COMPONENTS)) -> FloatArray:
    """Every w (M, k) with entries in {0, step, ..., 1} summing to 1."""
    n = round(1.0 / step)
    points = [p for p in np.ndindex(*(n + 1,) * (k - 1)) if sum(p) <= n]
    return np.array([[*p, n - sum(p)] for p in points], float) / n


class MpsPredictor:
    """cv, goal and sequence mixed with per-horizon weights learned on validation data."""

    name = "mps"

    def __init__(self, config: MpsConfig | None = None) -> None:
        self.config = config or MpsConfig()
        self.cv = CvPredictor(self.config.cv)
        self.goal = GoalPredictor(self.config.goal)
        self.sequence = SequencePredictor(self.config.sequence)
        self._weights: MpsWeights | None = None

    @property
    def components(self) -> tuple[CvPredictor, GoalPredictor, SequencePredictor]:
        return self.cv, self.goal, self.sequence

    @property
    def weights(self) -> MpsWeights:
        return _walks.fitted(self._weights, self.name)

    def fit(self, train: Sequence[Episode], validation: Sequence[Episode]) -> None:
        for component in self.components:
            component.fit(train, validation)
        c = self.config
        t_k = prediction_times(MAX_HORIZON_S, c.fit_step_s)
        grid = simplex_grid(c.grid_step)
        loss, count = loss_tables(*self._residuals(validation or train, t_k), grid, c.loss)
        self._weights = MpsWeights(t_k, COMPONENTS, self._solve(grid, loss, count))

    def _residuals(self, episodes: Sequence[Episode], t_k: FloatArray
                   ) -> tuple[ComplexArray, NDArray[np.bool_], IntArray]:
        """Residuals mu_i(t_k) - x(t + t_k) (Q, 3, K) of every query (0 where the episode
        has ended), whether x(t + t_k) is known (Q, K), and the phase of each query (Q,)."""
        residuals, seen, phases = [], [], []
        for episode, t_q in self._queries(episodes):
            end = episode.trajectory.t_s[-1]
            history = episode.history(t_q)
            future = history.t_s[-1] + t_k
            phase = self.goal.phase(history)
            means = np.stack([p.mean_m for p in self._predictions(history, phase, t_k)])
            known = future <= end + 1e-9
            r = _walks.as_complex(means - episode.trajectory.position_at(future)[None])
            residuals.append(r * known)
            seen.append(known)
            phases.append(int(phase.dwelling))
        shape = (len(COMPONENTS), len(t_k))
        return (np.array(residuals, complex).reshape(-1, *shape),
                np.array(seen, bool).reshape(-1, len(t_k)), np.array(phases, np.int64))

    def _queries(self, episodes: Sequence[Episode]) -> list[tuple[Episode, float]]:
        """(episode, time) of the weight-fitting queries: every ``query_step_s``, at most
        ``max_queries`` of them evenly spread."""
        c = self.config
        queries = [(e, float(t_q)) for e in episodes
                   for t_q in np.arange(e.trajectory.t_s[0] + c.min_history_s,
                                        e.trajectory.t_s[-1] - c.fit_step_s + 1e-9,
                                        c.query_step_s)]
        if len(queries) <= c.max_queries:
            return queries
        keep = np.linspace(0, len(queries) - 1, c.max_queries).round().astype(np.int64)
        return [queries[k] for k in keep]

    def _predictions(self, history: Trajectory, phase: _walks.Phase, t_k: FloatArray
                     ) -> list[Prediction]:
        """The components' predictions, her phase located once (t_k from prediction_times)."""
        horizon_s, step_s = float(t_k[-1]), float(t_k[0])
        return [self.cv.predict(history, horizon_s, step_s),
                self.goal.predict_in_phase(history, phase, t_k),
                self.sequence.predict_in_phase(history, phase, t_k)]

    def _solve(self, grid: FloatArray, loss: FloatArray, count: FloatArray
               ) -> dict[str, FloatArray]:
        c = self.config
        width = round(c.smooth_s / c.fit_step_s)
        pooled = _best(grid, *_smoothed(loss.sum(axis=0), count.sum(axis=0), width))
        if not c.per_phase:
            return dict.fromkeys(PHASES, pooled)
        out = {}
        for p, name in enumerate(PHASES):
            summed, n = _smoothed(loss[p], count[p], width)
            out[name] = np.where((n > 0)[:, None], _best(grid, summed, n), pooled)
        return out

    def predict(self, history: Trajectory, horizon_s: float = MAX_HORIZON_S,
                step_s: float = 0.1) -> Prediction:
        t_k = prediction_times(horizon_s, step_s)
        learned = self.weights
        phase = self.goal.phase(history)
        weights = learned.at(PHASES[int(phase.dwelling)], t_k)
        parts = self._predictions(history, phase, t_k)
        means = _walks.as_complex(np.stack([p.mean_m for p in parts]))
        covs = _walks.Covariance.of(np.stack([p.cov_m2 for p in parts]))
        mean, cov = _walks.mixture(weights.T, means, covs)
        return Prediction(t_k, mean, cov)


def loss_tables(residuals: ComplexArray, seen: NDArray[np.bool_], phases: IntArray,
                grid: FloatArray, loss: str) -> tuple[FloatArray, FloatArray]:
    """Summed loss (phases, K, M) of every grid point's combined mean, and query counts
    (phases, K). ``squared``: sum |sum_i w_i r_i|^2 = w^T (sum R_k) w; ``distance``:
    sum |sum_i w_i r_i|."""
    masks = np.stack([seen & (phases == p)[:, None] for p in range(len(PHASES))]).astype(float)
    if loss == "squared":
        gram = np.einsum("pqk,qik,qjk->pkij", masks, residuals, residuals.conj()).real
        table = np.einsum("gi,pkij,gj->pkg", grid, gram, grid)
    else:
        table = np.stack([masks[:, :, k] @ np.abs(grid @ residuals[:, :, k].T).T
                          for k in range(residuals.shape[2])], axis=1)
    return table, masks.sum(axis=1)


def _smoothed(loss: FloatArray, count: FloatArray, width: int) -> tuple[FloatArray, FloatArray]:
    """Loss sums (K, M) and counts (K,) summed over the horizons within ``width`` steps."""
    k = np.arange(len(count))
    lo, hi = np.clip(k - width, 0, None), np.clip(k + width + 1, None, len(count))

    return _walks.window_sums(loss, lo, hi), _walks.window_sums(count, lo, hi)


def _best(grid: FloatArray, loss: FloatArray, count: FloatArray) -> FloatArray:
    """Per horizon, the grid point of least loss (cv alone where there is no query)."""
    best = grid[np.argmin(loss, axis=1)]
    return np.where((count > 0)[:, None], best, np.eye(len(COMPONENTS))[0])


register("mps", MpsPredictor)
