"""Safe Interval Path Planning (Phillips & Likhachev, "SIPP: Safe Interval Path Planning for
Dynamic Environments", ICRA 2011), over motion primitives with exact edge checks.

Time runs in steps of dt from the start: t(k) = t_0 + k dt. A state is a cell c and one of its
safe intervals I = [s, e) (:mod:`navstack.planning.timed`); its g is the *earliest* step at
which the robot can be at c's centre within I. That is all SIPP keeps of time: arriving later
in the same interval is never better, because the robot can wait in c until then, so the
search is over (cell, interval) pairs instead of (cell, step) pairs and optimal and complete
like space-time A* on the same steps.

Successors. From (c, I) with arrival g, a primitive p (n steps, swept cells m with windows
[a_m, b_m] after departure, :mod:`navstack.planning.primitives`) to c' = c + (di, dj), and each
interval J = [s', e') of c' that the move could end in (e' > t(g + n), s' <= e + D): the robot
waits in c until a departure step k >= g and arrives at step k + n. The successor (c', J) gets

    g' = k* + n,    k* = min { k >= g :  s' <= t(k + n) < e',
                                         [t(k) + a_m, t(k) + b_m] is free for every swept m,
                                         c's window held by I, c''s by J }

where "free" is the window rule of :mod:`navstack.planning.timed` and no swept cell may be
lethal or off the map. k* is found by pushing k forward: a window that starts in an occupied
gap of its cell, or runs past its interval's end, moves k to the first step at which it starts
in the next interval; a window of c running past e, or of c' past e', ends the search (later
only gets worse). Every wait is implicit (from g to k*); the path lists it as two waypoints.

Goal. A state (c, I) reaches the goal at the first step k >= g, t(k) < e, at which c holds
the goal and the whole dwell with it is free (:class:`navstack.planning.timed.TimedGoal`):
k = g for a fixed goal if t(g) + dwell <= e, else it is scanned within the windows in which
the moving goal's track lies in c. A reached goal is a candidate; the search ends when the next
f is not below the best candidate's time, so the earliest one is returned.

Heuristic (weight 1, admissible and consistent): h(c) = d(c, G) / v_max, d the Euclidean
distance between centres to the nearest cell G the goal ever occupies; every move of length L
lasts at least L / v_max and waits only add time. States whose t(g) + h exceeds the goal's last
reachable time are dropped, so a goal that leaves proves "no path" in finite time.

Budgets: ``max_expansions`` and ``time_budget_s`` (wall time, checked every 256 expansions and
before the search) raise :class:`PlannerTimedOut`. The search is compiled (numba) over flat
arrays: every cell's safe intervals in one list (:func:`interval_table`), so a state is an
index into it.
"""

from __future__ import annotations

import enum
import functools
import heapq
import math
import time
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from numba import njit, objmode
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import GoalOccupied, OutsideMap, StartOccupied
from navstack.geometry import FloatArray
from navstack.planning.costmap import LETHAL, Costmap, distance_cells
from navstack.planning.grid import GridFrame
from navstack.planning.moving_goal import GoalUnreachable
from navstack.planning.primitives import (
    MotionConfig,
    MotionPrimitive,
    make_primitives,
    segment_sweep,
)
from navstack.planning.timed import (
    IntArray,
    NoTimedPath,
    PlannerTimedOut,
    SafeIntervals,
    SteppedOccupancy,
    TimedGoal,
    TimedPath,
    dwell_sweep,
    track_point,
)

_CLOCK_EVERY = 256            # expansions between two looks at the wall clock


@dataclass(frozen=True)
class SippConfig(StrictConfig):
    dt_s: float = param(0.01, gt=0.0, le=1.0, unit="s",
                        doc="time step of departures and waits; move durations are rounded up "
                            "to it (SIPP's work does not grow as it shrinks; <= 1 s: a person "
                            "walks 1.4 m)")
    max_expansions: int = param(1_000_000, ge=1, le=100_000_000,
                                doc="states expanded before PlannerTimedOut (1e8: ~a minute)")
    time_budget_s: float = param(1.0, gt=0.0, le=60.0, unit="s",
                                 doc="wall time before PlannerTimedOut (<= 60 s: a plan that "
                                     "late is stale)")
    motion: MotionConfig = MotionConfig()


