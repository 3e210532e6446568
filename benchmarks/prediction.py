"""Human-prediction times for the planners, measured on demand (not a test).

One occupancy build: a walker at 1.4 m/s, predicted 10 s ahead at 0.1 s steps with an
uncertainty growing along and across the walk, on the default workstation's extent
(x -3.5..3.5 m, y -5.5..5.5 m, 0.05 m cells); the union of three such walkers; a safe-interval
query of one cell the walker crosses; one ``mps`` prediction 10 s ahead at 0.1 s steps, fitted
on task episodes built from the project's recorded walks, asked while the person walks and
while she dwells. Prints a table and one JSON object.

    .venv/bin/python benchmarks/prediction.py [--repeats N]
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
from timing import median_s, parse_repeats, report

from humans.occupancy import occupancy_from_prediction, occupancy_from_predictions
from humans.prediction.base import Prediction, prediction_times

ORIGIN_M = (-3.5, -5.5)           # the default workstation's extent, 0.05 m cells
SHAPE = (220, 140)                # (rows along y, cols along x)
RESOLUTION_M = 0.05
WALKER_SPEED_M_S = 1.4


def walker(start_m: tuple[float, float], heading_rad: float) -> Prediction:
    """Constant velocity, with a standard deviation of 0.05 m + 0.12 m/s t along the walk and
    0.05 m + 0.06 m/s t across it."""
    t = prediction_times(10.0, 0.1)
    along = np.array([math.cos(heading_rad), math.sin(heading_rad)])
    across = np.array([-along[1], along[0]])
    mean = np.asarray(start_m) + WALKER_SPEED_M_S * t[:, None] * along
    cov = ((0.05 + 0.12 * t) ** 2)[:, None, None] * np.outer(along, along) \
        + ((0.05 + 0.06 * t) ** 2)[:, None, None] * np.outer(across, across)
    return Prediction(t, mean, cov)


def mps_timings() -> list[tuple[str, Callable[[], object]]]:
    """(key, one mps predict call) while walking and while dwelling, on a fitted mps."""
    from hrc.layout import default_layout_path, load_layout
    from humans.datasets import default_data_path, load_trajectories
    from humans.library import MotionLibrary, TaskConfig, make_episode
    from humans.prediction.base import make_predictor

    library = MotionLibrary(load_trajectories(default_data_path()),
                            load_layout(default_layout_path()).human_goals)
    rng = np.random.default_rng(0)
    episodes = [make_episode(library, TaskConfig(), rng) for _ in range(25)]
    mps = make_predictor("mps")
    mps.fit(episodes[:20], episodes[20:])
    episode = episodes[-1]
    walk = episode.walks[0]
    walking = episode.history(0.5 * (walk.depart_s + walk.arrive_s))
    dwelling = episode.history(walk.arrive_s + 1.0)
    return [("mps_predict_walking_ms", lambda: mps.predict(walking, 10.0, 0.1)),
            ("mps_predict_dwelling_ms", lambda: mps.predict(dwelling, 10.0, 0.1))]


def main() -> None:
    repeats = parse_repeats(__doc__.splitlines()[0], 50)
    grid = (ORIGIN_M, SHAPE, RESOLUTION_M)
    diagonal = math.atan2(9.0, 6.0)
    person = walker((-3.0, -4.5), diagonal)
    people = [person, walker((3.0, -4.5), math.pi - diagonal), walker((0.0, 5.0), -0.5 * math.pi)]
    occupancy = occupancy_from_prediction(person, *grid)
    crossed = occupancy.shape[0] // 2, occupancy.shape[1] // 2
    result = {
        "grid_cells": SHAPE[0] * SHAPE[1],
        "occupancy_steps": occupancy.n_steps,
        "occupied_cell_steps": int(occupancy.occupied.sum()),
        "occupancy_build_ms": 1000 * median_s(lambda: occupancy_from_prediction(person, *grid),
                                              repeats),
        "occupancy_build_3_people_ms": 1000 * median_s(
            lambda: occupancy_from_predictions(people, *grid), repeats),
        "free_intervals_us": 1e6 * median_s(lambda: occupancy.free_intervals(crossed),
                                            repeats * 10),
    }
    result.update({key: 1000 * median_s(fn, repeats) for key, fn in mps_timings()})
    report(result)


if __name__ == "__main__":
    main()
