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
from numba import njit
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import GoalOccupied, NoValidPathCouldBeFound, OutsideMap, StartOccupied
from navstack.geometry import FloatArray
from navstack.planning.costmap import LETHAL, Costmap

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
        """The cells' centres (N, 2) in W (:meth:`Costmap.centre_of` of every cell)."""
        columns_rows = np.array(self.cells).reshape(-1, 2)[:, ::-1]
        return costmap.origin_m + (columns_rows + 0.5) * costmap.config.resolution_m


def octile(a: tuple[int, int], b: tuple[int, int], cell_m: float) -> float:
    return _octile(a[0] - b[0], a[1] - b[1], cell_m)


@njit(cache=True)
def penalties(cost: FloatArray, weight: float) -> FloatArray:
    """The factor 1 + w cost(v) of every cell, on the grid padded by one cell on each side;
    inf marks lethal cells and the padding (off the map), which are never entered."""
    rows, cols = cost.shape
    factor = np.full((rows + 2, cols + 2), math.inf)
    for i in range(rows):
        for j in range(cols):
            if not cost[i, j] >= LETHAL:
                factor[i + 1, j + 1] = 1.0 + weight * cost[i, j]
    return factor


def plan_cells(costmap: Costmap, start: tuple[int, int], goal: tuple[int, int],
               config: AStarConfig) -> GridPlan:
    """Cheapest 8-connected path of cells from start to goal; typed errors when there is none.

    The search (:func:`_search`, compiled) runs on flat indices k = (i + 1) w + (j + 1) of the
    padded grid of :func:`penalties`. The indices order as the (row, column) cells do, so the
    heap breaks ties as it would on cells."""
    for cell, error in ((start, "start"), (goal, "goal")):
        if not costmap.contains(cell):
            raise OutsideMap(f"{error} cell {cell} is outside the {costmap.shape} costmap")
    if costmap.lethal(start):
        raise StartOccupied(f"start cell {start} is inside an obstacle or its inflation")
    if costmap.lethal(goal):
        raise GoalOccupied(f"goal cell {goal} is inside an obstacle or its inflation")
    factor = penalties(np.ascontiguousarray(costmap.cost, dtype=float), config.cost_weight)
    width = factor.shape[1]
    source = (start[0] + 1) * width + start[1] + 1
    target = (goal[0] + 1) * width + goal[1] + 1
    path, cost_m, expansions = _search(factor, source, target, costmap.config.resolution_m)
    if not len(path):
        raise NoValidPathCouldBeFound(f"no free path from cell {start} to cell {goal}")
    cells = tuple((k // width - 1, k % width - 1) for k in path.tolist())
    return GridPlan(cells, cost_m, expansions)


@njit(cache=True)
def _search(factor: FloatArray, source: int, target: int,
            cell_m: float) -> tuple[np.ndarray, float, int]:
    """A* from flat index ``source`` to ``target`` of the padded grid ``factor``: (the flat
    indices from source to target, the path's cost, the expansions); no indices if there
    is no path. Frontier entries (f, g, k) are distinct (a cell is pushed again only with a
    smaller g), so they pop in one order, whatever the heap's layout."""
    width = factor.shape[1]
    flat = factor.ravel()
    g = np.full(flat.size, math.inf)
    g[source] = 0.0
    parent = np.full(flat.size, -1, dtype=np.int64)
    closed = np.zeros(flat.size, dtype=np.bool_)
    gi, gj = target // width, target % width
    expansions = 0
    frontier = [(_octile(source // width - gi, source % width - gj, cell_m), 0.0, source)]
    while frontier:
        _, g_u, u = heapq.heappop(frontier)
        if closed[u]:
            continue
        if u == target:
            return _walk_back(parent, target), g_u, expansions
        closed[u] = True
        expansions += 1
        ui, uj = u // width, u % width
        for di, dj in NEIGHBOURS:
            v = u + di * width + dj
            f_v = flat[v]
            if f_v == math.inf:
                continue
            diagonal = di != 0 and dj != 0
            if diagonal and (flat[u + di * width] == math.inf or flat[u + dj] == math.inf):
                continue             # a diagonal step may not cut a lethal corner
            g_v = g_u + cell_m * (SQRT2 if diagonal else 1.0) * f_v
            if g_v < g[v]:
                g[v], parent[v] = g_v, u
                heapq.heappush(frontier, (g_v + _octile(ui + di - gi, uj + dj - gj, cell_m),
                                          g_v, v))
    return np.empty(0, dtype=np.int64), math.inf, expansions


@njit(cache=True)
def _octile(di: int, dj: int, cell_m: float) -> float:
    """:func:`octile` of a cell offset (di, dj)."""
    di, dj = abs(di), abs(dj)
    return cell_m * (max(di, dj) + (SQRT2 - 1.0) * min(di, dj))


@njit(cache=True)
def _walk_back(parent: np.ndarray, goal: int) -> np.ndarray:
    """The flat indices from the start (parent -1) to the goal."""
    path = [goal]
    while parent[path[-1]] >= 0:
        path.append(parent[path[-1]])
    return np.array(path[::-1])


class AStarPlanner:
    """Global planner by name ``astar``: points in W in, waypoints in W out."""

    def __init__(self, config: AStarConfig) -> None:
        self.config = config

    def plan(self, costmap: Costmap, start_m: ArrayLike, goal_m: ArrayLike) -> FloatArray:
        plan = plan_cells(costmap, costmap.cell_of(start_m), costmap.cell_of(goal_m), self.config)
        waypoints = plan.waypoints_m(costmap)
        waypoints[0], waypoints[-1] = np.asarray(start_m, float), np.asarray(goal_m, float)
        return waypoints