class IntervalTable(NamedTuple):
    """Every cell's safe intervals in one list: cell k = i cols + j owns the intervals
    ``first[k]:first[k+1]``; interval m is [start_s[m], end_s[m]) of cell ``cell[m]``."""

    first: IntArray
    start_s: FloatArray
    end_s: FloatArray
    cell: IntArray


class _Moves(NamedTuple):
    """The primitives as arrays: move p goes by (di[p], dj[p]) in steps[p] steps and sweeps
    the cells first[p]:first[p+1] of (cell_di, cell_dj, enter_s, exit_s)."""

    di: IntArray
    dj: IntArray
    steps: IntArray
    first: IntArray
    cell_di: IntArray
    cell_dj: IntArray
    enter_s: FloatArray
    exit_s: FloatArray


class _Map(NamedTuple):
    rows: int
    cols: int
    x0: float
    y0: float
    cell_m: float
    lethal: np.ndarray            # (rows cols,) bool


class _Goal(NamedTuple):
    times_s: FloatArray
    positions_m: FloatArray
    dwell_s: float
    latest_s: float
    heuristic_s: FloatArray       # (rows cols,): 0 on the goal's cells
    first: IntArray               # the goal's windows in cell k: first[k]:first[k+1]
    window_in_s: FloatArray
    window_out_s: FloatArray


class _Search(NamedTuple):
    t0_s: float
    dt_s: float
    budget_s: float               # wall time left when the search starts (not compiling)
    max_expansions: int


class _Outcome(enum.IntEnum):
    FOUND = 0
    NO_PATH = 1
    EXPANSIONS_SPENT = 2
    TIME_SPENT = 3


