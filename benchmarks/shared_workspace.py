"""The shared-workspace trial: SIPP on its own queries against space-time A*, and the wall time
of one trial at full fidelity and at the batch profile (not a test).

One trial (seed 0, the free robot, her true positions) is run with a planner that records
every query SIPP gets (costmap, predicted occupancy, start, time, goal). The queries are then
planned again by SIPP (timed, ``--repeats`` times each, the median kept) and by the tests'
pure-Python space-time A* over the same primitives and clock (its expansions; its times are
Python's, not comparable), on the first ``--oracle-queries`` of them. Then one trial of each
robot at each fidelity profile, timed. Prints a table and one JSON object.

    .venv/bin/python benchmarks/shared_workspace.py [--repeats N] [--oracle-queries K]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np
from timing import machine_reference_ms, report

from hrc.experiments.closed_loop import SimulationConfig
from hrc.experiments.shared_workspace import SharedWorkspaceRun, TrialSpec
from navstack.config import load_toml
from navstack.errors import PlanningError

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))    # the tests' oracle
from tests.navstack.spacetime_astar import spacetime_astar

BATCH = Path(__file__).resolve().parents[1] / "data" / "robots" / "rob_at_work_3_batch.toml"


class RecordingPlanner:
    """SIPP, keeping every query it is asked."""

    def __init__(self, planner) -> None:
        self.planner, self.queries = planner, []

    def plan(self, costmap, intervals, start_m, start_t_s, goal):
        self.queries.append((costmap, intervals, np.array(start_m), start_t_s, goal))
        return self.planner.plan(costmap, intervals, start_m, start_t_s, goal)


def _recorded_queries(config: SimulationConfig) -> tuple[list, object]:
    run = SharedWorkspaceRun(TrialSpec(seed=0, person_tracking="truth"), config)
    recorder = RecordingPlanner(run.executive.planner)
    run.executive.planner = recorder
    run.run()
    return recorder.queries, recorder.planner


def _sipp(planner, query, repeats: int) -> tuple[float, int, float]:
    """(median ms, expansions, arrival s or nan)."""
    samples, expansions, arrival = [], 0, float("nan")
    for _ in range(repeats):
        began = time.perf_counter()
        try:
            path = planner.plan(*query)
            expansions, arrival = path.expansions, path.arrival_s
        except PlanningError as err:
            expansions = getattr(err, "expansions", 0)
        samples.append(1e3 * (time.perf_counter() - began))
    return statistics.median(samples), expansions, arrival


def _oracle(planner, query) -> tuple[int, float]:
    costmap, intervals, start, t0, goal = query
    c = planner.config
    result = spacetime_astar(costmap, intervals, planner.primitives(costmap.grid.resolution_m),
                             start, t0, goal, c.dt_s, c.motion.max_speed_m_s,
                             max_expansions=2_000_000)
    return result.expansions, (result.arrival_s if result.path is not None else float("nan"))


def _trial_wall_s(robot: str, config: SimulationConfig) -> tuple[float, float]:
    run = SharedWorkspaceRun(TrialSpec(robot=robot, seed=0), config)
    began = time.perf_counter()
    run.run()
    wall = time.perf_counter() - began
    return wall, run.loop.world.t_s / wall


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=5, help="SIPP runs per query (median)")
    parser.add_argument("--oracle-queries", type=int, default=40,
                        help="queries also planned by space-time A* (pure Python, slow)")
    args = parser.parse_args()
    batch = load_toml(SimulationConfig, BATCH)
    queries, planner = _recorded_queries(batch)
    sipp = [_sipp(planner, q, args.repeats) for q in queries]
    times = np.array([s[0] for s in sipp])
    expansions = np.array([s[1] for s in sipp], float)
    result = {"queries": len(queries),
              "sipp_plan_ms_median": float(np.median(times)),
              "sipp_plan_ms_p95": float(np.percentile(times, 95)),
              "sipp_expansions_median": float(np.median(expansions))}
    compared = list(range(min(args.oracle_queries, len(queries))))
    oracle = [_oracle(planner, queries[k]) for k in compared]
    arrivals = np.array([[sipp[k][2], oracle[i][1]] for i, k in enumerate(compared)])
    both = np.isfinite(arrivals).all(axis=1)
    result.update({
        "oracle_queries": len(compared),
        "oracle_expansions_median": float(np.median([o[0] for o in oracle])),
        "sipp_expansions_median_same_queries": float(np.median(expansions[compared])),
        "both_found": int(both.sum()),
        "disagree_found": int((np.isfinite(arrivals[:, 0]) != np.isfinite(arrivals[:, 1])).sum()),
        "max_arrival_difference_s": float(np.abs(np.diff(arrivals[both], axis=1)).max())
        if both.any() else 0.0})
    for profile, config in (("batch", batch), ("full", SimulationConfig())):
        for robot in ("free", "linear"):
            wall, factor = _trial_wall_s(robot, config)
            result[f"trial_{robot}_{profile}_wall_s"] = wall
            result[f"trial_{robot}_{profile}_real_time_factor"] = factor
    result["machine_reference_ms"] = machine_reference_ms()
    report(result)


if __name__ == "__main__":
    main()
