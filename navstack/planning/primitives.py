"""Motion primitives for timed planning on a grid, and the cells a straight motion sweeps.

A primitive moves the robot's centre from the centre of a cell (i, j) to the centre of
(i + di, j + dj) along the straight segment between them, at a constant speed::

    L = s sqrt(di^2 + dj^2),        D = n dt,   n = ceil(L / (v_max dt)),   v = L / D <= v_max

with s the cell size, v_max ``max_speed_m_s`` and dt the planner's time step: the duration is
rounded up to whole steps, so the move is at most v_max (a time step of 0.01 s loses under 3 %
on a 0.1 m diagonal). Speed changes at the cell centres are instantaneous in the plan; the
accelerations are left to the tracker, so v_max should sit below the base's top speed by the
margin its tracker needs.

The swept cells of a primitive are its *supercover*: every cell whose closed square the segment
meets, each with the time window [t_enter, t_exit] (s after departure) the centre spends in it
at the constant speed. A segment through a corner of the grid touches the two cells beside the
corner for an instant, [t, t]: they are swept too, so a diagonal never slips between two
occupied cells (the rule A* keeps for static obstacles). A motion departing at t_d is then valid
exactly when every swept cell is free over [t_d + t_enter, t_d + t_exit] and none is lethal:
the check covers the edge, not only its end cells, and two agents swapping cells collide in one
of them.

Moves: a free (holonomic) base may move to every offset within ``reach_cells`` (Chebyshev) whose
components are coprime: reach 1 is 8-connected, 2 adds the knight moves (16), 3 gives 32. A
longer offset that is a multiple of a shorter one is the same line, done in shorter moves. A
rail robot moves only along its rail: the offsets parallel to the rail's axis u in W (an axis
along x gives (0, +-1)), so from a cell on the rail it stays on that line of cells.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError

# events closer than this (fraction of a segment) are one corner of the grid
_CORNER_TOLERANCE = 1e-12


@dataclass(frozen=True)
class MotionConfig(StrictConfig):
    """The robot model the primitives are made from."""

    max_speed_m_s: float = param(1.0, gt=0.0, le=3.0, unit="m/s",
                                 doc="v_max, the speed of every move (<= 3 m/s: an AMR among "
                                     "people, as SwerveGeometry)")
    base: str = param("free", choices=("free", "rail"),
                      doc="a free (holonomic) base, or a robot on a rail along rail_axis")
    reach_cells: int = param(2, ge=1, le=4, doc="longest move, in cells (Chebyshev): 1 is "
                             "8-connected, 2 is 16 (<= 4: 64 moves, each checked per expansion)")
    rail_axis: tuple[float, float] = param((1.0, 0.0), ge=-1.0, le=1.0,
                                           doc="unit vector (x, y) in W along the rail")

    def validate(self) -> None:
        norm = math.hypot(*self.rail_axis)
        if abs(norm - 1.0) > 1e-6:
            raise ConfigError(f"rail_axis: expected a unit vector, got norm {norm:g}")


@dataclass(frozen=True)
class SweptCell:
    """A cell (di, dj) relative to the departure cell, and when the centre is in it: over
    [enter_s, exit_s] after the departure (enter_s == exit_s: touched at a corner)."""

    di: int
    dj: int
    enter_s: float
    exit_s: float


@dataclass(frozen=True)
class MotionPrimitive:
    """A straight move by (di, dj) cells in ``steps`` time steps (``duration_s``), and the
    cells it sweeps, in the order the centre meets them (departure cell first, arrival last)."""

    di: int
    dj: int
    steps: int
    duration_s: float
    swept: tuple[SweptCell, ...]

    @property
    def length_cells(self) -> float:
        return math.hypot(self.di, self.dj)


def free_base_primitives(resolution_m: float, max_speed_m_s: float, time_step_s: float,
                         reach_cells: int = 2) -> tuple[MotionPrimitive, ...]:
    """Every move to an offset within ``reach_cells`` with coprime components."""
    offsets = [(di, dj) for di in range(-reach_cells, reach_cells + 1)
               for dj in range(-reach_cells, reach_cells + 1)
               if (di, dj) != (0, 0) and math.gcd(di, dj) == 1]
    return tuple(_primitive(di, dj, resolution_m, max_speed_m_s, time_step_s)
                 for di, dj in offsets)


def rail_primitives(axis: tuple[float, float], resolution_m: float, max_speed_m_s: float,
                    time_step_s: float, reach_cells: int = 2) -> tuple[MotionPrimitive, ...]:
    """The moves along a rail with unit axis (x, y) in W: the coprime offsets within reach whose
    displacement (dj s, di s) is parallel to it. ValueError if none is (an axis at an angle no
    line of cells within reach follows)."""
    ux, uy = axis
    moves = tuple(p for p in free_base_primitives(resolution_m, max_speed_m_s, time_step_s,
                                                  reach_cells)
                  if abs(p.dj * uy - p.di * ux) <= 1e-9 * p.length_cells)
    if not moves:
        raise ValueError(f"axis: no move within {reach_cells} cells is parallel to {axis}")
    return moves


@functools.lru_cache(maxsize=32)
def make_primitives(config: MotionConfig, resolution_m: float,
                    time_step_s: float) -> tuple[MotionPrimitive, ...]:
    """The primitives of the configured base on a grid of ``resolution_m`` cells (cached)."""
    if config.base == "rail":
        return rail_primitives(config.rail_axis, resolution_m, config.max_speed_m_s,
                               time_step_s, config.reach_cells)
    return free_base_primitives(resolution_m, config.max_speed_m_s, time_step_s,
                                config.reach_cells)


def _primitive(di: int, dj: int, resolution_m: float, max_speed_m_s: float,
               time_step_s: float) -> MotionPrimitive:
    length_m = resolution_m * math.hypot(di, dj)
    steps = max(1, math.ceil(length_m / (max_speed_m_s * time_step_s) - 1e-9))
    duration_s = steps * time_step_s
    rows, cols, enter, leave = segment_sweep(0.5, 0.5, 0.5 + dj, 0.5 + di)
    swept = tuple(SweptCell(int(i), int(j), float(a) * duration_s, float(b) * duration_s)
                  for i, j, a, b in zip(rows, cols, enter, leave, strict=True))
    return MotionPrimitive(di, dj, steps, duration_s, swept)


@njit(cache=True)
def segment_sweep(u0: float, v0: float, u1: float,
                  v1: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The supercover of the segment from (u0, v0) to (u1, v1) in cell units (u = column
    coordinate, v = row coordinate: cell (i, j) is [j, j+1) x [i, i+1)): the cells (rows,
    columns) whose closed squares it meets, in order, and the fractions [enter, exit] of the
    segment spent in each. The segment crosses the column lines at the fractions
    (n - u0) / (u1 - u0) and the row lines at (n - v0) / (v1 - v0); a column and a row crossing
    at the same fraction (within 1e-12) is a corner, whose two side cells are touched over the
    pair's span. A segment along a grid line sweeps the cells on both sides of it."""
    du, dv = u1 - u0, v1 - v0
    cross_u = _crossings(u0, u1)
    cross_v = _crossings(v0, v1)
    step_j = 1 if du > 0.0 else -1
    step_i = 1 if dv > 0.0 else -1
    i, j = math.floor(v0), math.floor(u0)
    rows, cols, enter, leave = [i], [j], [0.0], [0.0]
    a = b = 0
    while a < len(cross_u) or b < len(cross_v):
        tu = cross_u[a] if a < len(cross_u) else math.inf
        tv = cross_v[b] if b < len(cross_v) else math.inf
        if abs(tu - tv) <= _CORNER_TOLERANCE:            # through a corner
            low, high = min(tu, tv), max(tu, tv)
            leave[-1] = high
            for side_i, side_j in ((i + step_i, j), (i, j + step_j)):
                rows.append(side_i)
                cols.append(side_j)
                enter.append(low)
                leave.append(high)
            i, j = i + step_i, j + step_j
            a, b, now = a + 1, b + 1, low
        elif tu < tv:
            leave[-1] = tu
            j, a, now = j + step_j, a + 1, tu
        else:
            leave[-1] = tv
            i, b, now = i + step_i, b + 1, tv
        rows.append(i)
        cols.append(j)
        enter.append(now)
        leave.append(now)
    leave[-1] = 1.0
    n = len(rows)
    # along a grid line the closed squares on the other side meet the segment too
    along_u = du == 0.0 and u0 == math.floor(u0)
    along_v = dv == 0.0 and v0 == math.floor(v0)
    extra = n if along_u or along_v else 0
    out_i, out_j = np.empty(n + extra, np.int64), np.empty(n + extra, np.int64)
    out_a, out_b = np.empty(n + extra), np.empty(n + extra)
    for k in range(n):
        out_i[k], out_j[k], out_a[k], out_b[k] = rows[k], cols[k], enter[k], leave[k]
        if extra:
            out_i[n + k] = rows[k] - 1 if along_v else rows[k]
            out_j[n + k] = cols[k] - 1 if along_u else cols[k]
            out_a[n + k], out_b[n + k] = enter[k], leave[k]
    return out_i, out_j, out_a, out_b


@njit(cache=True)
def _crossings(x0: float, x1: float) -> list[float]:
    """The fractions of the way from x0 to x1 at which it crosses an integer: from cell
    floor(x0) into the next one (moving up) or the one below (moving down, a start on the
    integer itself crossing at 0)."""
    out = [0.0 for _ in range(0)]
    if x1 > x0:
        n = math.floor(x0) + 1
        while n <= x1:
            out.append((n - x0) / (x1 - x0))
            n += 1
    elif x1 < x0:
        n = math.floor(x0)
        while n >= x1:
            out.append((x0 - n) / (x0 - x1))
            n -= 1
    return out
