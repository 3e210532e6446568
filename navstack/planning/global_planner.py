"""The global-planner seam: a Protocol and a registry by name (``global_planner = "astar"``)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray
from navstack.planning.astar import AStarConfig, AStarPlanner
from navstack.planning.costmap import Costmap
from navstack.planning.ompl_planner import OmplConfig, OmplPlanner


class GlobalPlanner(Protocol):
    def plan(self, costmap: Costmap, start_m: ArrayLike, goal_m: ArrayLike) -> FloatArray:
        """Waypoints (N, 2) in W from start to goal, or a typed PlanningError."""
        ...


@dataclass(frozen=True)
class GlobalPlannerConfig(StrictConfig):
    global_planner: str = param("astar", choices=("astar", "ompl"), doc="planner by name")
    astar: AStarConfig = AStarConfig()
    ompl: OmplConfig = OmplConfig()


GLOBAL_PLANNERS: dict[str, Callable[[GlobalPlannerConfig], GlobalPlanner]] = {
    "astar": lambda c: AStarPlanner(c.astar),
    "ompl": lambda c: OmplPlanner(c.ompl),     # imports OMPL only now
}


def make_global_planner(config: GlobalPlannerConfig) -> GlobalPlanner:
    return GLOBAL_PLANNERS[config.global_planner](config)
