"""Global planning with OMPL (Sucan, Moll & Kavraki, 2012): sampling-based, for comparison.

The robot's centre is planned in R^2 over the costmap's extent; a state is valid where the
costmap is not lethal (the costmap already inflates obstacles for the robot) and, farther
than ``endpoint_radius_m`` from the start and the goal, where its clearance is at least
``clearance_m``; OMPL checks motions between states at a resolution of about half a cell.
RRT-Connect (Kuffner & LaValle, 2000) finds a path quickly; the path is then shortened by
OMPL's simplifier. Unlike A* it does not weigh the inflation cost, so without the clearance
margin its shortened paths graze corners - which, when the corner is a car moving on the
belt, leaves the local planner no room. OMPL is imported only when this planner is built:
its bindings print leak reports at interpreter exit, and ordinary runs should stay clean.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import GoalOccupied, NoValidPathCouldBeFound, OutsideMap, StartOccupied
from navstack.geometry import FloatArray
from navstack.planning.costmap import Costmap

PLANNERS = ("rrtconnect", "rrtstar", "prm")


@dataclass(frozen=True)
class OmplConfig(StrictConfig):
    planner: str = param("rrtconnect", choices=PLANNERS, doc="OMPL geometric planner")
    time_limit_s: float = param(1.0, gt=0.0, le=60.0, unit="s", doc="planning time budget")
    seed: int = param(1, ge=1, lt=2**63,
                      doc="OMPL's random seed, so a plan is reproducible (0: OMPL ignores it)")
    simplify: bool = param(True, doc="shorten the path with OMPL's simplifier")
    clearance_m: float = param(0.15, ge=0.0, le=2.0, unit="m",
                               doc="least clearance of a valid state away from the ends")
    endpoint_radius_m: float = param(0.5, ge=0.0, le=5.0, unit="m",
                                     doc="around the start and goal only non-lethal is asked")


class OmplPlanner:
    """Global planner by name ``ompl``: points in W in, waypoints in W out."""

    def __init__(self, config: OmplConfig) -> None:
        self.config = config
        self._load_ompl()

    def _load_ompl(self) -> None:
        """Import OMPL and seed its RNG (one for the whole process, shared by all planners)."""
        from ompl import base, geometric, util

        self._base, self._geometric = base, geometric
        util.setLogLevel(util.LogLevel.LOG_WARN)
        util.RNG.setSeed(self.config.seed)

    def __getstate__(self) -> dict:
        """For pickle (a run's checkpoint): modules cannot be pickled; they are imported again
        on loading."""
        return {"config": self.config}

    def __setstate__(self, state: dict) -> None:
        self.config = state["config"]
        self._load_ompl()

    def _check(self, costmap: Costmap, start_m: FloatArray, goal_m: FloatArray) -> None:
        for point, name in ((start_m, "start"), (goal_m, "goal")):
            if not costmap.contains(costmap.cell_of(point)):
                raise OutsideMap(f"{name} {point.tolist()} m is outside the costmap")
        if costmap.lethal(costmap.cell_of(start_m)):
            raise StartOccupied(f"start {start_m.tolist()} m is inside an obstacle's inflation")
        if costmap.lethal(costmap.cell_of(goal_m)):
            raise GoalOccupied(f"goal {goal_m.tolist()} m is inside an obstacle's inflation")

    def plan(self, costmap: Costmap, start_m: ArrayLike, goal_m: ArrayLike) -> FloatArray:
        start, goal = np.asarray(start_m, float), np.asarray(goal_m, float)
        self._check(costmap, start, goal)
        base, geometric = self._base, self._geometric
        space = base.RealVectorStateSpace(2)
        bounds = base.RealVectorBounds(2)
        upper = costmap.origin_m + np.array(costmap.shape[::-1]) * costmap.config.resolution_m
        for axis in (0, 1):
            bounds.setLow(axis, float(costmap.origin_m[axis]))
            bounds.setHigh(axis, float(upper[axis]) - 1e-9)
        space.setBounds(bounds)
        setup = geometric.SimpleSetup(space)

        margin, near = self.config.clearance_m, self.config.endpoint_radius_m

        def valid(state) -> bool:
            point = (state[0], state[1])
            cell = costmap.cell_of(point)
            if not costmap.contains(cell) or costmap.lethal(cell):
                return False
            if min(math.dist(point, start), math.dist(point, goal)) <= near:
                return True
            return float(costmap.clearance[cell]) >= margin

        setup.setStateValidityChecker(valid)
        extent = float(np.max(upper - costmap.origin_m))
        setup.getSpaceInformation().setStateValidityCheckingResolution(
            0.5 * costmap.config.resolution_m / extent)
        ends = []
        for point in (start, goal):
            state = space.allocState()
            state[0], state[1] = float(point[0]), float(point[1])
            ends.append(state)
        setup.setStartAndGoalStates(ends[0], ends[1])
        planners = {"rrtconnect": geometric.RRTConnect, "rrtstar": geometric.RRTstar,
                    "prm": geometric.PRM}
        setup.setPlanner(planners[self.config.planner](setup.getSpaceInformation()))
        solved = setup.solve(self.config.time_limit_s)
        if not solved or not setup.haveExactSolutionPath():
            raise NoValidPathCouldBeFound(
                f"OMPL {self.config.planner} found no path in {self.config.time_limit_s:g} s")
        if self.config.simplify:
            setup.simplifySolution()
        path = setup.getSolutionPath()
        return np.array([[path.getState(k)[0], path.getState(k)[1]]
                         for k in range(path.getStateCount())])
