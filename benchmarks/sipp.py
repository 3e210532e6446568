"""Timed-planning times: SIPP against space-time A* around predicted people (not a test).

A 6 x 5 m workstation at 0.1 m cells (60 x 50) with a workbench and a parts rack, inflated by
the robot's 0.3 m radius; one person walking across it at 1.0-1.4 m/s, predicted 10 s ahead at
0.1 s steps with an uncertainty growing along and across the walk, grown by the robot's radius
(humans.occupancy). Random start and goal cells at least 2.5 m apart: half the goals fixed
with a 5 s dwell, half on a car on the belt (0.08 m/s) with a 10 s dwell. Both planners use the
same primitives (16-connected, 1 m/s) and clock (dt 0.05 s), so their arrivals must agree and
their expansions compare; SIPP also at its default dt 0.01 s, and on a 10 x 10 m hall
(100 x 100 cells) with two people, the size it replans at 2 Hz. SIPP is compiled (numba);
the space-time A* is the tests' pure-Python oracle, so compare its expansions, not its times
(over the instances it finishes within its expansion budget).
Prints a table and one JSON object.

    .venv/bin/python benchmarks/sipp.py [--repeats N]     (N instances per case, default 20)
"""

from __future__ import annotations

import math
import sys
import time
from pathlib import Path

import numpy as np
from timing import parse_repeats, report

from humans.occupancy import OccupancyConfig, occupancy_from_predictions
from humans.prediction.base import Prediction, prediction_times
from navstack.errors import PlanningError
from navstack.planning.costmap import Costmap, CostmapConfig
from navstack.planning.primitives import MotionConfig
from navstack.planning.sipp import SippConfig, SippPlanner
from navstack.planning.timed import TimedGoal

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))    # the tests' oracle
from tests.navstack.spacetime_astar import spacetime_astar

CELL_M = 0.1
ROBOT_RADIUS_M = 0.3
SPEED_M_S = 1.0
BELT_M_S = 0.08
OCCUPANCY = OccupancyConfig(person_radius_m=0.25 + ROBOT_RADIUS_M)
ORACLE_MAX_EXPANSIONS = 150_000    # then the oracle gives up (counted, left out)


def walker(start_m, heading_rad: float, speed_m_s: float) -> Prediction:
    """Constant velocity; standard deviation 0.05 m + 0.12 m/s t along, 0.05 + 0.06 t across."""
    t = prediction_times(10.0, 0.1)
    along = np.array([math.cos(heading_rad), math.sin(heading_rad)])
    across = np.array([-along[1], along[0]])
    mean = np.asarray(start_m) + speed_m_s * t[:, None] * along
    cov = ((0.05 + 0.12 * t) ** 2)[:, None, None] * np.outer(along, along) \
        + ((0.05 + 0.06 * t) ** 2)[:, None, None] * np.outer(across, across)
    return Prediction(t, mean, cov)


def workstation(size_m: tuple[float, float], fixtures_m: list) -> Costmap:
    lower = -0.5 * np.asarray(size_m)
    costmap = Costmap.covering(lower, -lower, CostmapConfig(
        resolution_m=CELL_M, inscribed_radius_m=ROBOT_RADIUS_M, inflation_radius_m=0.6))
    costmap.mark_polygons(np.array(fixtures_m, float))
    costmap.inflate()
    return costmap


def instance(costmap: Costmap, people: int, rng: np.random.Generator):
    """(occupancy, start, goal): people entering at the edge, heading across the room."""
    grid = costmap.grid
    half = 0.5 * np.array(grid.shape[::-1]) * CELL_M
    predictions = []
    for _ in range(people):
        side = rng.uniform(-1.0, 1.0, 2) * half
        axis = rng.integers(0, 2)
        side[axis] = rng.choice([-1.0, 1.0]) * 0.95 * half[axis]
        heading = math.atan2(*(-side[::-1])) + rng.normal(0.0, 0.4)
        predictions.append(walker(side, heading, rng.uniform(1.0, 1.4)))
    occupancy = occupancy_from_predictions(predictions, grid.origin_m, grid.shape, CELL_M,
                                           OCCUPANCY)
    lethal = costmap.cost >= 1.0
    free = np.argwhere(~lethal & ~occupancy.occupied[0])
    while True:
        start, goal = free[rng.integers(0, len(free), 2)]
        if np.hypot(*(start - goal)) * CELL_M >= 2.5:
            break
    goal_m = grid.centre_of(tuple(goal))
    if rng.random() < 0.5:
        target = TimedGoal.fixed(goal_m, dwell_s=5.0)
    else:
        ride = 30.0
        ridden_m = goal_m + np.array([BELT_M_S * ride, 0.0])
        target = TimedGoal.from_samples([(0.0, goal_m), (ride, ridden_m)], dwell_s=10.0)
    return occupancy, grid.centre_of(tuple(start)), target


