"""SIPP against space-time A* on the same primitives, clock, edge checks and goal test.

The occupancy here is a tiny stand-in for humans.occupancy.TimedOccupancy (navstack's tests may
not import humans): occupied cells per time step, free runs as safe intervals. Every returned
path, SIPP's and the oracle's, is checked by sampling the motion every 0.5 ms (at an offset
phase, so no sample falls on a step edge): the cell holding the centre must be on the map, not
lethal and free at that instant.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np
import pytest

from navstack.errors import GoalOccupied, OutsideMap, PlanningError, StartOccupied
from navstack.planning.costmap import Costmap, CostmapConfig
from navstack.planning.grid import GridFrame
from navstack.planning.moving_goal import GoalUnreachable
from navstack.planning.primitives import (
    MotionConfig,
    free_base_primitives,
    rail_primitives,
    segment_sweep,
)
from navstack.planning.sipp import SippConfig, SippPlanner, interval_table
from navstack.planning.timed import (
    NoTimedPath,
    PlannerTimedOut,
    SafeIntervals,
    SteppedOccupancy,
    TimedGoal,
    TimedPath,
    TimedPlanner,
)
from tests.navstack.spacetime_astar import spacetime_astar

CELL_M = 0.1
ORIGIN_M = (-0.6, 0.3)
SHAPE = (12, 12)
STEP_S = 0.1                   # the occupancy's steps
DT_S = 0.05                    # the planners' clock
SPEED_M_S = 1.0                # moves of 2 (straight), 3 (diagonal) and 5 (knight) steps
CONFIG = SippConfig(dt_s=DT_S, motion=MotionConfig(max_speed_m_s=SPEED_M_S))
PLANNER = SippPlanner(CONFIG)
PRIMITIVES = PLANNER.primitives(CELL_M)


# ---------------------------------------------------------------------- occupancy stand-in

@dataclass(frozen=True, eq=False)
class StepOccupancy:
    """Step k covers [edges_s[k], edges_s[k+1]); ``occupied`` (T, rows, cols); free outside."""

    grid: GridFrame
    edges_s: np.ndarray
    occupied: np.ndarray

    def free_intervals(self, cell):
        column = self.occupied[:, cell[0], cell[1]]
        out, start = [], None if column[:1].any() else float(self.edges_s[0])
        for k in range(1, len(column)):
            if column[k] and not column[k - 1] and start is not None:
                out.append((start, float(self.edges_s[k])))
                start = None
            elif not column[k] and column[k - 1]:
                start = float(self.edges_s[k])
        if start is None:                      # busy to the last step
            start = float(self.edges_s[-1])
        return [*out, (start, math.inf)]

    def is_free(self, cells, t_s):
        ij = np.asarray(cells)
        k = np.searchsorted(self.edges_s, np.asarray(t_s, float), side="right") - 1
        k, i, j = np.broadcast_arrays(k, ij[..., 0], ij[..., 1])
        inside = (k >= 0) & (k < len(self.occupied))
        busy = np.zeros(k.shape, bool)
        busy[inside] = self.occupied[k[inside], i[inside], j[inside]]
        return ~busy


@dataclass(frozen=True, eq=False)
class IntervalsOnly:
    """Only the SafeIntervals protocol, so the planner reads the intervals cell by cell."""

    inner: StepOccupancy
    grid: GridFrame = field(init=False)

    def __post_init__(self):
        object.__setattr__(self, "grid", self.inner.grid)

    def free_intervals(self, cell):
        return self.inner.free_intervals(cell)

    def is_free(self, cells, t_s):
        return self.inner.is_free(cells, t_s)


def _grid(shape=SHAPE) -> GridFrame:
    return GridFrame(ORIGIN_M, CELL_M, shape)


def _costmap(blocked: np.ndarray) -> Costmap:
    costmap = Costmap(ORIGIN_M, blocked.shape, CostmapConfig(
        resolution_m=CELL_M, inscribed_radius_m=0.0, inflation_radius_m=0.0))
    costmap.occupied[:] = blocked
    costmap.inflate()
    return costmap


def _occupancy(occupied: np.ndarray, t0_s: float = 0.0, step_s: float = STEP_S):
    edges = t0_s + step_s * np.arange(len(occupied) + 1)
    return StepOccupancy(_grid(occupied.shape[1:]), edges, occupied)


def _centre(cell) -> np.ndarray:
    return _grid().centre_of(cell)


# ---------------------------------------------------------------------- the independent check

def assert_safe(path: TimedPath, costmap: Costmap, occupancy, goal: TimedGoal,
                start_t_s: float, start_cell) -> None:
    grid = costmap.grid
    lethal = costmap.cost >= 1.0
    assert path.start_s == start_t_s
    assert tuple(path.cells[0]) == start_cell
    assert np.allclose(path.positions_m[0], grid.centre_of(start_cell))
    step = np.diff(path.positions_m, axis=0)
    speeds = np.hypot(step[:, 0], step[:, 1]) / np.diff(path.times_s)
    assert speeds.max(initial=0.0) <= SPEED_M_S * (1 + 1e-9)
    end = max(path.end_s, occupancy.edges_s[-1] + 0.5)            # and staying after the end
    t = path.start_s + (np.arange(int((end - path.start_s) / 5e-4)) + 0.37) * 5e-4
    if not math.isinf(goal.dwell_s):
        t = t[t <= path.end_s]
    xy = path.position_at(t)
    cells = np.floor((xy - np.asarray(grid.origin_m)) / grid.resolution_m).astype(int)[:, ::-1]
    assert ((cells >= 0) & (cells < np.array(grid.shape))).all()
    assert not lethal[cells[:, 0], cells[:, 1]].any()
    busy = ~occupancy.is_free(cells, t)
    assert not busy.any(), f"meets occupancy at t = {t[busy][:3]} s in {cells[busy][:3]}"
    # the goal: reached at arrival_s, then followed for the whole dwell
    arrival = path.arrival_s
    k = int(np.searchsorted(path.times_s, arrival))
    assert path.times_s[k] == arrival
    assert goal.cell_at(grid, arrival) == tuple(path.cells[k])
    if not math.isinf(goal.dwell_s):
        assert path.end_s == pytest.approx(arrival + goal.dwell_s)
    if not goal.is_fixed:
        during = np.linspace(arrival, path.end_s, 50)
        offset = path.position_at(during) - np.array([goal.position_at(s) for s in during])
        assert np.allclose(offset, offset[0], atol=1e-9)


def _has_wait(path: TimedPath) -> bool:
    before = path.times_s <= path.arrival_s
    positions = path.positions_m[before]
    return bool((np.abs(np.diff(positions, axis=0)).sum(axis=1) == 0.0).any())


# ---------------------------------------------------------------------- primitives

def test_sixteen_moves_at_most_v_max_with_durations_in_whole_steps():
    moves = {(p.di, p.dj): p for p in PRIMITIVES}
    assert len(moves) == 16 and (0, 0) not in moves and (2, 1) in moves and (2, 2) not in moves
    for p in PRIMITIVES:
        assert p.duration_s == pytest.approx(p.steps * DT_S)
        assert CELL_M * p.length_cells / p.duration_s <= SPEED_M_S + 1e-12
        assert CELL_M * p.length_cells / (p.duration_s - DT_S) > SPEED_M_S   # not a step more
    assert [moves[d].steps for d in ((0, 1), (1, 1), (1, 2))] == [2, 3, 5]
    assert len(free_base_primitives(CELL_M, 1.0, 0.01, reach_cells=1)) == 8
    assert len(free_base_primitives(CELL_M, 1.0, 0.01, reach_cells=3)) == 32


def test_swept_cells_are_the_supercover_with_the_times_the_centre_spends_in_them():
    for p in free_base_primitives(CELL_M, 1.0, 0.01, reach_cells=3):
        swept = {(c.di, c.dj): (c.enter_s, c.exit_s) for c in p.swept}
        assert p.swept[0].di == p.swept[0].dj == 0 and p.swept[0].enter_s == 0.0
        assert (p.swept[-1].di, p.swept[-1].dj) == (p.di, p.dj)
        assert p.swept[-1].exit_s == pytest.approx(p.duration_s)
        # every cell the centre is in at a sample is swept, in a window holding the sample
        tau = (np.arange(20_000) + 0.5) / 20_000
        u, v = 0.5 + tau * p.dj, 0.5 + tau * p.di
        for i, j, s in zip(np.floor(v).astype(int), np.floor(u).astype(int), tau, strict=True):
            enter, leave = swept[i, j]
            assert enter <= s * p.duration_s <= leave + 1e-12
        # and nothing else, but the corners' side cells for an instant
        sampled = set(zip(np.floor(v).astype(int).tolist(), np.floor(u).astype(int).tolist(),
                          strict=True))
        for cell in set(swept) - sampled:
            assert swept[cell][0] == swept[cell][1]


def test_a_diagonal_touches_both_cells_beside_its_corner():
    rows, cols, enter, leave = segment_sweep(0.5, 0.5, 1.5, 1.5)
    cells = set(zip(rows.tolist(), cols.tolist(), strict=True))
    assert cells == {(0, 0), (0, 1), (1, 0), (1, 1)}
    side = (rows + cols == 1)
    assert np.allclose(enter[side], 0.5) and np.allclose(leave[side], 0.5)


def test_a_segment_along_a_grid_line_sweeps_both_sides():
    rows, cols, *_ = segment_sweep(0.5, 2.0, 2.5, 2.0)
    assert set(zip(rows.tolist(), cols.tolist(), strict=True)) == \
        {(r, c) for r in (1, 2) for c in (0, 1, 2)}


@pytest.mark.parametrize(("axis", "offsets"), [
    ((1.0, 0.0), {(0, 1), (0, -1)}),
    ((0.0, -1.0), {(1, 0), (-1, 0)}),
    ((math.sqrt(0.5), math.sqrt(0.5)), {(1, 1), (-1, -1)}),
    ((2 / math.sqrt(5), 1 / math.sqrt(5)), {(1, 2), (-1, -2)}),
])
def test_rail_primitives_are_the_moves_along_the_axis(axis, offsets):
    moves = rail_primitives(axis, CELL_M, 1.0, DT_S)
    assert {(p.di, p.dj) for p in moves} == offsets
    for p in moves:                           # every swept cell on the line of the axis
        for c in p.swept:
            if (c.di, c.dj) not in ((0, 0), (p.di, p.dj)) and c.enter_s < c.exit_s:
                assert abs(c.dj * axis[1] - c.di * axis[0]) < 1.0


def test_a_rail_at_an_angle_no_line_of_cells_follows_is_refused():
    with pytest.raises(ValueError, match="axis"):
        rail_primitives((math.cos(0.3), math.sin(0.3)), CELL_M, 1.0, DT_S)


def test_rail_plans_never_leave_the_axis():
    blocked = np.zeros(SHAPE, bool)
    occupied = np.zeros((30, *SHAPE), bool)
    occupied[5:12, 6, 7] = True                # someone crosses the rail ahead
    occupied[12:20, 5:8, 7] = True
    rail = SippPlanner(replace(CONFIG, motion=MotionConfig(max_speed_m_s=SPEED_M_S,
                                                           base="rail")))
    path = rail.plan(_costmap(blocked), _occupancy(occupied), _centre((6, 1)), 0.0,
                     TimedGoal.fixed(_centre((6, 10))))
    assert (path.cells[:, 0] == 6).all()
    assert np.allclose(path.positions_m[:, 1], _centre((6, 0))[1])
    assert _has_wait(path)                     # it cannot go round: it waits
    free = SippPlanner(CONFIG).plan(_costmap(blocked), _occupancy(occupied), _centre((6, 1)),
                                    0.0, TimedGoal.fixed(_centre((6, 10))))
    assert free.arrival_s < path.arrival_s


# ---------------------------------------------------------------------- safe intervals

def test_safe_intervals_of_hand_made_occupancy():
    occupied = np.zeros((6, 2, 3), bool)
    occupied[1:3, 0, 0] = True                 # busy [0.1, 0.3)
    occupied[0, 0, 1] = True                   # busy from the start
    occupied[[0, 2, 5], 1, 1] = True           # three runs, one to the last step
    occupied[:, 1, 2] = True                   # busy to the end
    occupancy = StepOccupancy(GridFrame(ORIGIN_M, CELL_M, (2, 3)),
                              0.5 + 0.1 * np.arange(7), occupied)
    expected = {(0, 0): [(0.5, 0.6), (0.8, math.inf)], (0, 1): [(0.6, math.inf)],
                (0, 2): [(0.5, math.inf)], (1, 0): [(0.5, math.inf)],
                (1, 1): [(0.6, 0.7), (0.8, 1.0), (1.1, math.inf)], (1, 2): [(1.1, math.inf)]}
    table = interval_table(occupancy)
    generic = interval_table(IntervalsOnly(occupancy))
    for (i, j), spans in expected.items():
        assert np.allclose(occupancy.free_intervals((i, j)), spans)
        k = i * 3 + j
        for t in (table, generic):
            got = np.stack([t.start_s[t.first[k]:t.first[k + 1]],
                            t.end_s[t.first[k]:t.first[k + 1]]], axis=-1)
            assert np.allclose(got, spans)
            assert (t.cell[t.first[k]:t.first[k + 1]] == k).all()


def test_the_step_arrays_and_the_cell_by_cell_intervals_agree():
    rng = np.random.default_rng(3)
    for steps in (0, 1, 7, 40):
        occupancy = _occupancy(rng.random((steps, *SHAPE)) < 0.3, t0_s=1.23)
        fast, slow = interval_table(occupancy), interval_table(IntervalsOnly(occupancy))
        for a, b in zip(fast, slow, strict=True):
            assert np.array_equal(a, b)


def test_the_stand_ins_satisfy_the_protocols():
    occupancy = _occupancy(np.zeros((1, *SHAPE), bool))
    assert isinstance(occupancy, SteppedOccupancy) and isinstance(occupancy, SafeIntervals)
    only = IntervalsOnly(occupancy)
    assert isinstance(only, SafeIntervals) and not isinstance(only, SteppedOccupancy)
    planner: TimedPlanner = PLANNER
    assert callable(planner.plan)


# ---------------------------------------------------------------------- hand-made cases

def _corridor_costmap(shape) -> Costmap:
    return _costmap(np.zeros(shape, bool))


def test_a_swap_that_a_vertex_only_check_passes_is_refused():
    # 2 x 2 cells of 0.3 m; a slow robot: a straight move lasts 0.6 s. The person walks from B
    # to A along row 0 (in B over [0, 0.6), in A over [0.4, 1.0)); the robot at A wants B.
    grid = GridFrame(ORIGIN_M, 0.3, (2, 2))
    costmap = Costmap(ORIGIN_M, (2, 2), CostmapConfig(resolution_m=0.3, inscribed_radius_m=0.0,
                                                      inflation_radius_m=0.0))
    costmap.inflate()
    occupied = np.zeros((10, 2, 2), bool)
    occupied[0:6, 0, 1] = True                 # B
    occupied[4:10, 0, 0] = True                # A
    occupancy = StepOccupancy(grid, np.arange(11) / 10, occupied)
    slow = SippPlanner(SippConfig(dt_s=0.1, motion=MotionConfig(max_speed_m_s=0.5,
                                                                reach_cells=1)))
    a, b = (0, 0), (0, 1)
    # the swap: leave A at 0, reach B at 0.6. Both end points are free when the robot is there
    assert occupancy.is_free([a, b], [0.0, 0.6]).all()
    swap = TimedPath([0.0, 0.6], [a, b], [grid.centre_of(a), grid.centre_of(b)], 0.6)
    t = np.linspace(0.0, 0.6, 601)[1:-1]
    xy = swap.position_at(t)
    cells = np.floor((xy - np.asarray(ORIGIN_M)) / 0.3).astype(int)[:, ::-1]
    assert not occupancy.is_free(cells, t).all()          # ... but they meet on the way
    path = slow.plan(costmap, occupancy, grid.centre_of(a), 0.0,
                     TimedGoal.fixed(grid.centre_of(b)))
    assert [tuple(c) for c in path.cells[:2]] == [a, (1, 0)]  # it steps aside first
    assert path.arrival_s > 0.6
    dense = np.linspace(0.0, path.end_s + 1.0, 20_001) + 1.3e-5
    xy = path.position_at(dense)
    cells = np.floor((xy - np.asarray(ORIGIN_M)) / 0.3).astype(int)[:, ::-1]
    assert occupancy.is_free(cells, dense).all()
    # on a corridor the robot cannot step aside: no timed path, though a vertex check has one
    corridor = StepOccupancy(GridFrame(ORIGIN_M, 0.3, (1, 2)), occupancy.edges_s,
                             occupied[:, :1])
    line = Costmap(ORIGIN_M, (1, 2), costmap.config)
    line.inflate()
    with pytest.raises(NoTimedPath):
        slow.plan(line, corridor, grid.centre_of(a), 0.0, TimedGoal.fixed(grid.centre_of(b)))


def test_a_goal_free_now_but_occupied_during_the_dwell_is_not_accepted():
    costmap = _corridor_costmap(SHAPE)
    occupied = np.zeros((40, *SHAPE), bool)
    occupied[10:15, 5, 6] = True               # the goal is busy over [1.0, 1.5)
    occupancy = _occupancy(occupied)
    start, goal_cell = (5, 3), (5, 6)
    reach = SippPlanner(CONFIG).plan(costmap, occupancy, _centre(start), 0.0,
                                     TimedGoal.fixed(_centre(goal_cell), dwell_s=0.3))
    assert reach.arrival_s == pytest.approx(0.3)      # 3 cells: free until 1.0, dwell fits
    for dwell in (1.0, math.inf):
        path = PLANNER.plan(costmap, occupancy, _centre(start), 0.0,
                            TimedGoal.fixed(_centre(goal_cell), dwell_s=dwell))
        assert path.arrival_s >= 1.5
        assert_safe(path, costmap, occupancy, TimedGoal.fixed(_centre(goal_cell), dwell),
                    0.0, start)


def test_a_goal_on_a_belt_is_met_and_followed_through_the_dwell():
    costmap = _corridor_costmap(SHAPE)
    occupancy = _occupancy(np.zeros((1, *SHAPE), bool))
    start = (2, 2)
    belt = np.array([0.0, 0.2])                # m/s along +y
    g0 = _centre((1, 9)) + np.array([0.013, 0.0])
    goal = TimedGoal.from_samples([(0.0, g0), (5.0, g0 + 5.0 * belt)], dwell_s=1.0)
    path = PLANNER.plan(costmap, occupancy, _centre(start), 0.0, goal)
    assert_safe(path, costmap, occupancy, goal, 0.0, start)
    sampled = TimedGoal.from_callable(lambda t: g0 + t * belt, 0.0, 5.0, 0.5, dwell_s=1.0)
    same = PLANNER.plan(costmap, occupancy, _centre(start), 0.0, sampled)
    assert same.arrival_s == pytest.approx(path.arrival_s)
    with pytest.raises(GoalUnreachable):
        PLANNER.plan(costmap, occupancy, _centre(start), 0.0, TimedGoal.from_samples(
            [(0.0, g0), (0.1, g0 + np.array([0.2, 0.0]))], dwell_s=0.0))


def test_a_goal_that_leaves_the_map_before_the_robot_can_meet_it_has_no_path():
    costmap = _corridor_costmap(SHAPE)
    occupancy = _occupancy(np.zeros((1, *SHAPE), bool))
    g0 = _centre((11, 11))
    goal = TimedGoal.from_samples([(0.0, g0), (1.0, g0 + np.array([0.0, 0.9]))], dwell_s=0.5)
    with pytest.raises(NoTimedPath):
        PLANNER.plan(costmap, occupancy, _centre((0, 0)), 0.0, goal)
    assert spacetime_astar(costmap, occupancy, PRIMITIVES, _centre((0, 0)), 0.0, goal, DT_S,
                           SPEED_M_S).path is None


def test_typed_errors_for_start_and_goal():
    blocked = np.zeros(SHAPE, bool)
    blocked[0, 0] = blocked[11, 11] = True
    costmap = _costmap(blocked)
    occupied = np.zeros((10, *SHAPE), bool)
    occupied[:3, 5, 5] = True
    occupancy = _occupancy(occupied)
    free_goal = TimedGoal.fixed(_centre((6, 6)))
    cases = [((0, 0), free_goal, StartOccupied), ((5, 5), free_goal, StartOccupied),
             ((3, 3), TimedGoal.fixed(_centre((11, 11))), GoalOccupied),
             ((3, 3), TimedGoal.fixed((-5.0, 0.0)), OutsideMap)]
    for start, goal, error in cases:
        with pytest.raises(error):
            PLANNER.plan(costmap, occupancy, _centre(start), 0.0, goal)
    with pytest.raises(OutsideMap):
        PLANNER.plan(costmap, occupancy, (-5.0, 0.0), 0.0, free_goal)
    with pytest.raises(StartOccupied):         # before the occupancy begins: not known free
        PLANNER.plan(costmap, occupancy, _centre((3, 3)), -1.0, free_goal)
    with pytest.raises(ValueError, match="grid"):
        PLANNER.plan(costmap, _occupancy(np.zeros((1, 5, 5), bool)), _centre((3, 3)), 0.0,
                     free_goal)
    walled = blocked.copy()
    walled[:, 8] = True                        # the goal cut off
    with pytest.raises(NoTimedPath) as err:
        PLANNER.plan(_costmap(walled), occupancy, _centre((3, 3)), 0.0, TimedGoal.fixed(
            _centre((6, 10))))
    assert err.value.expansions > 50
    assert issubclass(NoTimedPath, PlanningError) and issubclass(PlannerTimedOut, PlanningError)


def test_budgets_raise_planner_timed_out():
    costmap = _corridor_costmap(SHAPE)
    occupancy = _occupancy(np.zeros((1, *SHAPE), bool))
    goal = TimedGoal.fixed(_centre((11, 11)))
    with pytest.raises(PlannerTimedOut) as err:
        SippPlanner(replace(CONFIG, max_expansions=5)).plan(costmap, occupancy,
                                                            _centre((0, 0)), 0.0, goal)
    assert err.value.expansions == 5
    with pytest.raises(PlannerTimedOut, match="time budget"):
        SippPlanner(replace(CONFIG, time_budget_s=1e-9)).plan(costmap, occupancy,
                                                              _centre((0, 0)), 0.0, goal)
    with pytest.raises(PlannerTimedOut):
        spacetime_astar(costmap, occupancy, PRIMITIVES, _centre((0, 0)), 0.0, goal, DT_S,
                        SPEED_M_S, max_expansions=5)


def test_the_wall_clock_is_read_during_the_search(monkeypatch):
    # a clock that jumps 1 s per reading: the plan starts at 0, 0.5 s of the 1.5 s budget
    # are left at 1, so the search's first look (its deadline set at 2) finds it spent
    costmap = _corridor_costmap(SHAPE)
    occupancy = _occupancy(np.zeros((1, *SHAPE), bool))
    planner = SippPlanner(replace(CONFIG, time_budget_s=1.5))
    planner.plan(costmap, occupancy, _centre((0, 0)), 0.0, TimedGoal.fixed(_centre((1, 1))))
    readings = iter(range(100))
    monkeypatch.setattr(time, "perf_counter", lambda: float(next(readings)))
    with pytest.raises(PlannerTimedOut, match="after 0 expansions"):
        planner.plan(costmap, occupancy, _centre((0, 0)), 0.0,
                     TimedGoal.fixed(_centre((11, 11))))


def test_the_path_interpolates_and_waits_explicitly():
    path = TimedPath([0.0, 1.0, 2.0, 3.0], [(0, 0), (0, 0), (0, 1), (0, 1)],
                     [(0.0, 0.0), (0.0, 0.0), (1.0, 0.0), (1.0, 0.0)], 2.0)
    assert np.allclose(path.position_at([-1.0, 0.5, 1.5, 9.0]),
                       [(0, 0), (0, 0), (0.5, 0.0), (1.0, 0.0)])
    with pytest.raises(ValueError, match="times_s"):
        TimedPath([0.0, 0.0], [(0, 0), (0, 0)], [(0.0, 0.0), (0.0, 0.0)], 0.0)
    with pytest.raises(ValueError, match="dwell_s"):
        TimedGoal.from_samples([(0.0, (0, 0)), (1.0, (1, 0))], dwell_s=math.inf)


# ---------------------------------------------------------------------- against the oracle

@dataclass(frozen=True)
class Instance:
    costmap: Costmap
    occupancy: StepOccupancy
    start: tuple[int, int]
    goal: TimedGoal


def _capsule_cells(a, b, radius_m) -> np.ndarray:
    """Cells whose centres are within radius of the segment a-b."""
    rows, cols = np.mgrid[0:SHAPE[0], 0:SHAPE[1]]
    centres = np.asarray(ORIGIN_M) + (np.stack([cols, rows], axis=-1) + 0.5) * CELL_M
    ab = np.asarray(b) - a
    w = np.clip(((centres - a) @ ab) / max(ab @ ab, 1e-12), 0.0, 1.0)
    nearest = a + w[..., None] * ab
    return np.hypot(*(centres - nearest).transpose(2, 0, 1)) <= radius_m


def random_instance(seed: int) -> Instance:
    """12 x 12 cells: often a wall with a door; 1-3 people, some standing in the door for a
    while, walking across the robot's way; a fixed goal (dwell 0, 0.5 s, 1 s or for good) or
    one on a belt."""
    rng = np.random.default_rng(seed)
    blocked = np.zeros(SHAPE, bool)
    door = int(rng.integers(2, 9))
    if rng.random() < 0.75:
        blocked[:, 6] = True
        blocked[door:door + int(rng.integers(1, 4)), 6] = False
    blocked[rng.integers(0, 12, 4), rng.integers(0, 12, 4)] = True
    costmap = _costmap(blocked)
    steps = int(rng.integers(25, 45))
    edges = rng.choice([0.0, 0.037]) + STEP_S * np.arange(steps + 1)
    occupied = np.zeros((steps, *SHAPE), bool)
    crossing = np.array(_centre((door, 6)))
    for _ in range(int(rng.integers(1, 4))):
        heading = rng.uniform(0.0, 2.0 * math.pi)
        velocity = rng.uniform(0.3, 1.0) * np.array([math.cos(heading), math.sin(heading)])
        passing = crossing + rng.normal(0.0, 0.15, 2)
        t_pass, standing = rng.uniform(0.0, 1.2), rng.uniform(0.3, 2.0) * (rng.random() < 0.6)
        radius = rng.uniform(0.08, 0.2)

        def where(t, passing=passing, velocity=velocity, t_pass=t_pass, standing=standing):
            moving = np.where(t < t_pass, t - t_pass, np.maximum(t - t_pass - standing, 0.0))
            return passing + moving * velocity

        for k in range(steps):
            occupied[k] |= _capsule_cells(where(edges[k]), where(edges[k + 1]), radius)
    occupancy = StepOccupancy(_grid(), edges, occupied)
    lethal = costmap.cost >= 1.0
    t0 = float(edges[0])
    while True:
        start = (int(rng.integers(0, 12)), int(rng.integers(0, 3)))
        if not lethal[start] and occupancy.is_free(start, t0):
            break
    kind = rng.random()
    goal_cell = (int(rng.integers(0, 12)), int(rng.integers(9, 12)))
    if kind < 0.3:                             # on a belt, along y
        g0 = _centre(goal_cell) + rng.uniform(-0.04, 0.04, 2)
        speed = rng.uniform(0.05, 0.3) * rng.choice([-1.0, 1.0])
        end = t0 + rng.uniform(2.0, 4.0)
        goal = TimedGoal.from_samples([(t0, g0), (end, g0 + np.array([0.0, speed * (end - t0)]))],
                                      dwell_s=float(rng.choice([0.0, 0.3, 1.0])))
    else:
        goal = TimedGoal.fixed(_centre(goal_cell) + rng.uniform(-0.04, 0.04, 2),
                               dwell_s=float(rng.choice([0.0, 0.5, 1.0, math.inf])))
    return Instance(costmap, occupancy, start, goal)


def _compare(seed: int) -> dict:
    case = random_instance(seed)
    start_m, t0 = _centre(case.start), float(case.occupancy.edges_s[0])
    oracle = spacetime_astar(case.costmap, case.occupancy, PRIMITIVES, start_m, t0, case.goal,
                             DT_S, SPEED_M_S)
    try:
        path = PLANNER.plan(case.costmap, case.occupancy, start_m, t0, case.goal)
    except (NoTimedPath, GoalOccupied) as err:
        assert oracle.path is None, f"seed {seed}: SIPP found none ({err}), the oracle did"
        return {"found": False, "sipp": getattr(err, "expansions", 0),
                "oracle": oracle.expansions}
    assert oracle.path is not None, f"seed {seed}: SIPP found a path, the oracle none"
    assert_safe(path, case.costmap, case.occupancy, case.goal, t0, case.start)
    assert_safe(oracle.path, case.costmap, case.occupancy, case.goal, t0, case.start)
    difference = path.arrival_s - oracle.arrival_s
    assert abs(difference) <= 1e-9, f"seed {seed}: SIPP {path.arrival_s} vs {oracle.arrival_s}"
    empty = StepOccupancy(case.occupancy.grid, case.occupancy.edges_s[:1],
                          np.zeros((0, *SHAPE), bool))
    try:
        unhindered = PLANNER.plan(case.costmap, empty, start_m, t0, case.goal).arrival_s
    except NoTimedPath:
        unhindered = math.inf
    return {"found": True, "sipp": path.expansions, "oracle": oracle.expansions,
            "difference": abs(difference), "wait": _has_wait(path),
            "delayed": path.arrival_s > unhindered + 1e-9, "moving": not case.goal.is_fixed,
            "dwell": case.goal.dwell_s > 0.0}


def test_cell_by_cell_intervals_give_the_same_plans():
    for seed in range(12):
        case = random_instance(seed)
        t0 = float(case.occupancy.edges_s[0])
        plans = []
        for intervals in (case.occupancy, IntervalsOnly(case.occupancy)):
            try:
                plans.append(PLANNER.plan(case.costmap, intervals, _centre(case.start), t0,
                                          case.goal))
            except PlanningError as err:
                plans.append(type(err))
        if isinstance(plans[0], TimedPath):
            assert np.array_equal(plans[0].times_s, plans[1].times_s)
            assert np.array_equal(plans[0].positions_m, plans[1].positions_m)
        else:
            assert plans[0] is plans[1]


SEEDS = range(240)
CHUNKS = 4


@pytest.mark.parametrize("chunk", range(CHUNKS))
def test_sipp_arrives_when_spacetime_astar_does_with_far_fewer_expansions(chunk):
    results = [_compare(seed) for seed in SEEDS[chunk::CHUNKS]]
    found = [r for r in results if r["found"]]
    n = len(results)
    sipp = np.mean([r["sipp"] for r in results])
    oracle = np.mean([r["oracle"] for r in results])
    print(f"\nchunk {chunk}: {n} instances, both found {len(found)}, both none "
          f"{n - len(found)}, max |arrival difference| "
          f"{max(r['difference'] for r in found):.2g} s, waits {sum(r['wait'] for r in found)}, "
          f"delayed by people {sum(r['delayed'] for r in found)}, moving goals "
          f"{sum(r['moving'] for r in found)}, dwell > 0 {sum(r['dwell'] for r in found)}, "
          f"mean expansions SIPP {sipp:.0f} vs space-time A* {oracle:.0f}")
    assert len(found) >= 0.7 * n and n - len(found) >= 1
    assert sum(r["wait"] for r in found) >= 0.25 * len(found)
    assert sum(r["delayed"] for r in found) >= 0.4 * len(found)
    assert sum(r["moving"] for r in found) >= 0.15 * len(found)
    assert sipp < 0.5 * oracle
