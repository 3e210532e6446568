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
    di, dj = abs(a[0] - b[0]), abs(a[1] - b[1])
    return cell_m * (max(di, dj) + (SQRT2 - 1.0) * min(di, dj))


def penalties(costmap: Costmap, weight: float) -> tuple[list[float], int]:
    """The factor 1 + w cost(v) of every cell, row-major on the grid padded by one cell on
    each side; ``math.inf`` marks lethal cells and the padding (off the map), which are never
    entered. Returns it with the padded row length."""
    lethal = np.pad(costmap.cost >= LETHAL, 1, constant_values=True)
    factor = np.pad(1.0 + weight * costmap.cost, 1, constant_values=math.inf)
    return np.where(lethal, math.inf, factor).ravel().tolist(), lethal.shape[1]


def plan_cells(costmap: Costmap, start: tuple[int, int], goal: tuple[int, int],
               config: AStarConfig) -> GridPlan:
    """Cheapest 8-connected path of cells from start to goal; typed errors when there is none.

    The search runs on flat indices k = (i + 1) w + (j + 1) of the padded grid of
    :func:`penalties` (plain Python floats and ints: it expands every cell it reaches, so
    per-cell numpy calls would dominate). The indices order as the (row, column) cells do, so
    the heap breaks ties as it would on cells."""
    for cell, error in ((start, "start"), (goal, "goal")):
        if not costmap.contains(cell):
            raise OutsideMap(f"{error} cell {cell} is outside the {costmap.shape} costmap")
    if costmap.lethal(start):
        raise StartOccupied(f"start cell {start} is inside an obstacle or its inflation")
    if costmap.lethal(goal):
        raise GoalOccupied(f"goal cell {goal} is inside an obstacle or its inflation")
    cell_m = costmap.config.resolution_m
    factor, width = penalties(costmap, config.cost_weight)
    moves = [(di * width + dj, di, dj, di != 0 and dj != 0, di * width,
              cell_m * (SQRT2 if di != 0 and dj != 0 else 1.0)) for di, dj in NEIGHBOURS]
    gi, gj = goal[0] + 1, goal[1] + 1
    target = gi * width + gj
    diagonal_factor = SQRT2 - 1.0
    inf = math.inf
    source = (start[0] + 1) * width + start[1] + 1
    g = [inf] * len(factor)
    g[source] = 0.0
    parent = [-1] * len(factor)
    closed = bytearray(len(factor))
    expansions = 0
    frontier = [(octile(start, goal, cell_m), 0.0, source)]
    push, pop = heapq.heappush, heapq.heappop
    while frontier:
        _, g_u, u = pop(frontier)
        if closed[u]:
            continue
        if u == target:
            return GridPlan(_walk_back(parent, target, width), g_u, expansions)
        closed[u] = 1
        expansions += 1
        ui, uj = divmod(u, width)
        for offset, di, dj, diagonal, row_step, length in moves:
            v = u + offset
            f_v = factor[v]
            if f_v == inf:
                continue
            if diagonal and (factor[u + row_step] == inf or factor[u + dj] == inf):
                continue             # a diagonal step may not cut a lethal corner
            g_v = g_u + length * f_v
            if g_v < g[v]:
                g[v], parent[v] = g_v, u
                hi, hj = abs(ui + di - gi), abs(uj + dj - gj)
                h = cell_m * (max(hi, hj) + diagonal_factor * min(hi, hj))
                push(frontier, (g_v + h, g_v, v))
    raise NoValidPathCouldBeFound(f"no free path from cell {start} to cell {goal}")


def _walk_back(parent: list[int], goal: int, width: int) -> tuple[tuple[int, int], ...]:
    """The cells from the start (parent -1) to the goal, flat padded indices back to cells."""
    path = [goal]
    while parent[path[-1]] >= 0:
        path.append(parent[path[-1]])
    return tuple((k // width - 1, k % width - 1) for k in reversed(path))


class AStarPlanner:
    """Global planner by name ``astar``: points in W in, waypoints in W out."""

    def __init__(self, config: AStarConfig) -> None:
        self.config = config

    def plan(self, costmap: Costmap, start_m: ArrayLike, goal_m: ArrayLike) -> FloatArray:
        plan = plan_cells(costmap, costmap.cell_of(start_m), costmap.cell_of(goal_m), self.config)
        waypoints = plan.waypoints_m(costmap)
        waypoints[0], waypoints[-1] = np.asarray(start_m, float), np.asarray(goal_m, float)
        return waypoints