def timed_plan(planner, *args):
    start = time.perf_counter()
    try:
        path = planner.plan(*args)
        arrival, expansions = path.arrival_s, path.expansions
    except PlanningError as err:
        arrival, expansions = math.inf, getattr(err, "expansions", 0)
    return time.perf_counter() - start, arrival, expansions


def oracle_plan(costmap, occupancy, start, goal, planner):
    start_s = time.perf_counter()
    try:
        result = spacetime_astar(costmap, occupancy, planner.primitives(CELL_M), start, 0.0,
                                 goal, planner.config.dt_s, SPEED_M_S, ORACLE_MAX_EXPANSIONS)
        arrival, expansions = result.arrival_s, result.expansions
    except PlanningError:
        arrival, expansions = math.nan, ORACLE_MAX_EXPANSIONS      # budget spent
    return time.perf_counter() - start_s, arrival, expansions


def summary(prefix: str, samples: list[tuple[float, float, int]]) -> dict[str, float]:
    ms = 1000.0 * np.array([s[0] for s in samples])
    return {f"{prefix}_plan_ms_median": float(np.median(ms)),
            f"{prefix}_plan_ms_p95": float(np.percentile(ms, 95)),
            f"{prefix}_expansions_mean": float(np.mean([s[2] for s in samples]))}


def main() -> None:
    instances = parse_repeats(__doc__.splitlines()[0], 20)
    rng = np.random.default_rng(2011)
    motion = MotionConfig(max_speed_m_s=SPEED_M_S)
    coarse = SippPlanner(SippConfig(dt_s=0.05, motion=motion))
    fine = SippPlanner(SippConfig(dt_s=0.01, motion=motion))
    station = workstation((6.0, 5.0), [[[-1.5, 0.8], [0.0, 0.8], [0.0, 1.4], [-1.5, 1.4]],
                                       [[1.2, -1.6], [1.8, -1.6], [1.8, 0.2], [1.2, 0.2]]])
    hall = workstation((10.0, 10.0), [[[-3.0, -1.0], [-1.0, -1.0], [-1.0, 3.0], [-3.0, 3.0]],
                                      [[1.5, -4.0], [2.5, -4.0], [2.5, 0.0], [1.5, 0.0]]])
    cases = [instance(station, 1, rng) for _ in range(instances)]
    halls = [instance(hall, 2, rng) for _ in range(instances)]
    for planner, (occupancy, start, goal) in ((coarse, cases[0]), (fine, cases[0])):
        timed_plan(planner, station, occupancy, start, 0.0, goal)          # compile
    sipp = [timed_plan(coarse, station, *case[:2], 0.0, case[2]) for case in cases]
    sipp_fine = [timed_plan(fine, station, *case[:2], 0.0, case[2]) for case in cases]
    oracle = [oracle_plan(station, *case, coarse) for case in cases]
    sipp_hall = [timed_plan(fine, hall, *case[:2], 0.0, case[2]) for case in halls]
    compared = [(s[1], o[1]) for s, o in zip(sipp, oracle, strict=True) if not math.isnan(o[1])]
    found = [(s, o) for s, o in compared if math.isfinite(s) and math.isfinite(o)]
    result: dict[str, float] = {
        "workstation_cells": station.shape[0] * station.shape[1],
        "instances": instances,
        "oracle_budget_spent": sum(math.isnan(o[1]) for o in oracle),
        "both_found": len(found),
        "both_none": sum(math.isinf(s) and math.isinf(o) for s, o in compared),
        "disagree": sum(math.isfinite(s) != math.isfinite(o) for s, o in compared),
        "max_arrival_difference_s": max((abs(s - o) for s, o in found), default=0.0),
    }
    done = [k for k, o in enumerate(oracle) if not math.isnan(o[1])]     # compared alike
    result.update(summary("sipp_dt_0.05", [sipp[k] for k in done]))
    result.update(summary("astar_python_dt_0.05", [oracle[k] for k in done]))
    result.update(summary("sipp_dt_0.01", sipp_fine))
    result["hall_cells"] = hall.shape[0] * hall.shape[1]
    result.update(summary("sipp_hall_2_people_dt_0.01", sipp_hall))
    result["sipp_hall_found"] = sum(math.isfinite(s[1]) for s in sipp_hall)
    report(result)


if __name__ == "__main__":
    main()
