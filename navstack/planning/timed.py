"""The timed-planning seam: safe intervals in, a timed path out, goals that move with a car.

A timed planner plans in space and time around moving obstacles (people, predicted ahead). Who
predicts them builds the *safe intervals*: for each cell of the planning grid, the maximal
intervals [start_s, end_s) during which the robot's centre may be in it (the person's body
already grown by the robot's radius); the last ends at inf when the prediction runs out. The
planner only consumes them (:class:`SafeIntervals`); ``humans.occupancy.TimedOccupancy`` is one,
structurally, without navstack knowing it. A time in none of a cell's intervals is occupied,
so are times before the first: build the occupancy from the planning time on.

Time conventions: the robot's centre occupies a cell over a closed window [a, b] of a motion
(it enters at a, leaves at b). The window is free when one safe interval [s, e) holds it::

    s <= a,   a < e,   b <= e

i.e. the cell is free at every instant of [a, b) and at a itself: cells are half-open in time
as they are in space, and leaving at the instant the cell becomes occupied is allowed.

A :class:`TimedGoal` is a goal position as a function of time: fixed, or sampled (t_k, g_k) and
linear between the samples (a goal on a car rides the belt), existing only over
[t_0, t_{K-1}]. The goal is *reached* in a cell c at time t when c holds the goal at t and the
robot can then stay with it for the whole dwell: it follows the goal rigidly from the centre of
c, r(tau) = centre(c) + g(tau) - g(t) for tau in [t, t + dwell], and every cell r sweeps must be
free (and not lethal) while r is in it (:meth:`TimedGoal.sweep`). A fixed goal's dwell may be
infinite (the default): the robot stays for good, so a goal that is free now but occupied later
is not reached.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np
from numba import njit
from numpy.typing import ArrayLike, NDArray

from navstack.errors import PlanningError
from navstack.geometry import FloatArray
from navstack.planning.costmap import Costmap
from navstack.planning.grid import GridFrame
from navstack.planning.primitives import segment_sweep

IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]


class PlannerTimedOut(PlanningError):
    """The planner spent its expansion or wall-time budget before it found a path."""

    def __init__(self, message: str, expansions: int = 0) -> None:
        super().__init__(message)
        self.expansions = expansions


class NoTimedPath(PlanningError):
    """Start and goal are valid, but no motion reaches the goal through the safe intervals."""

    def __init__(self, message: str, expansions: int = 0) -> None:
        super().__init__(message)
        self.expansions = expansions


@runtime_checkable
class SafeIntervals(Protocol):
    """When each cell of a grid is free of moving obstacles."""

    @property
    def grid(self) -> GridFrame: ...

    def free_intervals(self, cell: tuple[int, int]) -> list[tuple[float, float]]:
        """The cell's safe intervals [start_s, end_s), sorted and disjoint; the last may end
        at inf."""
        ...

    def is_free(self, cells: ArrayLike, t_s: ArrayLike) -> BoolArray:
        """Whether cells (..., 2) of (row, col) are free at times t_s (broadcast)."""
        ...


@runtime_checkable
class SteppedOccupancy(SafeIntervals, Protocol):
    """Safe intervals that come from occupancy in steps: step k covers
    [edges_s[k], edges_s[k+1]) and ``occupied`` (T, rows, cols) says which cells are taken;
    a cell's safe intervals are its free runs from edges_s[0] on, the last one open-ended.
    A planner may read all cells' intervals from these arrays at once."""

    edges_s: FloatArray
    occupied: BoolArray


