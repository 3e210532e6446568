"""Costmap inflation and A* against a brute-force Dijkstra written here, independently."""

import itertools
import math

import numpy as np
import pytest

from navstack.errors import GoalOccupied, NoValidPathCouldBeFound, OutsideMap, StartOccupied
from navstack.planning.astar import AStarConfig, AStarPlanner, plan_cells
from navstack.planning.costmap import LETHAL, Costmap, CostmapConfig


def _grid(rng, rows=12, cols=12, obstacle_fraction=0.25):
    costmap = Costmap((0.0, 0.0), (rows, cols), CostmapConfig(resolution_m=0.1))
    costmap.cost = np.where(rng.random((rows, cols)) < obstacle_fraction, LETHAL,
                            rng.random((rows, cols)) * 0.9)
    return costmap


def _dijkstra_cost(costmap, start, goal, weight):
    """Plain Dijkstra over every cell, with the move rules restated from the docstring."""
    rows, cols = costmap.shape
    s = costmap.config.resolution_m
    best = np.full((rows, cols), math.inf)
    best[start] = 0.0
    done = np.zeros((rows, cols), dtype=bool)
    blocked = costmap.cost >= LETHAL
    for _ in range(rows * cols):
        masked = np.where(done, math.inf, best)
        u = np.unravel_index(np.argmin(masked), masked.shape)
        if not np.isfinite(masked[u]):
            break
        done[u] = True
        for di in (-1, 0, 1):
            for dj in (-1, 0, 1):
                v = (u[0] + di, u[1] + dj)
                if (di, dj) == (0, 0) or not (0 <= v[0] < rows and 0 <= v[1] < cols):
                    continue
                if blocked[v] or (di and dj and (blocked[u[0] + di, u[1]]
                                                 or blocked[u[0], u[1] + dj])):
                    continue
                step = s * math.hypot(di, dj) * (1 + weight * costmap.cost[v])
                best[v] = min(best[v], best[u] + step)
    return best[goal]


@pytest.mark.parametrize("seed", range(25))
def test_astar_cost_equals_brute_force_dijkstra(seed):
    rng = np.random.default_rng(seed)
    costmap = _grid(rng)
    free = np.argwhere(costmap.cost < LETHAL)
    start, goal = (tuple(int(x) for x in free[k]) for k in rng.choice(len(free), 2, False))
    expected = _dijkstra_cost(costmap, start, goal, 5.0)
    if math.isinf(expected):
        with pytest.raises(NoValidPathCouldBeFound):
            plan_cells(costmap, start, goal, AStarConfig(cost_weight=5.0))
        return
    plan = plan_cells(costmap, start, goal, AStarConfig(cost_weight=5.0))
    assert plan.cost_m == pytest.approx(expected, rel=1e-12)
    assert plan.cells[0] == start and plan.cells[-1] == goal
    steps = np.diff(np.array(plan.cells), axis=0)
    assert np.abs(steps).max() <= 1 and (np.abs(steps).sum(axis=1) > 0).all()


def test_no_corner_cutting_between_diagonal_obstacles():
    costmap = Costmap((0.0, 0.0), (3, 3), CostmapConfig(resolution_m=1.0))
    costmap.cost[0, 1] = costmap.cost[1, 0] = LETHAL
    with pytest.raises(NoValidPathCouldBeFound):
        plan_cells(costmap, (0, 0), (1, 1), AStarConfig())


def test_typed_errors_for_occupied_and_outside_cells():
    costmap = Costmap((0.0, 0.0), (5, 5), CostmapConfig(resolution_m=1.0))
    costmap.cost[2, 2] = LETHAL
    with pytest.raises(StartOccupied):
        plan_cells(costmap, (2, 2), (0, 0), AStarConfig())
    with pytest.raises(GoalOccupied):
        plan_cells(costmap, (0, 0), (2, 2), AStarConfig())
    with pytest.raises(OutsideMap):
        plan_cells(costmap, (0, 0), (9, 0), AStarConfig())


