"""The compiled flat-index A* of navstack.planning.astar against the cell-tuple A* it replaced.

The reference below is the former implementation (generator of successors, costs read from the
numpy grid cell by cell). Both must return the same cells, the same cost to the last bit and
the same number of expansions: the speed-up changed no float and no tie-break.
"""

import heapq
import math

import numpy as np
import pytest

from navstack.errors import NoValidPathCouldBeFound
from navstack.planning.astar import NEIGHBOURS, SQRT2, AStarConfig, GridPlan, octile, plan_cells
from navstack.planning.costmap import LETHAL, Costmap, CostmapConfig


def _reference_plan(costmap, start, goal, weight):
    cell_m = costmap.config.resolution_m

    def successors(u):
        for di, dj in NEIGHBOURS:
            v = (u[0] + di, u[1] + dj)
            if not costmap.contains(v) or costmap.lethal(v):
                continue
            diagonal = di != 0 and dj != 0
            if diagonal and (costmap.lethal((u[0] + di, u[1]))
                             or costmap.lethal((u[0], u[1] + dj))):
                continue
            length = cell_m * (SQRT2 if diagonal else 1.0)
            yield v, length * (1.0 + weight * float(costmap.cost[v]))

    g = {start: 0.0}
    parent = {}
    frontier = [(octile(start, goal, cell_m), 0.0, start)]
    closed = set()
    while frontier:
        _, g_u, u = heapq.heappop(frontier)
        if u in closed:
            continue
        if u == goal:
            cells = [goal]
            while cells[-1] in parent:
                cells.append(parent[cells[-1]])
            return GridPlan(tuple(reversed(cells)), g_u, len(closed))
        closed.add(u)
        for v, cost in successors(u):
            g_v = g_u + cost
            if g_v < g.get(v, math.inf):
                g[v], parent[v] = g_v, u
                heapq.heappush(frontier, (g_v + octile(v, goal, cell_m), g_v, v))
    return None


@pytest.mark.parametrize("seed", range(40))
def test_same_plan_as_the_reference(seed):
    rng = np.random.default_rng(seed)
    rows, cols = rng.integers(3, 40, size=2)
    costmap = Costmap((0.0, 0.0), (int(rows), int(cols)), CostmapConfig(resolution_m=0.05))
    # coarse cost levels make equal f and g values, so ties (and their order) are exercised
    levels = rng.integers(0, 4, size=(rows, cols)) / 4.0 if seed % 2 else rng.random((rows, cols))
    costmap.cost = np.where(rng.random((rows, cols)) < 0.2, LETHAL, 0.9 * levels)
    free = np.argwhere(costmap.cost < LETHAL)
    if len(free) < 2:
        return
    start, goal = (tuple(int(x) for x in free[k]) for k in rng.choice(len(free), 2, False))
    weight = float(rng.choice([0.0, 1.0, 5.0]))
    expected = _reference_plan(costmap, start, goal, weight)
    if expected is None:
        with pytest.raises(NoValidPathCouldBeFound):
            plan_cells(costmap, start, goal, AStarConfig(cost_weight=weight))
        return
    plan = plan_cells(costmap, start, goal, AStarConfig(cost_weight=weight))
    assert plan == expected


def test_waypoints_are_the_cell_centres():
    costmap = Costmap((-1.3, 0.7), (5, 6), CostmapConfig(resolution_m=0.05))
    plan = GridPlan(((0, 0), (1, 1), (2, 1), (4, 5)), 0.0, 0)
    expected = np.array([costmap.centre_of(c) for c in plan.cells])
    assert np.array_equal(plan.waypoints_m(costmap), expected)