@dataclass(frozen=True, eq=False)
class TimedPath:
    """Where the robot's centre is when: waypoints (t_k, p_k) in W, linear between them.

    ``times_s`` (N,) increase strictly; a wait is two waypoints at one position. ``cells``
    (N, 2) holds each waypoint's (row, col). The goal is reached at ``arrival_s``; the
    waypoints after it are the dwell (with a moving goal). ``expansions``: the search's work."""

    times_s: FloatArray
    cells: IntArray
    positions_m: FloatArray
    arrival_s: float
    expansions: int = 0

    def __post_init__(self) -> None:
        times = np.array(self.times_s, dtype=float).reshape(-1)
        cells = np.array(self.cells, dtype=np.int64).reshape(-1, 2)
        positions = np.array(self.positions_m, dtype=float).reshape(-1, 2)
        if not len(times) or len(cells) != len(times) or len(positions) != len(times):
            raise ValueError(f"times_s, cells, positions_m: expected N >= 1 waypoints each, "
                             f"got {len(times)}, {len(cells)}, {len(positions)}")
        if not (np.isfinite(times).all() and (np.diff(times) > 0.0).all()):
            raise ValueError("times_s: expected finite, strictly increasing times")
        for array in (times, cells, positions):
            array.flags.writeable = False
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "cells", cells)
        object.__setattr__(self, "positions_m", positions)

    @property
    def start_s(self) -> float:
        return float(self.times_s[0])

    @property
    def end_s(self) -> float:
        return float(self.times_s[-1])

    def position_at(self, t_s: ArrayLike) -> FloatArray:
        """Positions (..., 2) in W at times t_s, linear between waypoints; the first before
        the start, the last after the end (the robot stays)."""
        t = np.asarray(t_s, dtype=float)
        return np.stack([np.interp(t, self.times_s, self.positions_m[:, 0]),
                         np.interp(t, self.times_s, self.positions_m[:, 1])], axis=-1)


