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
    cost_weight: float = param(5.0, ge=0.0, le=1000.0,
                               doc="w: how much a cell's cost lengthens a step (at most 1000x)")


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


def plan_cells(costmap: Costmap, start: tuple[int, int], goal: tuple[int, int],
               config: AStarConfig) -> GridPlan:
    """Cheapest 8-connected path of cells from start to goal; typed errors when there is none.

    The search (:func:`_search`, compiled) runs on the flat indices k = i w + j of the cells
    (w columns). The indices order as the (row, column) cells do, so the heap breaks ties as
    it would on cells."""
    for cell, error in ((start, "start"), (goal, "goal")):
        if not costmap.contains(cell):
            raise OutsideMap(f"{error} cell {cell} is outside the {costmap.shape} costmap")
    if costmap.lethal(start):
        raise StartOccupied(f"start cell {start} is inside an obstacle or its inflation")
    if costmap.lethal(goal):
        raise GoalOccupied(f"goal cell {goal} is inside an obstacle or its inflation")
    cost = np.ascontiguousarray(costmap.cost, dtype=float)
    width = cost.shape[1]
    path, cost_m, expansions = _search(cost, config.cost_weight, start[0] * width + start[1],
                                       goal[0] * width + goal[1], costmap.config.resolution_m)
    if not len(path):
        raise NoValidPathCouldBeFound(f"no free path from cell {start} to cell {goal}")
    return GridPlan(tuple((k // width, k % width) for k in path.tolist()), cost_m, expansions)


@njit(cache=True)
def _search(cost: FloatArray, weight: float, source: int, target: int,
            cell_m: float) -> tuple[np.ndarray, float, int]:
    """A* from flat index ``source`` to ``target`` of the cost grid: (the flat indices from
    source to target, the path's cost, the expansions); no indices if there is no path.
    Frontier entries (f, g, k) are distinct (a cell is pushed again only with a smaller g),
    so they pop in one order, whatever the heap's layout. Only the cells reached are written
    (g and the parents, k + 1, start as zeros: untouched memory is never paged in)."""
    rows, cols = cost.shape
    flat = cost.ravel()
    g = np.zeros(flat.size)
    parent = np.zeros(flat.size, dtype=np.int64)     # the parent's k + 1; 0: not reached
    closed = np.zeros(flat.size, dtype=np.bool_)
    gi, gj = target // cols, target % cols
    expansions = 0
    frontier = [(_octile(source // cols - gi, source % cols - gj, cell_m), 0.0, source)]
    while frontier:
        _, g_u, u = heapq.heappop(frontier)
        if closed[u]:
            continue
        if u == target:
            return _walk_back(parent, target), g_u, expansions
        closed[u] = True
        expansions += 1
        ui, uj = u // cols, u % cols
        for di, dj in NEIGHBOURS:
            if not (0 <= ui + di < rows and 0 <= uj + dj < cols):
                continue
            v = u + di * cols + dj
            f_v = _penalty(flat[v], weight)
            if f_v == math.inf:
                continue
            diagonal = di != 0 and dj != 0
            if diagonal and (_penalty(flat[u + di * cols], weight) == math.inf
                             or _penalty(flat[u + dj], weight) == math.inf):
                continue             # a diagonal step may not cut a lethal corner
            g_v = g_u + cell_m * (SQRT2 if diagonal else 1.0) * f_v
            if g_v < (g[v] if parent[v] or v == source else math.inf):
                g[v], parent[v] = g_v, u + 1
                heapq.heappush(frontier, (g_v + _octile(ui + di - gi, uj + dj - gj, cell_m),
                                          g_v, v))
    return np.empty(0, dtype=np.int64), math.inf, expansions


@njit(cache=True)
def _penalty(cost: float, weight: float) -> float:
    """The factor 1 + w cost(v) of entering a cell; inf if it is lethal (never entered)."""
    return math.inf if cost >= LETHAL else 1.0 + weight * cost


@njit(cache=True)
def _octile(di: int, dj: int, cell_m: float) -> float:
    """:func:`octile` of a cell offset (di, dj)."""
    di, dj = abs(di), abs(dj)
    return cell_m * (max(di, dj) + (SQRT2 - 1.0) * min(di, dj))


@njit(cache=True)
def _walk_back(parent: np.ndarray, goal: int) -> np.ndarray:
    """The flat indices from the start (no parent) to the goal."""
    path = [goal]
    while parent[path[-1]]:
        path.append(parent[path[-1]] - 1)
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
