"""Space-time A*: the brute-force twin SIPP is proven against (a test helper, not the product).

States are (cell, step k) at t(k) = t_0 + k dt, the same clock as SIPP's. From (c, k) the robot
waits one step, to (c, k + 1), if c is free over [t(k), t(k+1)], or makes a move of the same
primitives, to (c + (di, dj), k + n), if every swept cell is on the map, not lethal and free
over its window and the arrival instant is free. "Free over [a, b]": some safe interval
[s, e) of the cell has s <= a < e and b <= e (navstack.planning.timed). The goal test at (c, k)
is the goal's: c holds it at t(k) and every cell of :meth:`TimedGoal.sweep` is free. The
heuristic is the straight-line time to the nearest cell holding the goal at a step, at v_max.

No search state is shared with the planner: intervals are read cell by cell from
``free_intervals`` and checked here. The one shortcut: beyond the last time any interval
starts or ends (T_static) nothing changes, so for a fixed goal the states (c, k >= K_static)
are one state (c, late) reached at its earliest k, and are not waited in; a moving goal is
bounded by its last reachable time. Both keep the search finite and optimal, so it proves
"no path" as SIPP does.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from navstack.planning.costmap import LETHAL, Costmap
from navstack.planning.primitives import MotionPrimitive
from navstack.planning.timed import PlannerTimedOut, SafeIntervals, TimedGoal, TimedPath


@dataclass(frozen=True)
class OracleResult:
    path: TimedPath | None       # None: proven that there is none
    arrival_s: float             # inf without a path
    expansions: int


def spacetime_astar(costmap: Costmap, intervals: SafeIntervals,
                    primitives: tuple[MotionPrimitive, ...], start_m, start_t_s: float,
                    goal: TimedGoal, dt_s: float, max_speed_m_s: float,
                    max_expansions: int = 5_000_000) -> OracleResult:
    grid = costmap.grid
    rows, cols = grid.shape
    lethal = np.asarray(costmap.cost) >= LETHAL
    spans = {(i, j): intervals.free_intervals((i, j)) for i in range(rows) for j in range(cols)}
    finite = [t for cell in spans.values() for span in cell for t in span if math.isfinite(t)]
    # off the map and lethal cells have no safe interval to a motion
    usable = {cell: cell_spans for cell, cell_spans in spans.items() if not lethal[cell]}
    t_static = max(finite, default=start_t_s)

    def t(k: int) -> float:
        return start_t_s + k * dt_s

    k_static = 0
    while t(k_static) < t_static:
        k_static += 1

    def free(cell, a: float, b: float) -> bool:
        return any(s <= a < e and b <= e for s, e in usable.get(cell, ()))

    moves = [(p.di, p.dj, p.steps, [(q.di, q.dj, q.enter_s, q.exit_s) for q in p.swept])
             for p in primitives]

    def move_ok(cell, move, k: int) -> bool:
        di, dj, steps, swept = move
        depart = t(k)
        for qi, qj, enter, leave in swept:
            a, b = depart + enter, depart + leave
            for s, e in usable.get((cell[0] + qi, cell[1] + qj), ()):
                if s <= a < e:
                    if b <= e:
                        break
                    return False
            else:
                return False
        arrive = t(k + steps)
        return free((cell[0] + di, cell[1] + dj), arrive, arrive)

    def reached(cell, k: int) -> bool:
        now = t(k)
        if not (goal.earliest_s <= now <= goal.latest_s) or goal.cell_at(grid, now) != cell:
            return False
        cells, enter, leave = goal.sweep(grid, cell, now)
        return all(free(tuple(c), a, b) for c, a, b in
                   zip(cells.tolist(), enter.tolist(), leave.tolist(), strict=True))

    # the cells that hold the goal at some step the search may reach
    if goal.is_fixed:
        targets = [goal.cell_at(grid, 0.0)]
    else:
        k0 = max(0, math.floor((goal.earliest_s - start_t_s) / dt_s))
        k1 = math.ceil((goal.latest_s - start_t_s) / dt_s) + 1
        targets = {goal.cell_at(grid, t(k)) for k in range(k0, max(k0, k1) + 1)}
    targets = [c for c in targets if c is not None]
    centres = np.array([grid.centre_of(c) for c in targets]).reshape(-1, 2)
    h = {}
    for cell in spans:
        d = centres - grid.centre_of(cell)
        h[cell] = float(np.sqrt((d * d).sum(axis=1)).min(initial=math.inf)) / max_speed_m_s
    fixed, latest = goal.is_fixed, goal.latest_s

    def key(cell, k: int):
        return (cell, min(k, k_static)) if fixed else (cell, k)

    start = grid.cell_of(start_m)
    parent = {}
    closed = set()
    frontier = [(t(0) + h[start], 0, start, 0, None)]       # (f, k, cell, tie, parent)
    pushed = expansions = 0
    while frontier:
        f, k, cell, _, came_from = heapq.heappop(frontier)
        if f == math.inf:
            break
        node = key(cell, k)
        if node in closed:
            continue
        closed.add(node)
        parent[(cell, k)] = came_from
        expansions += 1
        if expansions > max_expansions:
            raise PlannerTimedOut(f"oracle: {max_expansions} expansions spent")
        if reached(cell, k):
            return OracleResult(_path(grid, goal, parent, cell, k, t, expansions), t(k),
                                expansions)
        successors = []
        if (not fixed or k < k_static) and free(cell, t(k), t(k + 1)):
            successors.append((cell, k + 1))
        for move in moves:
            if move_ok(cell, move, k):
                successors.append(((cell[0] + move[0], cell[1] + move[1]), k + move[2]))
        for nxt, k_next in successors:
            if key(nxt, k_next) in closed:
                continue
            f_next = t(k_next) + h[nxt]
            if f_next > latest:
                continue
            pushed += 1
            heapq.heappush(frontier, (f_next, k_next, nxt, pushed, (cell, k)))
    return OracleResult(None, math.inf, expansions)


def _path(grid, goal: TimedGoal, parent, cell, k, t, expansions) -> TimedPath:
    states = [(cell, k)]
    while parent[states[-1]] is not None:
        states.append(parent[states[-1]])
    states.reverse()
    times = [t(step) for _, step in states]
    cells = [c for c, _ in states]
    positions = [grid.centre_of(c) for c in cells]
    dwell_t, dwell_xy = goal.follow(positions[-1], times[-1])
    arrival = times[-1]
    for tau, xy in zip(dwell_t[1:], dwell_xy[1:], strict=True):
        times.append(float(tau))
        cells.append(grid.cell_of(xy))
        positions.append(xy)
    return TimedPath(np.array(times), np.array(cells), np.array(positions), arrival, expansions)