class SippPlanner:
    """Timed planner by name ``sipp`` (:class:`navstack.planning.timed.TimedPlanner`)."""

    def __init__(self, config: SippConfig) -> None:
        self.config = config
        _compile_kernels()

    def primitives(self, resolution_m: float) -> tuple[MotionPrimitive, ...]:
        return make_primitives(self.config.motion, resolution_m, self.config.dt_s)

    def plan(self, costmap: Costmap, intervals: SafeIntervals, start_m: ArrayLike,
             start_t_s: float, goal: TimedGoal) -> TimedPath:
        began = time.perf_counter()
        c = self.config
        grid = costmap.grid
        if intervals.grid != grid:
            raise ValueError(f"intervals: expected the costmap's grid {grid}, got "
                             f"{intervals.grid}")
        if not math.isfinite(start_t_s):
            raise ValueError(f"start_t_s: expected a finite time in s, got {start_t_s!r}")
        if goal.max_speed_m_s > c.motion.max_speed_m_s:
            raise GoalUnreachable(f"the goal moves at up to {goal.max_speed_m_s:.3g} m/s, "
                                  f"faster than the robot's {c.motion.max_speed_m_s:.3g} m/s")
        start = grid.cell_of(start_m)
        if not grid.contains(start):
            raise OutsideMap(f"start cell {start} is outside the {grid.shape} grid")
        lethal = np.ascontiguousarray(costmap.cost >= LETHAL).reshape(-1)
        cols = grid.shape[1]
        if lethal[start[0] * cols + start[1]]:
            raise StartOccupied(f"start cell {start} is inside an obstacle or its inflation")
        table = interval_table(intervals)
        start_state = _interval_at(table, start[0] * cols + start[1], start_t_s)
        if start_state < 0:
            raise StartOccupied(f"start cell {start} is occupied by a moving obstacle at "
                                f"{start_t_s:g} s")
        goal_arrays = self._goal_arrays(grid, lethal, table, goal, start_t_s)
        primitives = self.primitives(grid.resolution_m)
        left_s = began + c.time_budget_s - time.perf_counter()
        if left_s <= 0.0:
            raise PlannerTimedOut(f"time budget of {c.time_budget_s:g} s spent before the search")
        search = _Search(float(start_t_s), c.dt_s, left_s, c.max_expansions)
        grid_arrays = _Map(grid.shape[0], cols, *grid.origin_m, grid.resolution_m, lethal)
        outcome, expansions, state, goal_step, g, parent, depart = _sipp(
            table, _moves(primitives), grid_arrays, goal_arrays, search, start_state)
        if outcome == _Outcome.EXPANSIONS_SPENT:
            raise PlannerTimedOut(f"{expansions} expansions spent (max_expansions)", expansions)
        if outcome == _Outcome.TIME_SPENT:
            raise PlannerTimedOut(f"time budget of {c.time_budget_s:g} s spent after "
                                  f"{expansions} expansions", expansions)
        if outcome == _Outcome.NO_PATH:
            raise NoTimedPath(f"no safe motion from cell {start} at {start_t_s:g} s reaches "
                              f"the goal ({expansions} expansions)", expansions)
        return _path(grid, table, goal, search, state, goal_step, g, parent, depart,
                     expansions)

    def _goal_arrays(self, grid: GridFrame, lethal: np.ndarray, table: IntervalTable,
                     goal: TimedGoal, start_t_s: float) -> _Goal:
        """The goal's cells (on the map, not lethal), their windows and the heuristic; typed
        errors when there is no such cell, or a fixed goal's cell has no interval long
        enough for the dwell."""
        windows = goal.track_windows(grid)
        if not windows:
            raise OutsideMap("the goal is outside the grid" if goal.is_fixed else
                             "the moving goal is never on the grid")
        cols = grid.shape[1]
        windows = {cell: spans for cell, spans in windows.items()
                   if not lethal[cell[0] * cols + cell[1]]}
        if not windows:
            raise GoalOccupied("the goal's cell is inside an obstacle or its inflation"
                               if goal.is_fixed else "every cell the goal passes is lethal")
        if goal.is_fixed:
            (cell,) = windows
            k = cell[0] * cols + cell[1]
            starts = table.start_s[table.first[k]:table.first[k + 1]]
            ends = table.end_s[table.first[k]:table.first[k + 1]]
            if not (ends - np.maximum(starts, start_t_s) >= goal.dwell_s).any():
                raise GoalOccupied(f"goal cell {cell} is never free for the {goal.dwell_s:g} "
                                   f"s dwell after {start_t_s:g} s")
        mask = np.zeros(grid.shape, dtype=bool)
        first = np.zeros(grid.shape[0] * cols + 1, dtype=np.int64)
        for i, j in windows:
            mask[i, j] = True
            first[i * cols + j + 1] = len(windows[i, j])
        ordered = [windows[k // cols, k % cols] for k in np.flatnonzero(mask)]
        spans = np.array([span for spans in ordered for span in spans]).reshape(-1, 2)
        heuristic = distance_cells(~mask, grid.resolution_m) / self.config.motion.max_speed_m_s
        # the windows only narrow the scan for the goal's cell, which is then tested exactly:
        # widened by a nanosecond against the rounding of their ends
        return _Goal(goal.times_s, goal.positions_m, goal.dwell_s, goal.latest_s,
                     np.ascontiguousarray(heuristic.reshape(-1)), np.cumsum(first),
                     spans[:, 0] - 1e-9, spans[:, 1] + 1e-9)


@functools.cache
def _compile_kernels() -> None:
    """Compile (or load from numba's cache) the kernels the work before the search calls, so
    that a first plan's time budget is not spent compiling; the search's own kernel sets its
    deadline after it is compiled."""
    segment_sweep(0.25, 0.25, 1.75, 0.5)
    off_goal = np.ones((3, 3), dtype=bool)
    off_goal[1, 1] = False
    distance_cells(off_goal, 0.1)


# ---------------------------------------------------------------------- the safe intervals

def interval_table(intervals: SafeIntervals) -> IntervalTable:
    """All cells' safe intervals; from the step arrays of a :class:`SteppedOccupancy` at once,
    else cell by cell from ``free_intervals``."""
    if isinstance(intervals, SteppedOccupancy):
        return _stepped_table(np.asarray(intervals.edges_s, float),
                              np.asarray(intervals.occupied, bool))
    rows, cols = intervals.grid.shape
    counts, starts, ends = np.zeros(rows * cols + 1, dtype=np.int64), [], []
    for k in range(rows * cols):
        spans = intervals.free_intervals((k // cols, k % cols))
        counts[k + 1] = len(spans)
        starts += [float(a) for a, _ in spans]
        ends += [float(b) for _, b in spans]
    first = np.cumsum(counts)
    table = IntervalTable(first, np.array(starts, float), np.array(ends, float),
                          np.repeat(np.arange(rows * cols), np.diff(first)))
    if not ((table.start_s < table.end_s).all()
            and (table.start_s[1:] > table.end_s[:-1])[table.cell[1:] == table.cell[:-1]].all()):
        raise ValueError("intervals: expected sorted, disjoint, non-empty safe intervals")
    return table


def _stepped_table(edges: FloatArray, occupied: np.ndarray) -> IntervalTable:
    """Free runs of each cell: a run starts at edges[0] if step 0 is free and at every edge
    where an occupied run ends; it ends where the next occupied run starts, or at inf."""
    steps = len(edges) - 1
    cells = occupied.shape[1] * occupied.shape[2]
    busy = np.zeros((steps + 2, cells), dtype=np.int8)
    busy[1:-1] = occupied.reshape(steps, cells)
    change = np.diff(busy, axis=0).T                    # (cells, steps + 1): +1 rise, -1 fall
    fall_cell, fall_step = np.nonzero(change == -1)
    rise_cell, rise_step = np.nonzero(change == 1)
    late = rise_step > 0                                # a run from step 0 ends no interval
    free_first = np.flatnonzero(busy[1] == 0)
    start_cell = np.concatenate([free_first, fall_cell])
    start_s = np.concatenate([np.full(len(free_first), edges[0]), edges[fall_step]])
    end_cell = np.concatenate([rise_cell[late], np.arange(cells)])
    end_s = np.concatenate([edges[rise_step[late]], np.full(cells, math.inf)])
    by_start = np.lexsort((start_s, start_cell))
    by_end = np.lexsort((end_s, end_cell))
    first = np.zeros(cells + 1, dtype=np.int64)
    np.cumsum(np.bincount(start_cell, minlength=cells), out=first[1:])
    return IntervalTable(first, start_s[by_start], end_s[by_end], start_cell[by_start])


def _interval_at(table: IntervalTable, cell: int, t_s: float) -> int:
    """The interval of ``cell`` holding t_s, -1 if none does."""
    for m in range(table.first[cell], table.first[cell + 1]):
        if table.start_s[m] <= t_s < table.end_s[m]:
            return m
    return -1


def _moves(primitives: tuple[MotionPrimitive, ...]) -> _Moves:
    swept = [cell for p in primitives for cell in p.swept]
    first = np.cumsum([0] + [len(p.swept) for p in primitives])
    return _Moves(np.array([p.di for p in primitives], np.int64),
                  np.array([p.dj for p in primitives], np.int64),
                  np.array([p.steps for p in primitives], np.int64), first.astype(np.int64),
                  np.array([c.di for c in swept], np.int64),
                  np.array([c.dj for c in swept], np.int64),
                  np.array([c.enter_s for c in swept]), np.array([c.exit_s for c in swept]))


def _path(grid: GridFrame, table: IntervalTable, goal: TimedGoal, search: _Search, state: int,
          goal_step: int, g: IntArray, parent: IntArray, depart: IntArray,
          expansions: int) -> TimedPath:
    """The waypoints from the start to the goal state (a wait: two at one centre), then the
    dwell."""
    chain = [state]
    while parent[chain[-1]] >= 0:
        chain.append(int(parent[chain[-1]]))
    chain.reverse()
    steps: list[tuple[int, int]] = []                   # (step, cell)
    for m, u in enumerate(chain):
        cell = int(table.cell[u])
        steps.append((int(g[u]), cell))
        leave = int(depart[chain[m + 1]]) if m + 1 < len(chain) else goal_step
        if leave > g[u]:
            steps.append((leave, cell))
    cols = grid.shape[1]
    t = [search.t0_s + k * search.dt_s for k, _ in steps]
    cells = [(cell // cols, cell % cols) for _, cell in steps]
    positions = [grid.centre_of(cell) for cell in cells]
    arrival = t[-1]
    dwell_t, dwell_xy = goal.follow(positions[-1], arrival)
    for tau, xy in zip(dwell_t[1:], dwell_xy[1:], strict=True):
        t.append(float(tau))
        cells.append(grid.cell_of(xy))
        positions.append(xy)
    return TimedPath(np.array(t), np.array(cells), np.array(positions), arrival, expansions)


# ---------------------------------------------------------------------- compiled search

@njit(cache=True)
def _now() -> float:
    with objmode(now="float64"):
        now = time.perf_counter()
    return now


@njit(cache=True)
def _first_step(need_s: float, offset_s: float, search: _Search, k_min: int) -> int:
    """The smallest k >= k_min with t(k) + offset_s >= need_s (need_s finite)."""
    t0, dt = search.t0_s, search.dt_s
    x = (need_s - offset_s - t0) / dt
    k = k_min if x <= k_min else math.ceil(x)
    while k > k_min and t0 + (k - 1) * dt + offset_s >= need_s:
        k -= 1
    while t0 + k * dt + offset_s < need_s:
        k += 1
    return k


@njit(cache=True)
def _departure(table: IntervalTable, moves: _Moves, cols: int, search: _Search, p: int,
               u: int, w: int, ui: int, uj: int, k_min: int) -> int:
    """k*: the earliest departure step >= k_min by move p from interval u (cell (ui, uj)) that
    arrives in interval w of the target cell; -1 if there is none (module doc)."""
    t0, dt, n = search.t0_s, search.dt_s, moves.steps[p]
    s_w, e_w, e_u = table.start_s[w], table.end_s[w], table.end_s[u]
    k = max(k_min, _first_step(s_w, 0.0, search, 0) - n)
    while True:
        t = t0 + k * dt
        arrive = t0 + (k + n) * dt
        if arrive >= e_w:
            return -1
        if arrive < s_w:
            k += 1
            continue
        later = -1
        for q in range(moves.first[p], moves.first[p + 1]):
            a, b = t + moves.enter_s[q], t + moves.exit_s[q]
            di, dj = moves.cell_di[q], moves.cell_dj[q]
            if di == 0 and dj == 0:                        # the departure cell, in u
                if not (a < e_u and b <= e_u):
                    return -1
                continue
            if di == moves.di[p] and dj == moves.dj[p]:    # the arrival cell, in w
                if a < s_w:
                    later = _first_step(s_w, moves.enter_s[q], search, k + 1)
                    break
                if not (a < e_w and b <= e_w):
                    return -1
                continue
            c = (ui + di) * cols + uj + dj
            m = table.first[c]
            while m < table.first[c + 1] and table.end_s[m] <= a:
                m += 1
            if m == table.first[c + 1]:
                return -1
            if table.start_s[m] > a:                       # a is in an occupied gap
                later = _first_step(table.start_s[m], moves.enter_s[q], search, k + 1)
                break
            if b > table.end_s[m]:                         # the window outlasts its interval
                if m + 1 == table.first[c + 1]:
                    return -1
                later = _first_step(table.start_s[m + 1], moves.enter_s[q], search, k + 1)
                break
        if later < 0:
            return k
        k = later


@njit(cache=True)
def _clear(moves: _Moves, grid: _Map, p: int, ui: int, uj: int) -> bool:
    """Every cell move p sweeps from (ui, uj) is on the map and not lethal."""
    for q in range(moves.first[p], moves.first[p + 1]):
        i, j = ui + moves.cell_di[q], uj + moves.cell_dj[q]
        if not (0 <= i < grid.rows and 0 <= j < grid.cols) or grid.lethal[i * grid.cols + j]:
            return False
    return True


@njit(cache=True)
def _window_free(table: IntervalTable, grid: _Map, i: int, j: int, a: float, b: float) -> bool:
    """The window [a, b] of cell (i, j) lies in one of its safe intervals (and the cell is on
    the map, not lethal)."""
    if not (0 <= i < grid.rows and 0 <= j < grid.cols) or grid.lethal[i * grid.cols + j]:
        return False
    c = i * grid.cols + j
    for m in range(table.first[c], table.first[c + 1]):
        if table.start_s[m] <= a < table.end_s[m]:
            return b <= table.end_s[m]
    return False


@njit(cache=True)
def _goal_step(table: IntervalTable, grid: _Map, goal: _Goal, search: _Search, u: int,
               g_u: int) -> int:
    """The first step >= g_u at which the robot, in interval u since g_u, reaches the goal
    and can dwell with it; -1 if it cannot within u."""
    t0, dt = search.t0_s, search.dt_s
    c = table.cell[u]
    i, j = c // grid.cols, c % grid.cols
    e_u = table.end_s[u]
    if len(goal.times_s) == 1:
        t = t0 + g_u * dt
        return g_u if t + goal.dwell_s <= e_u else -1
    for m in range(goal.first[c], goal.first[c + 1]):
        k = _first_step(goal.window_in_s[m], 0.0, search, g_u)
        while True:
            t = t0 + k * dt
            if t > goal.window_out_s[m] or t >= e_u or t > goal.latest_s:
                break
            x, y = track_point(goal.times_s, goal.positions_m, t)
            if (not math.isnan(x) and math.floor((y - grid.y0) / grid.cell_m) == i
                    and math.floor((x - grid.x0) / grid.cell_m) == j):
                ri, rj, a, b = dwell_sweep(goal.times_s, goal.positions_m, goal.dwell_s,
                                           grid.x0, grid.y0, grid.cell_m, i, j, t)
                free = True
                for q in range(len(ri)):
                    if not _window_free(table, grid, ri[q], rj[q], a[q], b[q]):
                        free = False
                        break
                if free:
                    return k
            k += 1
    return -1


@njit(cache=True)
def _sipp(table: IntervalTable, moves: _Moves, grid: _Map, goal: _Goal, search: _Search,
          start: int) -> tuple[int, int, int, int, IntArray, IntArray, IntArray]:
    """A* over the safe intervals from interval ``start`` at step 0: (outcome, expansions,
    goal interval, goal step, g, parent, departure step) per interval (g -1: not reached).
    Frontier entries (f, -g, m) are distinct; ties go to the later arrival (deeper)."""
    deadline = _now() + search.budget_s
    t0, dt = search.t0_s, search.dt_s
    size = len(table.start_s)
    g = np.full(size, -1, dtype=np.int64)
    parent = np.full(size, -1, dtype=np.int64)
    depart = np.zeros(size, dtype=np.int64)
    closed = np.zeros(size, dtype=np.bool_)
    g[start] = 0
    frontier = [(t0 + goal.heuristic_s[table.cell[start]], 0, start)]
    best_state, best_step, best_t = -1, -1, math.inf
    expansions = 0
    while frontier:
        f, _, u = heapq.heappop(frontier)
        if f >= best_t:
            break
        if closed[u]:
            continue
        if expansions >= search.max_expansions:
            return 2, expansions, -1, -1, g, parent, depart
        if expansions % _CLOCK_EVERY == 0 and _now() > deadline:
            return 3, expansions, -1, -1, g, parent, depart
        closed[u] = True
        expansions += 1
        g_u = g[u]
        c = table.cell[u]
        ui, uj = c // grid.cols, c % grid.cols
        if goal.heuristic_s[c] == 0.0:
            k = _goal_step(table, grid, goal, search, u, g_u)
            if k >= 0 and t0 + k * dt < best_t:
                best_state, best_step, best_t = u, k, t0 + k * dt
        for p in range(len(moves.di)):
            vi, vj = ui + moves.di[p], uj + moves.dj[p]
            if not (0 <= vi < grid.rows and 0 <= vj < grid.cols):
                continue
            if not _clear(moves, grid, p, ui, uj):
                continue
            v = vi * grid.cols + vj
            n = moves.steps[p]
            earliest = t0 + (g_u + n) * dt
            for w in range(table.first[v], table.first[v + 1]):
                if table.end_s[w] <= earliest:
                    continue
                if table.start_s[w] > table.end_s[u] + n * dt:
                    break
                if closed[w]:
                    continue
                k = _departure(table, moves, grid.cols, search, p, u, w, ui, uj, g_u)
                if k < 0:
                    continue
                g_w = k + n
                if g[w] >= 0 and g[w] <= g_w:
                    continue
                f_w = t0 + g_w * dt + goal.heuristic_s[v]
                if f_w > goal.latest_s:
                    continue
                g[w], parent[w], depart[w] = g_w, u, k
                heapq.heappush(frontier, (f_w, -g_w, w))
    outcome = 0 if best_state >= 0 else 1
    return outcome, expansions, best_state, best_step, g, parent, depart