def test_inflation_follows_the_exponential_law():
    config = CostmapConfig(resolution_m=0.01, inscribed_radius_m=0.3, inflation_radius_m=1.0,
                           cost_scaling_1_m=3.0, max_free_cost=0.8)
    costmap = Costmap.covering((0.0, 0.0), (2.0, 1.5), config)
    costmap.mark_segments(np.array([[[0.0, 0.0], [2.0, 0.0]]]))   # the wall fills row 0
    costmap.inflate()
    column = costmap.cost[:, 100]           # distance of row k from the wall: k cells
    assert column[30] == LETHAL and column[31] < LETHAL
    assert column[40] == pytest.approx(0.8 * math.exp(-3.0 * 0.10), rel=1e-9)
    assert column[90] == pytest.approx(0.8 * math.exp(-3.0 * 0.60), rel=1e-9)
    assert column[101] == 0.0
    assert np.all(np.diff(column[31:101]) < 0)


def test_planned_path_keeps_the_inscribed_radius_from_walls():
    config = CostmapConfig(resolution_m=0.05)
    costmap = Costmap.covering((-3.0, -3.0), (3.0, 3.0), config)
    wall = np.array([[[-3.0, 0.0], [1.5, 0.0]]])          # a wall with a gap at x > 1.5
    costmap.mark_segments(wall)
    costmap.inflate()
    path = AStarPlanner(AStarConfig()).plan(costmap, (-2.0, -2.0), (-2.0, 2.0))
    a, b = wall[0]
    t = np.clip((path - a) @ (b - a) / ((b - a) @ (b - a)), 0.0, 1.0)
    clearance = np.linalg.norm(path - (a + t[:, None] * (b - a)), axis=1)
    assert clearance.min() >= config.inscribed_radius_m - config.resolution_m
    assert path[:, 0].max() > 1.5 + config.inscribed_radius_m - config.resolution_m


def _wall_with_gap():
    costmap = Costmap.covering((-3.0, -3.0), (3.0, 3.0), CostmapConfig(resolution_m=0.05))
    costmap.mark_segments(np.array([[[-3.0, 0.0], [1.5, 0.0]]]))
    costmap.inflate()
    return costmap


def _free_along(costmap, path, step_m=0.01):
    for a, b in itertools.pairwise(path):
        for s in np.linspace(0.0, 1.0, max(2, int(np.linalg.norm(b - a) / step_m))):
            if costmap.lethal(costmap.cell_of(a + s * (b - a))):
                return False
    return True


@pytest.mark.parametrize("name", ["astar", "ompl"])
def test_global_planners_by_name_find_a_free_path_through_the_gap(name):
    from navstack.planning.global_planner import GlobalPlannerConfig, make_global_planner

    costmap = _wall_with_gap()
    planner = make_global_planner(GlobalPlannerConfig(global_planner=name))
    path = planner.plan(costmap, (-2.0, -2.0), (-2.0, 2.0))
    assert np.allclose(path[0], (-2.0, -2.0)) and np.allclose(path[-1], (-2.0, 2.0))
    assert _free_along(costmap, path)
    assert path[:, 0].max() > 1.5                          # it went round the wall's end
    length = np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1))
    assert length < 2 * (3.5 + 2.0 + 0.5)                   # no wild detours


def test_ompl_reports_a_blocked_goal_with_a_typed_error():
    from navstack.planning.ompl_planner import OmplConfig, OmplPlanner

    costmap = _wall_with_gap()
    with pytest.raises(GoalOccupied):
        OmplPlanner(OmplConfig()).plan(costmap, (-2.0, -2.0), (-2.0, 0.05))


def test_interception_of_a_goal_moving_at_belt_speed():
    from navstack.geometry import Pose2D
    from navstack.planning.moving_goal import GoalUnreachable, interception_pose_w

    robot, goal = np.array([0.0, -3.0]), Pose2D(-1.0, -1.65, 1.57)
    belt = np.array([0.0789, 0.0])
    aim, t = interception_pose_w(robot, goal, belt, 0.3)
    # driving straight at the aim point at full speed meets the goal there at t
    direction = (aim.position - robot) / np.linalg.norm(aim.position - robot)
    assert np.linalg.norm(robot + direction * 0.3 * t - aim.position) < 1e-9
    assert aim.x == pytest.approx(-1.0 + 0.0789 * t) and aim.y == pytest.approx(-1.65)
    # brute force: the first time on a fine grid at which the goal is within reach
    times = np.arange(0.0, 30.0, 1e-4)
    reach = np.linalg.norm(goal.position + belt * times[:, None] - robot, axis=1) <= 0.3 * times
    assert t == pytest.approx(times[np.argmax(reach)], abs=2e-4)
    with pytest.raises(GoalUnreachable):
        interception_pose_w(robot, Pose2D(0.0, 1.0, 0.0), np.array([0.0, 0.5]), 0.3)