@dataclass(frozen=True, eq=False)
class TimedGoal:
    """A goal position in W as a function of time, and how long the robot must stay with it.

    One sample: a fixed goal, at all times. K >= 2 samples (``times_s`` strictly increasing):
    a moving goal, linear between them, existing only over [times_s[0], times_s[-1]]; its
    dwell must be finite. Build with :meth:`fixed`, :meth:`from_samples` or
    :meth:`from_callable`."""

    times_s: FloatArray
    positions_m: FloatArray
    dwell_s: float = math.inf

    def __post_init__(self) -> None:
        times = np.array(self.times_s, dtype=float).reshape(-1)
        positions = np.array(self.positions_m, dtype=float).reshape(-1, 2)
        if not len(times) or len(positions) != len(times):
            raise ValueError(f"times_s, positions_m: expected K >= 1 samples of each, got "
                             f"{len(times)} and {len(positions)}")
        if not (np.isfinite(times).all() and (np.diff(times) > 0.0).all()):
            raise ValueError("times_s: expected finite, strictly increasing times")
        if not np.isfinite(positions).all():
            raise ValueError("positions_m: expected finite positions")
        dwell = float(self.dwell_s)
        if math.isnan(dwell) or dwell < 0.0 or (len(times) > 1 and math.isinf(dwell)):
            raise ValueError(f"dwell_s: expected >= 0 s (finite for a moving goal), got "
                             f"{self.dwell_s!r}")
        for array in (times, positions):
            array.flags.writeable = False
        object.__setattr__(self, "times_s", times)
        object.__setattr__(self, "positions_m", positions)
        object.__setattr__(self, "dwell_s", dwell)

    @classmethod
    def fixed(cls, position_m: ArrayLike, dwell_s: float = math.inf) -> TimedGoal:
        return cls(np.zeros(1), np.asarray(position_m, float).reshape(1, 2), dwell_s)

    @classmethod
    def from_samples(cls, samples: Sequence[tuple[float, ArrayLike]],
                     dwell_s: float) -> TimedGoal:
        """From (t_s, position_m) pairs, e.g. a goal on a car: [(t0, g0), (t1, g0 + u (t1 -
        t0))] for belt velocity u."""
        times = np.array([t for t, _ in samples], dtype=float)
        positions = np.array([np.asarray(p, float).reshape(2) for _, p in samples])
        return cls(times, positions, dwell_s)

    @classmethod
    def from_callable(cls, position_at: Callable[[float], ArrayLike], start_s: float,
                      end_s: float, step_s: float, dwell_s: float) -> TimedGoal:
        """Samples ``position_at`` from ``start_s`` to ``end_s`` every ``step_s`` (and at the
        end); the goal is linear between the samples."""
        if not (step_s > 0.0 and end_s > start_s):
            raise ValueError(f"step_s, end_s: expected step_s > 0 and end_s > start_s, got "
                             f"{step_s!r}, {start_s!r}..{end_s!r}")
        times = np.arange(start_s, end_s, step_s)
        times = np.append(times[times < end_s - 1e-9 * step_s], end_s)
        return cls(times, np.array([np.asarray(position_at(float(t)), float).reshape(2)
                                    for t in times]), dwell_s)

    @property
    def is_fixed(self) -> bool:
        return len(self.times_s) == 1

    @property
    def earliest_s(self) -> float:
        """The first time the goal can be reached."""
        return -math.inf if self.is_fixed else float(self.times_s[0])

    @property
    def latest_s(self) -> float:
        """The last time the goal can be reached: its end less the dwell."""
        return math.inf if self.is_fixed else float(self.times_s[-1]) - self.dwell_s

    @property
    def max_speed_m_s(self) -> float:
        if self.is_fixed:
            return 0.0
        steps = np.diff(self.positions_m, axis=0)
        return float((np.hypot(steps[:, 0], steps[:, 1]) / np.diff(self.times_s)).max())

    def position_at(self, t_s: float) -> FloatArray:
        """The goal at t_s (NaN where it does not exist)."""
        x, y = track_point(self.times_s, self.positions_m, float(t_s))
        return np.array([x, y])

    def cell_at(self, grid: GridFrame, t_s: float) -> tuple[int, int] | None:
        """The cell holding the goal at t_s; None off the grid or outside the goal's times."""
        x, y = track_point(self.times_s, self.positions_m, float(t_s))
        if math.isnan(x):
            return None
        cell = grid.cell_of((x, y))
        return cell if grid.contains(cell) else None

    def follow(self, from_m: ArrayLike, t_s: float) -> tuple[FloatArray, FloatArray]:
        """The robot's waypoints (times (n,), positions (n, 2)) while it dwells with the goal,
        reached from ``from_m`` at t_s: r(tau) = from + g(tau) - g(t_s) at t_s, at the
        goal's samples within the dwell and at its end. A fixed goal: stay put (one waypoint
        for an infinite or zero dwell)."""
        times, xy = follow_track(self.times_s, self.positions_m, self.dwell_s,
                                 *np.asarray(from_m, float), float(t_s))
        return times, xy

    def sweep(self, grid: GridFrame, cell: tuple[int, int],
              t_s: float) -> tuple[IntArray, FloatArray, FloatArray]:
        """The cells (n, 2) the robot's centre sweeps while it dwells with the goal, reached
        at the centre of ``cell`` at t_s, and the windows [enter_s, exit_s] it spends in each
        (cells may lie off the grid: the dwell is then impossible)."""
        i, j, enter, leave = dwell_sweep(self.times_s, self.positions_m, self.dwell_s,
                                         *grid.origin_m, grid.resolution_m, cell[0], cell[1],
                                         float(t_s))
        return np.stack([i, j], axis=-1), enter, leave

    def track_windows(self, grid: GridFrame) -> dict[tuple[int, int], list[tuple[float, float]]]:
        """The cells of the grid that ever hold the goal, each with the windows (start_s,
        end_s) the goal spends in it (the supercover of its track; a fixed goal's cell has
        (-inf, inf))."""
        if self.is_fixed:
            cell = grid.cell_of(self.positions_m[0])
            return {cell: [(-math.inf, math.inf)]} if grid.contains(cell) else {}
        windows: dict[tuple[int, int], list[tuple[float, float]]] = {}
        origin, s = np.asarray(grid.origin_m), grid.resolution_m
        uv = (self.positions_m - origin) / s
        for k in range(len(self.times_s) - 1):
            t0, t1 = self.times_s[k], self.times_s[k + 1]
            rows, cols, enter, leave = segment_sweep(uv[k, 0], uv[k, 1], uv[k + 1, 0],
                                                     uv[k + 1, 1])
            for i, j, a, b in zip(rows.tolist(), cols.tolist(), enter, leave, strict=True):
                if grid.contains((i, j)):
                    windows.setdefault((i, j), []).append((t0 + a * (t1 - t0),
                                                           t0 + b * (t1 - t0)))
        return {cell: _merged(spans) for cell, spans in windows.items()}


