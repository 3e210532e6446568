"""Held-out evaluation: the split, ADE/FDE against known answers, goal accuracy, and the
acceptance numbers on the project's recorded walks."""

from dataclasses import replace

import numpy as np
import pytest

from humans.datasets import default_data_path, load_trajectories
from humans.episodes import Episode, Goal, Walk
from humans.errors import DataError
from humans.evaluation import (
    EvaluationConfig,
    displacement_errors,
    evaluate,
    goal_accuracy,
    query_times,
    split_walks,
)
from humans.prediction.base import Prediction, prediction_times
from humans.trajectory import Trajectory
from navstack.errors import ConfigError

GOALS = (Goal("rack", 1.9, -3.7), Goal("table", -1.9, -1.9), Goal("line-upstream", -1.8, -0.4),
         Goal("line-downstream", 1.8, -0.4))


def _straight_episode(speed_m_s: float = 1.0) -> Episode:
    """Stand 2 s at (0, 0), walk 4 m along x, stand 4 s."""
    t = np.arange(0.0, 10.0001, 0.1)
    x = np.clip(t - 2.0, 0.0, 4.0 / speed_m_s) * speed_m_s
    trace = Trajectory("p", t, np.stack([x, np.zeros_like(x)], axis=1))
    goals = (Goal("a", 0.0, 0.0), Goal("b", 4.0, 0.0))
    return Episode(trace, goals, (Walk(0, 1, 2.0, 2.0 + 4.0 / speed_m_s),))


class _Shifted:
    """Predicts the true future moved by a fixed offset: ADE = FDE = |offset|."""

    name = "shifted"

    def __init__(self, episode: Episode, offset_m: float) -> None:
        self.episode, self.offset_m = episode, offset_m

    def fit(self, train, validation) -> None: ...

    def predict(self, history, horizon_s=10.0, step_s=0.1) -> Prediction:
        t = prediction_times(horizon_s, step_s)
        truth = self.episode.trajectory.position_at(history.t_s[-1] + t)
        return Prediction(t, truth + np.array([0.0, self.offset_m]), np.zeros((len(t), 2, 2)))


class _Frozen(_Shifted):
    """Predicts she stays where she is (a known error while walking at 1 m/s)."""

    def predict(self, history, horizon_s=10.0, step_s=0.1) -> Prediction:
        t = prediction_times(horizon_s, step_s)
        return Prediction(t, np.repeat(history.xy_m[-1:], len(t), axis=0),
                          np.zeros((len(t), 2, 2)))


def test_split_is_by_trajectory_disjoint_and_seeded():
    walks = [Trajectory(f"w{k}", [0.0, 1.0], [[0.0, 0.0], [1.0, 0.0]]) for k in range(20)]
    parts = split_walks(walks, EvaluationConfig(), np.random.default_rng(4))
    ids = {part: {w.agent_id for w in ws} for part, ws in parts.items()}
    assert [len(ids[p]) for p in ("train", "validation", "test")] == [12, 4, 4]
    assert not (ids["train"] & ids["test"] or ids["train"] & ids["validation"]
                or ids["validation"] & ids["test"])
    again = split_walks(walks, EvaluationConfig(), np.random.default_rng(4))
    assert {p: [w.agent_id for w in ws] for p, ws in again.items()} == \
        {p: [w.agent_id for w in ws] for p, ws in parts.items()}


@pytest.mark.parametrize("n, sizes", [(3, [1, 1, 1]), (4, [2, 1, 1]), (5, [3, 1, 1]),
                                      (7, [4, 1, 2])])
def test_a_small_split_gives_every_part_a_walk(n, sizes):
    walks = [Trajectory(f"w{k}", [0.0, 1.0], [[0.0, 0.0], [1.0, 0.0]]) for k in range(n)]
    parts = split_walks(walks, EvaluationConfig(), np.random.default_rng(0))
    assert [len(parts[p]) for p in ("train", "validation", "test")] == sizes


def test_repeated_horizons_are_refused():
    with pytest.raises(ConfigError, match="horizons_s: expected distinct horizons, got 1, 2, 1"):
        EvaluationConfig(horizons_s=(1.0, 2.0, 1.0))


