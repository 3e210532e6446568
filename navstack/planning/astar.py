"""Global planning on a costmap: A* over 8-connected cells (Hart, Nilsson & Raphael, 1968).

Moving from a cell to a neighbour costs its length times a penalty for the cost of the cell
entered, so plans keep away from obstacles when that is cheap::

    c(u, v) = s |v - u| (1 + w cost(v)),        |v - u| in {1, sqrt 2} cells

with s the cell size and w ``cost_weight``. Lethal cells are never entered and a diagonal
step may not cut a corner: both cells it passes between must be non-lethal. The heuristic is
the octile distance h = s (dmax + (sqrt 2 - 1) dmin), admissible and consistent because every
step costs at least its length, so A* returns a cheapest path.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import GoalOccupied, NoValidPathCouldBeFound, OutsideMap, StartOccupied
from navstack.geometry import FloatArray
from navstack.planning.costmap import Costmap

NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
SQRT2 = math.sqrt(2.0)


@dataclass(frozen=True)
class AStarConfig(StrictConfig):
    cost_weight: float = param(5.0, ge=0.0, doc="w: how much a cell's cost lengthens a step")


@dataclass(frozen=True)
class GridPlan:
    cells: tuple[tuple[int, int], ...]
    cost_m: float                  # path cost in m (length weighted by the cell costs)
    expansions: int

    def waypoints_m(self, costmap: Costmap) -> FloatArray:
        return np.array([costmap.centre_of(c) for c in self.cells])


def step_cost(costmap: Costmap, v: tuple[int, int], diagonal: bool, weight: float) -> float:
    length = costmap.config.resolution_m * (SQRT2 if diagonal else 1.0)
    return length * (1.0 + weight * float(costmap.cost[v]))


def octile(a: tuple[int, int], b: tuple[int, int], cell_m: float) -> float:
    di, dj = abs(a[0] - b[0]), abs(a[1] - b[1])
    return cell_m * (max(di, dj) + (SQRT2 - 1.0) * min(di, dj))


def successors(costmap: Costmap, u: tuple[int, int], weight: float):
    """(neighbour, step cost) for every admissible move from u."""
    for di, dj in NEIGHBOURS:
        v = (u[0] + di, u[1] + dj)
        if not costmap.contains(v) or costmap.lethal(v):
            continue
        diagonal = di != 0 and dj != 0
        if diagonal and (costmap.lethal((u[0] + di, u[1])) or costmap.lethal((u[0], u[1] + dj))):
            continue
        yield v, step_cost(costmap, v, diagonal, weight)


def plan_cells(costmap: Costmap, start: tuple[int, int], goal: tuple[int, int],
               config: AStarConfig) -> GridPlan:
    """Cheapest 8-connected path of cells from start to goal; typed errors when there is none."""
    for cell, error in ((start, "start"), (goal, "goal")):
        if not costmap.contains(cell):
            raise OutsideMap(f"{error} cell {cell} is outside the {costmap.shape} costmap")
    if costmap.lethal(start):
        raise StartOccupied(f"start cell {start} is inside an obstacle or its inflation")
    if costmap.lethal(goal):
        raise GoalOccupied(f"goal cell {goal} is inside an obstacle or its inflation")
    cell_m = costmap.config.resolution_m
    g = {start: 0.0}
    parent: dict[tuple[int, int], tuple[int, int]] = {}
    frontier = [(octile(start, goal, cell_m), 0.0, start)]
    closed: set[tuple[int, int]] = set()
    while frontier:
        _, g_u, u = heapq.heappop(frontier)
        if u in closed:
            continue
        if u == goal:
            return GridPlan(_walk_back(parent, goal), g_u, len(closed))
        closed.add(u)
        for v, cost in successors(costmap, u, config.cost_weight):
            g_v = g_u + cost
            if g_v < g.get(v, math.inf):
                g[v], parent[v] = g_v, u
                heapq.heappush(frontier, (g_v + octile(v, goal, cell_m), g_v, v))
    raise NoValidPathCouldBeFound(f"no free path from cell {start} to cell {goal}")


def _walk_back(parent: dict, goal: tuple[int, int]) -> tuple[tuple[int, int], ...]:
    cells = [goal]
    while cells[-1] in parent:
        cells.append(parent[cells[-1]])
    return tuple(reversed(cells))


class AStarPlanner:
    """Global planner by name ``astar``: points in W in, waypoints in W out."""

    def __init__(self, config: AStarConfig) -> None:
        self.config = config

    def plan(self, costmap: Costmap, start_m: ArrayLike, goal_m: ArrayLike) -> FloatArray:
        plan = plan_cells(costmap, costmap.cell_of(start_m), costmap.cell_of(goal_m), self.config)
        waypoints = plan.waypoints_m(costmap)
        waypoints[0], waypoints[-1] = np.asarray(start_m, float), np.asarray(goal_m, float)
        return waypoints