class TimedPlanner(Protocol):
    def plan(self, costmap: Costmap, intervals: SafeIntervals, start_m: ArrayLike,
             start_t_s: float, goal: TimedGoal) -> TimedPath:
        """A timed path from the start (at start_t_s) that reaches the goal and dwells with
        it, or a typed PlanningError (StartOccupied, GoalOccupied, OutsideMap, NoTimedPath,
        PlannerTimedOut, GoalUnreachable)."""
        ...


def _merged(spans: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Sorted windows, the overlapping or touching ones joined."""
    out: list[tuple[float, float]] = []
    for a, b in sorted(spans):
        if out and a <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], b))
        else:
            out.append((a, b))
    return out


# ---------------------------------------------------------------------- compiled goal geometry
# The planners' kernels and the methods above share these, so both see the same floats.

@njit(cache=True)
def track_point(times: FloatArray, positions: FloatArray, t: float) -> tuple[float, float]:
    """A goal's position at t: the one sample of a fixed goal, else linear between samples;
    NaN outside [times[0], times[-1]]."""
    if len(times) == 1:
        return positions[0, 0], positions[0, 1]
    if not times[0] <= t <= times[-1]:
        return math.nan, math.nan
    k = min(np.searchsorted(times, t, side="right") - 1, len(times) - 2)
    w = (t - times[k]) / (times[k + 1] - times[k])
    return (positions[k, 0] + w * (positions[k + 1, 0] - positions[k, 0]),
            positions[k, 1] + w * (positions[k + 1, 1] - positions[k, 1]))


@njit(cache=True)
def follow_track(times: FloatArray, positions: FloatArray, dwell: float, x: float, y: float,
                 t: float) -> tuple[FloatArray, FloatArray]:
    """:meth:`TimedGoal.follow`: times (n,) and positions (n, 2)."""
    end = t + dwell
    out_t = [t]
    if len(times) > 1:
        for k in range(len(times)):
            if t < times[k] < end:
                out_t.append(times[k])
    if dwell > 0.0 and end < math.inf:
        out_t.append(end)
    gx, gy = track_point(times, positions, t)
    out = np.empty((len(out_t), 2))
    for k in range(len(out_t)):
        px, py = track_point(times, positions, out_t[k])
        out[k, 0], out[k, 1] = x + (px - gx), y + (py - gy)
    return np.array(out_t), out


@njit(cache=True)
def dwell_sweep(times: FloatArray, positions: FloatArray, dwell: float, x0: float, y0: float,
                cell_m: float, i: int, j: int,
                t: float) -> tuple[IntArray, IntArray, FloatArray, FloatArray]:
    """:meth:`TimedGoal.sweep`: rows, cols, enter_s, exit_s. A fixed goal: the cell itself over
    [t, t + dwell]; a moving one: the supercover of each piece of the followed track."""
    if len(times) == 1 or dwell == 0.0:
        return (np.array([i]), np.array([j]), np.array([t]), np.array([t + dwell]))
    cx, cy = x0 + (j + 0.5) * cell_m, y0 + (i + 0.5) * cell_m
    at, xy = follow_track(times, positions, dwell, cx, cy, t)
    rows, cols, enter, leave = [i], [j], [t], [t]
    for k in range(len(at) - 1):
        ri, rj, a, b = segment_sweep((xy[k, 0] - x0) / cell_m, (xy[k, 1] - y0) / cell_m,
                                     (xy[k + 1, 0] - x0) / cell_m, (xy[k + 1, 1] - y0) / cell_m)
        span = at[k + 1] - at[k]
        for m in range(len(ri)):
            rows.append(ri[m])
            cols.append(rj[m])
            enter.append(at[k] + a[m] * span)
            leave.append(at[k] + b[m] * span)
    return np.array(rows), np.array(cols), np.array(enter), np.array(leave)
