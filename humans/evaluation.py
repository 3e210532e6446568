"""Held-out evaluation of human motion predictors on workstation tasks built from real walks.

Protocol (the simulation study of Unhelkar et al., IEEE RAM 2018, with the MPS predictors of
Lasota & Shah, ICRA 2017):

1. The recorded walks are split **by trajectory** into train / validation / test (seeded
   shuffle, fractions from the config), so no recorded walk is seen in two parts.
2. Each part's walks make their own motion library (every goal-directed walk retargeted onto
   every ordered pair of the workstation's goals, :mod:`humans.library`) and from it a set of
   seeded task episodes (8 motions each, with dwells at the goals).
3. Every predictor is fitted on the training episodes (MPS also learns its per-horizon weights
   on the validation episodes) and queried on the test episodes every ``query_every_s``, once
   at least ``min_history_s`` has been observed. For a query at time t with prediction times
   t_k and the true positions x(t + t_k)::

       e_k = |mu_k - x(t + t_k)|,   ADE(h) = mean_{t_k <= h} e_k,   FDE(h) = e_k at t_k = h

   averaged over the queries whose future is observed up to t + h (the same queries for every
   predictor at a horizon).
4. Goal classification: for every test walk, the ``goal`` predictor's most probable goal after
   a fraction f of the walk (history up to depart + f duration) against the goal she reached;
   accuracy per f.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from humans.episodes import Episode, Goal
from humans.errors import DataError
from humans.library import MotionLibrary, TaskConfig, make_episode
from humans.prediction.base import MAX_HORIZON_S, Predictor, make_predictor, prediction_times
from humans.trajectory import FloatArray, Trajectory
from navstack.config import StrictConfig, param
from navstack.errors import ConfigError

GOAL_CLASSIFIER = "goal"


@dataclass(frozen=True)
class EvaluationConfig(StrictConfig):
    horizons_s: tuple[float, ...] = param((1.0, 2.0, 3.0, 5.0), gt=0.0, le=MAX_HORIZON_S,
                                          unit="s", doc="look-ahead horizons reported")
    step_s: float = param(0.1, gt=0.0, le=1.0, unit="s", doc="time between predicted points")
    query_every_s: float = param(0.5, gt=0.0, le=60.0, unit="s",
                                 doc="time between two predictions on a test episode")
    min_history_s: float = param(1.0, ge=0.0, le=60.0, unit="s",
                                 doc="observed before the first prediction of an episode")
    train_fraction: float = param(0.6, gt=0.0, lt=1.0, doc="share of the recorded walks")
    validation_fraction: float = param(0.2, gt=0.0, lt=1.0, doc="share of the recorded walks")
    train_episodes: int = param(40, ge=1, le=10_000, doc="task episodes built from train walks")
    validation_episodes: int = param(15, ge=1, le=10_000)
    test_episodes: int = param(15, ge=1, le=10_000)
    goal_fractions: tuple[float, ...] = param((0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9),
                                              gt=0.0, lt=1.0,
                                              doc="fractions of a walk observed for the goal "
                                                  "classification accuracy")
    task: TaskConfig = TaskConfig()

    def validate(self) -> None:
        shares = self.train_fraction + self.validation_fraction
        if shares >= 1.0:
            raise ConfigError("train_fraction + validation_fraction: expected < 1 (the rest "
                            f"is the test part), got {shares:g}")
        if not self.horizons_s:
            raise ConfigError("horizons_s: expected at least one horizon")
        if len(set(self.horizons_s)) < len(self.horizons_s):
            raise ConfigError(f"horizons_s: expected distinct horizons, got "
                              f"{', '.join(f'{h:g}' for h in self.horizons_s)}")
        for h in self.horizons_s:
            if abs(h / self.step_s - round(h / self.step_s)) > 1e-6:
                raise ConfigError(f"horizons_s: {h:g} s is not a whole number of "
                                f"step_s = {self.step_s:g} s")

    @property
    def max_horizon_s(self) -> float:
        return max(self.horizons_s)


@dataclass(frozen=True)
class Split:
    """The recorded walks of each part, and the task episodes built from them."""

    walks: dict[str, tuple[Trajectory, ...]]
    episodes: dict[str, tuple[Episode, ...]]
    libraries: dict[str, MotionLibrary]


PARTS = ("train", "validation", "test")


def split_walks(walks: Sequence[Trajectory], config: EvaluationConfig,
                rng: np.random.Generator) -> dict[str, tuple[Trajectory, ...]]:
    """A seeded shuffle of the recorded walks cut into train / validation / test; each part
    gets at least one walk, so at least three are needed (a DataError otherwise)."""
    if len(walks) < len(PARTS):
        raise DataError(f"expected at least {len(PARTS)} recorded walks to split by trajectory "
                        f"into {', '.join(PARTS)}, got {len(walks)}")
    order = rng.permutation(len(walks))
    n_val = max(1, round(config.validation_fraction * len(walks)))
    n_train = min(max(1, round(config.train_fraction * len(walks))), len(walks) - n_val - 1)
    cuts = {"train": order[:n_train], "validation": order[n_train:n_train + n_val],
            "test": order[n_train + n_val:]}
    return {part: tuple(walks[i] for i in sorted(index)) for part, index in cuts.items()}


def build_split(walks: Sequence[Trajectory], goals: Sequence[Goal], config: EvaluationConfig,
                rng: np.random.Generator) -> Split:
    """Split the walks, make one motion library per part and the episodes of each part."""
    parts = split_walks(walks, config, rng)
    counts = {"train": config.train_episodes, "validation": config.validation_episodes,
              "test": config.test_episodes}
    libraries, episodes = {}, {}
    for part in PARTS:
        try:
            library = MotionLibrary(parts[part], tuple(goals))
        except DataError as err:
            raise DataError(f"{part} part of the split ({len(parts[part])} recorded walks): "
                            f"{err}") from None
        libraries[part] = library
        episodes[part] = tuple(make_episode(library, config.task, rng, f"{part}-{k}")
                               for k in range(counts[part]))
    return Split(parts, episodes, libraries)


def query_times(episode: Episode, config: EvaluationConfig) -> FloatArray:
    """The times at which a test episode is queried."""
    t = episode.trajectory.t_s
    first = t[0] + config.min_history_s
    return np.arange(first, t[-1] - config.step_s + 1e-9, config.query_every_s)


def displacement_errors(predictor: Predictor, episodes: Sequence[Episode],
                        config: EvaluationConfig) -> dict[float, tuple[FloatArray, FloatArray]]:
    """(ADE per query, FDE per query) at each horizon; a query counts at a horizon when the
    episode goes on at least that long after it."""
    times = prediction_times(config.max_horizon_s, config.step_s)
    per_horizon: dict[float, tuple[list[float], list[float]]] = {
        h: ([], []) for h in config.horizons_s}
    for episode in episodes:
        end = float(episode.trajectory.t_s[-1])
        for t in query_times(episode, config):
            prediction = predictor.predict(episode.history(t), config.max_horizon_s,
                                           config.step_s)
            errors = np.hypot(*(prediction.mean_m - episode.trajectory.position_at(t + times)).T)
            for h, (ade, fde) in per_horizon.items():
                if t + h > end + 1e-9:
                    continue
                upto = times <= h + 1e-9
                ade.append(float(errors[upto].mean()))
                fde.append(float(errors[upto][-1]))
    return {h: (np.asarray(a), np.asarray(f)) for h, (a, f) in per_horizon.items()}


def goal_accuracy(goal_probabilities: Callable[[Trajectory], FloatArray],
                  episodes: Sequence[Episode], fractions: Sequence[float]) -> dict[float, float]:
    """Share of the walks whose most probable goal, after each fraction of the walk, is the
    goal the person reached."""
    hits = {f: [] for f in fractions}
    for episode in episodes:
        for walk in episode.walks:
            for f in fractions:
                seen = episode.history(walk.depart_s + f * walk.duration_s)
                hits[f].append(int(np.argmax(goal_probabilities(seen))) == walk.end_goal)
    return {f: float(np.mean(h)) for f, h in hits.items()}


def _key(value: float) -> str:
    return f"{value:g}"


def evaluate(walks: Sequence[Trajectory], goals: Sequence[Goal], names: Sequence[str],
             config: EvaluationConfig, rng: np.random.Generator,
             progress: Callable[[str], None] | None = None) -> dict:
    """Fit every named predictor on the training part, report errors on the test part."""
    split = build_split(walks, goals, config, rng)
    report = progress or (lambda _message: None)
    out: dict = {"predictors": {}, "horizons_s": list(config.horizons_s),
                 "n_goals": len(goals)}
    fitted: dict[str, Predictor] = {}
    for name in dict.fromkeys([*names, GOAL_CLASSIFIER]):
        report(f"fitting {name}")
        predictor = make_predictor(name)
        predictor.fit(split.episodes["train"], split.episodes["validation"])
        fitted[name] = predictor
    queries: dict[str, int] = {}
    for name in names:
        report(f"evaluating {name} on {len(split.episodes['test'])} test episodes")
        errors = displacement_errors(fitted[name], split.episodes["test"], config)
        out["predictors"][name] = {
            "ade_m": {_key(h): _mean(a) for h, (a, _f) in errors.items()},
            "fde_m": {_key(h): _mean(f) for h, (_a, f) in errors.items()}}
        queries = {_key(h): len(a) for h, (a, _f) in errors.items()}
    classifier = fitted[GOAL_CLASSIFIER]
    accuracy = goal_accuracy(classifier.goal_probabilities,  # type: ignore[attr-defined]
                             split.episodes["test"], config.goal_fractions)
    out["goal_accuracy"] = {_key(f): a for f, a in accuracy.items()}
    out["goal_classifier"] = GOAL_CLASSIFIER
    out["n_queries"] = queries
    for part in PARTS:
        out[f"n_{part}_trajectories"] = len(split.libraries[part].kept)
        out[f"n_{part}_episodes"] = len(split.episodes[part])
    out["n_test_walks"] = sum(len(e.walks) for e in split.episodes["test"])
    return out


def _mean(values: FloatArray) -> float | None:
    return float(values.mean()) if len(values) else None