@pytest.mark.parametrize("n", [0, 1, 2])
def test_fewer_than_three_walks_cannot_be_split(n):
    walks = [Trajectory(f"w{k}", [0.0, 1.0], [[0.0, 0.0], [1.0, 0.0]]) for k in range(n)]
    with pytest.raises(DataError, match=f"expected at least 3 recorded walks .* got {n}"):
        split_walks(walks, EvaluationConfig(), np.random.default_rng(0))


def test_displacement_errors_of_a_shifted_oracle_equal_the_shift():
    episode = _straight_episode()
    config = EvaluationConfig()
    errors = displacement_errors(_Shifted(episode, 0.3), [episode], config)
    for h, (ade, fde) in errors.items():
        assert np.allclose(ade, 0.3) and np.allclose(fde, 0.3), h
        # queries every 0.5 s from 1 s on whose future reaches t + h within the 10 s episode
        assert len(ade) == sum(t + h <= 10.0 + 1e-9 for t in query_times(episode, config))


def test_displacement_errors_of_standing_still_while_she_walks():
    episode = _straight_episode(speed_m_s=1.0)
    config = replace(EvaluationConfig(), horizons_s=(1.0,), query_every_s=1.0,
                     min_history_s=3.0)
    ade, fde = displacement_errors(_Frozen(episode, 0.0), [episode], config)[1.0]
    # queries at 3, 4, 5 s (walking at 1 m/s until 6 s): error k * 0.1 m at step k
    assert np.allclose(fde[:3], 1.0) and np.allclose(ade[:3], np.mean(np.arange(1, 11) * 0.1))
    assert np.allclose(fde[-4:], 0.0)                    # from 6 s she stands: no error


def test_goal_accuracy_counts_the_most_probable_goal():
    episode = _straight_episode()
    right = goal_accuracy(lambda history: np.array([0.1, 0.9]), [episode], (0.2, 0.8))
    wrong = goal_accuracy(lambda history: np.array([0.9, 0.1]), [episode], (0.2, 0.8))
    late = goal_accuracy(lambda history: np.array([0.0, 1.0]) if history.xy_m[-1, 0] > 2.0
                         else np.array([1.0, 0.0]), [episode], (0.2, 0.8))
    assert right == {0.2: 1.0, 0.8: 1.0} and wrong == {0.2: 0.0, 0.8: 0.0}
    assert late == {0.2: 0.0, 0.8: 1.0}


@pytest.mark.parametrize("field, value", [("horizons_s", (1.0, 1.05)), ("horizons_s", (12.0,)),
                                          ("train_fraction", 0.9)])
def test_bad_evaluation_config_names_the_field(field, value):
    with pytest.raises(ConfigError, match=field.split("_")[0]):
        replace(EvaluationConfig(), **{field: value})


@pytest.fixture(scope="module")
def real_data_metrics():
    walks = load_trajectories(default_data_path())
    config = replace(EvaluationConfig(), train_episodes=20, validation_episodes=8,
                     test_episodes=8)
    return evaluate(walks, GOALS, ("cv", "mps"), config, np.random.default_rng(0))


def test_mps_beats_cv_on_held_out_real_walks(real_data_metrics):
    """The issue's acceptance: lower ADE than cv at horizons >= 2 s, no worse at 1 s."""
    cv = real_data_metrics["predictors"]["cv"]["ade_m"]
    mps = real_data_metrics["predictors"]["mps"]["ade_m"]
    assert mps["1"] <= cv["1"]
    for h in ("2", "3", "5"):
        assert mps[h] < 0.8 * cv[h], h
    assert real_data_metrics["n_test_trajectories"] >= 20
    assert real_data_metrics["n_queries"]["5"] > 500


def test_goal_classification_improves_with_the_walk_seen(real_data_metrics):
    accuracy = real_data_metrics["goal_accuracy"]
    assert accuracy["0.1"] > 1.0 / 3.0                    # better than chance from the start
    assert accuracy["0.5"] >= 0.9 and accuracy["0.9"] >= accuracy["0.5"]
