"""The floor: static regions and straight conveyor belts (the paper's Fig. 2).

A belt is a strip between two boundary lines, alpha_b and beta_b. Its frame B sits on alpha_b
with x along the direction of travel and y towards beta_b, so the belt occupies
``0 <= y_B <= width``. The belt speed is a signed function of time (a negative speed runs the
belt the other way) given by a :class:`SpeedSchedule`: constant, off, the off-to-on ramp of
Fig. 6a, unscheduled stops and restarts.

The surface velocity at a point p (in W, m/s) is::

    v_surf(p, t) = s_b(t) * u_b   if p lies on belt b      (u_b: unit direction of travel)
                 = 0              on the static floor

The simulator holds the true surface; the robot holds an estimate of the same type, updated by
sensing. The laws for one point, one contact-patch segment and one speed profile are written
once, as compiled kernels (numba): the world's substep kernel calls them compiled, on the belts
as :class:`BeltArrays`; the methods here run their Python source in the interpreter (for one
point or segment from Python a compiled call costs more than it saves).

Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines", IEEE RAM 2018.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cached_property
from typing import NamedTuple

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D

STOP_RAMP_S = 0.5     # s, an unscheduled stop: the belt's ramp from speed to rest


@dataclass(frozen=True)
class SpeedChange:
    """From ``t_s`` the belt speed changes linearly to ``speed_m_s`` over ``ramp_s``."""

    t_s: float
    speed_m_s: float
    ramp_s: float = 0.0


@dataclass(frozen=True)
class SpeedSchedule:
    """Belt speed over time: an initial speed and a sequence of linear speed changes."""

    initial_speed_m_s: float = 0.0
    changes: tuple[SpeedChange, ...] = ()

    def __post_init__(self) -> None:
        values = [self.initial_speed_m_s] + [c for ch in self.changes for c in
                                             (ch.t_s, ch.speed_m_s, ch.ramp_s)]
        if not all(math.isfinite(v) for v in values):
            raise ConfigError("belt speed schedule: expected finite numbers")
        for earlier, later in zip(self.changes, self.changes[1:], strict=False):
            if later.t_s < earlier.t_s + earlier.ramp_s:
                raise ConfigError(f"belt speed schedule: change at {later.t_s:g} s starts before "
                                  f"the ramp of the change at {earlier.t_s:g} s has ended")
        if any(ch.ramp_s < 0 for ch in self.changes):
            raise ConfigError("belt speed schedule: expected ramp_s >= 0")

    @classmethod
    def constant(cls, speed_m_s: float) -> SpeedSchedule:
        return cls(speed_m_s)

    @classmethod
    def ramp_on(cls, speed_m_s: float, at_s: float = 0.0, ramp_s: float = 3.0) -> SpeedSchedule:
        """Off, then the off-to-on ramp of Fig. 6a from ``at_s`` (already running if ramp_s = 0
        and at_s = 0)."""
        if at_s <= 0.0 and ramp_s <= 0.0:
            return cls(speed_m_s)
        return cls(0.0, (SpeedChange(at_s, speed_m_s, ramp_s),))

    @classmethod
    def stop(cls, speed_m_s: float, stop_at_s: float,
             stop_ramp_s: float = STOP_RAMP_S) -> SpeedSchedule:
        """Running, then an unscheduled stop at ``stop_at_s`` that lasts."""
        return cls(speed_m_s, (SpeedChange(stop_at_s, 0.0, stop_ramp_s),))

    @classmethod
    def stop_and_restart(cls, speed_m_s: float, stop_at_s: float, restart_at_s: float,
                         stop_ramp_s: float = STOP_RAMP_S,
                         start_ramp_s: float = 3.0) -> SpeedSchedule:
        """Running, an unscheduled stop at ``stop_at_s``, the off-to-on ramp at ``restart_at_s``."""
        return cls(speed_m_s, (SpeedChange(stop_at_s, 0.0, stop_ramp_s),
                               SpeedChange(restart_at_s, speed_m_s, start_ramp_s)))

    @cached_property
    def _knots(self) -> tuple[tuple[float, float], ...]:
        """(t, speed) corners of the piecewise-linear profile, in time order."""
        knots, speed = [], self.initial_speed_m_s
        for change in self.changes:
            knots += [(change.t_s, speed), (change.t_s + change.ramp_s, change.speed_m_s)]
            speed = change.speed_m_s
        return tuple(knots)

    def speed_at(self, t_s: float) -> float:
        """Signed belt speed in m/s along the direction of travel at time t_s
        (:func:`speed_on_profile` of the knots)."""
        if not self.changes:
            return self.initial_speed_m_s
        return _speed_on_profile_py(self._knots, self.initial_speed_m_s, t_s)

    def distance_at(self, t_s: float) -> float:
        """Signed distance (m) the belt has travelled from t = 0 to t_s: the exact integral."""
        inner = [(t, v) for t, v in self._knots if 0.0 < t <= t_s]
        points = [(0.0, self.speed_at(0.0)), *inner, (t_s, self.speed_at(t_s))]
        return sum(0.5 * (va + vb) * (tb - ta)
                   for (ta, va), (tb, vb) in itertools.pairwise(points))

    def reversed(self) -> SpeedSchedule:
        """The same schedule with the belt running the other way."""
        return SpeedSchedule(-self.initial_speed_m_s, tuple(
            SpeedChange(c.t_s, -c.speed_m_s, c.ramp_s) for c in self.changes))


@njit(cache=True)
def speed_on_profile(knots: FloatArray | Sequence[tuple[float, float]],
                     initial_speed_m_s: float, t_s: float) -> float:
    """The piecewise-linear speed profile through the knots (t_i, v_i), rows of ``knots``, at
    t_s.

    The pieces [t_i, t_i+1) are disjoint and in time order, so the one holding t_s starts at
    the last knot at or before t_s (a bisection: it runs for every belt at every physics
    substep); before the first knot the speed is the initial one, from the last on the final
    one; inside a piece ``v_i + (v_i+1 - v_i) (t_s - t_i) / (t_i+1 - t_i)``.
    """
    count = len(knots)
    if count == 0 or t_s < knots[0][0]:
        return initial_speed_m_s
    lo, hi = 0, count                      # bisect_right: the first knot after t_s
    while lo < hi:
        mid = (lo + hi) // 2
        if t_s < knots[mid][0]:
            hi = mid
        else:
            lo = mid + 1
    i = lo - 1                             # >= 0 here
    if i + 1 == count:
        return knots[count - 1][1]
    t0, v0, t1, v1 = knots[i][0], knots[i][1], knots[i + 1][0], knots[i + 1][1]
    return v0 + (v1 - v0) * (t_s - t0) / (t1 - t0)


@dataclass(frozen=True)
class Belt:
    """A straight conveyor belt: frame B on edge alpha_b, width to beta_b, extent along x_B."""

    frame_w: Pose2D
    width_m: float
    speed: SpeedSchedule = SpeedSchedule()
    start_m: float = -math.inf
    end_m: float = math.inf
    name: str = "belt"

    def __post_init__(self) -> None:
        if not (math.isfinite(self.width_m) and self.width_m > 0):
            raise ConfigError(f"belt '{self.name}': width_m: expected a number > 0 in m, "
                              f"got {self.width_m!r}")
        if not self.start_m < self.end_m:
            raise ConfigError(f"belt '{self.name}': expected start_m < end_m")

    @cached_property
    def direction_w(self) -> FloatArray:
        """Unit vector of the direction of travel (x_B) in W."""
        return np.array([math.cos(self.frame_w.theta), math.sin(self.frame_w.theta)])

    def to_belt_frame(self, points_w: ArrayLike) -> FloatArray:
        """Points (..., 2) from W into B."""
        return self.frame_w.inverse_transform(points_w)

    def contains(self, points_w: ArrayLike) -> np.ndarray:
        """Boolean array (...): which points lie on this belt."""
        points = np.asarray(points_w, dtype=float)
        c, s = self.direction_w
        dx = points[..., 0] - self.frame_w.x
        dy = points[..., 1] - self.frame_w.y
        x, y = c * dx + s * dy, c * dy - s * dx
        return (y >= 0.0) & (y <= self.width_m) & (x >= self.start_m) & (x <= self.end_m)

    def fraction_of_segments_on(self, centers_w: ArrayLike, directions_w: ArrayLike,
                                length_m: float) -> FloatArray:
        """:meth:`fraction_of_segment_on` of every segment (centres (..., 2)): shape (...)."""
        centers = np.asarray(centers_w, dtype=float)
        directions = np.broadcast_to(np.asarray(directions_w, dtype=float), centers.shape)
        fractions = [self.fraction_of_segment_on(c, d, length_m) for c, d
                     in zip(centers.reshape(-1, 2).tolist(), directions.reshape(-1, 2).tolist(),
                            strict=True)]
        return np.array(fractions).reshape(centers.shape[:-1])

    def fraction_of_segment_on(self, center_w: Sequence[float], direction_w: Sequence[float],
                               length_m: float) -> float:
        """Exact fraction (0-1) of a segment of ``length_m`` (> 0) that lies on this belt.

        Along the segment p(s) = c + s d, s in [-L/2, L/2], each belt-frame coordinate is linear
        in s, so the part on the belt is an interval: the intersection of
        ``0 <= y_B(s) <= width``, ``start <= x_B(s) <= end`` and the segment itself
        (:func:`fraction_on_strip`).
        """
        return _fraction_on_strip_py(self._strip_floats, center_w[0], center_w[1],
                                     direction_w[0], direction_w[1], length_m)

    def x_b_m(self, x_w: float, y_w: float) -> float:
        """How far along the belt (x_B, m) a point in W lies, in plain floats."""
        cos, sin = self._cos_sin
        return (x_w - self.frame_w.x) * cos + (y_w - self.frame_w.y) * sin

    def contains_point(self, x_w: float, y_w: float) -> bool:
        """:meth:`contains` of one point in plain floats (:func:`point_on_strip`)."""
        return _point_on_strip_py(self._strip_floats, x_w, y_w)

    @cached_property
    def _cos_sin(self) -> tuple[float, float]:
        """direction_w as floats: (cos theta, sin theta) of B in W."""
        return float(self.direction_w[0]), float(self.direction_w[1])

    @cached_property
    def _strip_floats(self) -> tuple[float, float, float, float, float, float, float]:
        """x, y of B in W, (cos, sin) of -theta (the rotation of ``to_belt_frame``), and
        width, start and end of the strip: what :func:`fraction_on_strip` reads."""
        return _strip_of(self)

    def velocity_w(self, t_s: float) -> FloatArray:
        """Velocity of the belt surface in W, m/s."""
        return self.speed.speed_at(t_s) * self.direction_w

    def edge_lines_w(self) -> tuple[tuple[FloatArray, FloatArray], tuple[FloatArray, FloatArray]]:
        """(point, unit direction) in W of the boundary lines alpha_b and beta_b."""
        alpha = (self.frame_w.position, self.direction_w)
        beta = (self.frame_w.transform([0.0, self.width_m]), self.direction_w)
        return alpha, beta


# The strip kernels read a belt's ``Belt._strip_floats`` as ``strip`` (a tuple, or a row of
# ``BeltArrays.strips``): x, y of B in W, (cos, sin) of -theta (W into B), width, start, end.

@njit(cache=True)
def fraction_on_strip(strip: Sequence[float], x_w: float, y_w: float, dx_w: float,
                      dy_w: float, length_m: float) -> float:
    """:meth:`Belt.fraction_of_segment_on` of the segment centred at (x_w, y_w) along
    (dx_w, dy_w), on the strip."""
    origin_x, origin_y, c, s, width, start, end = strip[:7]  # c, s: -theta, W into B
    x, y = x_w - origin_x, y_w - origin_y
    x_b, y_b, dx_b, dy_b = c * x - s * y, s * x + c * y, c * dx_w - s * dy_w, s * dx_w + c * dy_w
    half = 0.5 * length_m
    # most patches lie well inside or well outside the belt: 1 or 0 without the intervals
    reach_x, reach_y = half * abs(dx_b) + 1e-9, half * abs(dy_b) + 1e-9
    if reach_y < y_b < width - reach_y and start + reach_x < x_b < end - reach_x:
        return 1.0
    if (y_b < -reach_y or y_b > width + reach_y
            or x_b < start - reach_x or x_b > end + reach_x):
        return 0.0
    # the part on the belt: s in [-L/2, L/2] with low <= a0 + s da <= high for each of y_B, x_B
    lo, hi = -half, half
    for a0, da, low, high in ((y_b, dy_b, 0.0, width), (x_b, dx_b, start, end)):
        if abs(da) > 1e-12:
            s1, s2 = (low - a0) / da, (high - a0) / da
            lo, hi = max(lo, min(s1, s2)), min(hi, max(s1, s2))
        elif not low <= a0 <= high:
            return 0.0
    return min(max(hi - lo, 0.0), length_m) / length_m


@njit(cache=True)
def point_on_strip(strip: Sequence[float], x_w: float, y_w: float) -> bool:
    """:meth:`Belt.contains_point`: the point in B lies in ``0 <= y_B <= width``,
    ``start <= x_B <= end``."""
    origin_x, origin_y, c, s, width, start, end = strip[:7]
    x, y = x_w - origin_x, y_w - origin_y
    x_b, y_b = c * x - s * y, s * x + c * y
    return 0.0 <= y_b <= width and start <= x_b <= end


# The kernels' own Python source (numba's ``py_func``), which the methods here run in the
# interpreter (see the module docstring).
_speed_on_profile_py = speed_on_profile.py_func
_fraction_on_strip_py = fraction_on_strip.py_func
_point_on_strip_py = point_on_strip.py_func


class BeltArrays(NamedTuple):
    """A surface's belts as arrays, for compiled kernels: row b is ``Surface.belts[b]``.

    ``strips`` (n, 10): ``Belt._strip_floats``, then the direction of travel (cos, sin) of
    theta in W and the schedule's initial speed. ``knots`` (n, K, 2): the schedule's knots
    (``SpeedSchedule._knots``), each row padded to K with knots (inf, final speed v_f),
    which change nothing in :func:`speed_on_profile` at finite t: after the last knot the
    piece to a padding knot gives ``v_f + (v_f - v_f)(t - t_last) / inf = v_f``.
    """

    strips: FloatArray
    knots: FloatArray


@njit(cache=True)
def belt_velocities(strips: FloatArray, knots: FloatArray, t_s: float) -> FloatArray:
    """Each belt's surface velocity in W at t_s (``Belt.velocity_w``), shape (n, 2), from the
    :class:`BeltArrays`."""
    velocities = np.empty((strips.shape[0], 2))
    for b in range(strips.shape[0]):
        speed = speed_on_profile(knots[b], strips[b, 9], t_s)
        velocities[b, 0] = speed * strips[b, 7]
        velocities[b, 1] = speed * strips[b, 8]
    return velocities


@njit(cache=True)
def segment_velocity(strips: FloatArray, velocities: FloatArray, x_w: float, y_w: float,
                     dx_w: float, dy_w: float, length_m: float) -> tuple[float, float]:
    """:meth:`Surface.mean_velocities_along` of one segment, from ``BeltArrays.strips`` and
    :func:`belt_velocities`: the sum over the belts of fraction on the belt times its
    velocity; with ``length_m <= 0``, the velocity of the first belt holding the centre."""
    if length_m <= 0.0:
        for b in range(strips.shape[0]):
            if point_on_strip(strips[b], x_w, y_w):
                return velocities[b, 0], velocities[b, 1]
        return 0.0, 0.0
    vx = vy = 0.0
    for b in range(strips.shape[0]):
        fraction = fraction_on_strip(strips[b], x_w, y_w, dx_w, dy_w, length_m)
        vx += fraction * velocities[b, 0]
        vy += fraction * velocities[b, 1]
    return vx, vy


@dataclass(frozen=True)
class Surface:
    """A floor of static regions and conveyor belts (belts must not overlap)."""

    belts: tuple[Belt, ...] = ()

    def belt_index_at(self, points_w: ArrayLike) -> np.ndarray:
        """Index of the belt under each point (...), -1 on the static floor."""
        points = np.asarray(points_w, dtype=float)
        index = np.full(points.shape[:-1], -1, dtype=int)
        for i, belt in enumerate(self.belts):
            index[belt.contains(points) & (index < 0)] = i
        return index

    def belt_at(self, point_w: ArrayLike) -> Belt | None:
        i = int(self.belt_index_at(np.asarray(point_w, dtype=float)[None])[0])
        return self.belts[i] if i >= 0 else None

    def on_belt(self, points_w: ArrayLike) -> np.ndarray:
        return self.belt_index_at(points_w) >= 0

    def velocity_at(self, points_w: ArrayLike, t_s: float) -> FloatArray:
        """Surface velocity in W (m/s) at points (..., 2): shape (..., 2)."""
        points = np.asarray(points_w, dtype=float)
        velocity = np.zeros(points.shape)
        index = self.belt_index_at(points)
        for i, belt in enumerate(self.belts):
            velocity[index == i] = belt.velocity_w(t_s)
        return velocity

    def mean_velocity_along(self, centers_w: ArrayLike, directions_w: ArrayLike,
                            length_m: float, t_s: float) -> FloatArray:
        """Mean surface velocity over segments (a tyre's contact patch) centred at ``centers_w``.

        ``directions_w`` (N, 2) are unit vectors along each segment. The fraction of a segment
        on a belt is computed exactly, so the floor velocity under a tyre changes continuously
        as its patch crosses an edge. With ``length_m = 0`` this is the velocity at the centres.
        """
        centers = np.asarray(centers_w, dtype=float)
        if length_m <= 0.0:
            return self.velocity_at(centers, t_s)
        directions = np.broadcast_to(np.asarray(directions_w, dtype=float), centers.shape)
        velocities = self.mean_velocities_along(centers.reshape(-1, 2).tolist(),
                                                directions.reshape(-1, 2).tolist(), length_m, t_s)
        return np.array(velocities).reshape(centers.shape)

    def mean_velocities_along(self, centers_w: Sequence[Sequence[float]],
                              directions_w: Sequence[Sequence[float]], length_m: float,
                              t_s: float) -> list[tuple[float, float]]:
        """:meth:`mean_velocity_along` in plain floats, (x, y) per segment: for inner loops
        over a handful of points (four tyres, every physics substep)."""
        if length_m <= 0.0:
            return self.velocities_at(centers_w, t_s)
        belts = self._strip_velocities(t_s)
        velocities = []
        for (x, y), (dx, dy) in zip(centers_w, directions_w, strict=True):
            vx = vy = 0.0
            for strip, belt_vx, belt_vy in belts:
                fraction = _fraction_on_strip_py(strip, x, y, dx, dy, length_m)
                vx += fraction * belt_vx
                vy += fraction * belt_vy
            velocities.append((vx, vy))
        return velocities

    def velocities_at(self, points_w: Sequence[Sequence[float]],
                      t_s: float) -> list[tuple[float, float]]:
        """:meth:`velocity_at` of a few points in plain floats, (x, y) per point."""
        belts = [(belt.contains_point, vx, vy) for belt, vx, vy in self._belt_velocities(t_s)]
        velocities = []
        for x, y in points_w:
            velocity = (0.0, 0.0)
            for contains_point, vx, vy in belts:
                if contains_point(x, y):
                    velocity = (vx, vy)
                    break
            velocities.append(velocity)
        return velocities

    def _belt_velocities(self, t_s: float) -> list[tuple[Belt, float, float]]:
        """Each belt with its surface velocity in W (``Belt.velocity_w``) as floats."""
        velocities = []
        for belt in self.belts:
            speed = belt.speed.speed_at(t_s)
            c, s = belt._cos_sin
            velocities.append((belt, speed * c, speed * s))
        return velocities

    def _strip_velocities(self, t_s: float) -> list[tuple[tuple[float, ...], float, float]]:
        """:meth:`_belt_velocities` with each belt's ``_strip_floats`` in place of the belt
        (from the belts at each call: the robot's estimate is a new Surface every cycle)."""
        return [(belt._strip_floats, vx, vy) for belt, vx, vy in self._belt_velocities(t_s)]

    @cached_property
    def belt_arrays(self) -> BeltArrays:
        """The belts as :class:`BeltArrays` (for the compiled kernels: the world's substep, and
        the controller's and odometry's cycles on the robot's estimate, a new Surface each
        cycle: hence plain floats here, not the belts' cached properties)."""
        rows, knot_rows = [], []
        for belt in self.belts:
            theta, schedule = belt.frame_w.theta, belt.speed
            rows.append((*_strip_of(belt), math.cos(theta), math.sin(theta),
                         schedule.initial_speed_m_s))
            knot_rows.append(schedule._knots)
        count = max(map(len, knot_rows), default=0)
        strips = np.array(rows, dtype=float).reshape(-1, 10)
        if count == 0:
            return BeltArrays(strips, np.empty((len(rows), 0, 2)))
        padded = [[*knots, *[(math.inf, knots[-1][1] if knots else row[9])] * (count - len(knots))]
                  for knots, row in zip(knot_rows, rows, strict=True)]
        return BeltArrays(strips, np.array(padded, dtype=float).reshape(len(rows), count, 2))


def _strip_of(belt: Belt) -> tuple[float, float, float, float, float, float, float]:
    """``Belt._strip_floats``: x, y of B in W, (cos, sin) of -theta (the rotation of
    ``to_belt_frame``), and width, start and end of the strip."""
    f = belt.frame_w
    return (float(f.x), float(f.y), math.cos(-f.theta), math.sin(-f.theta),
            float(belt.width_m), float(belt.start_m), float(belt.end_m))
