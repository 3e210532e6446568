"""The linear axis of a rail-bound robot: its curvilinear frame and its carriage's speed loop.

The paper's HRC study (Unhelkar et al., "Mobile Robots for Moving-Floor Assembly Lines",
IEEE RAM 2018) compares the freely moving Rob@Work 3 with a robot constrained to a linear
axis. That robot is a carriage riding a straight rail at a fixed heading. Its axis is a
curvilinear frame (s along the rail, r to its left), like a straight lane of a road, from
a = ``start_w`` to b = ``end_w`` in W::

    L = |b - a|,   u = (b - a) / L,   n = (-u_y, u_x)        length, direction, left normal
    p(s, r) = a + s u + r n                                  position_w
    s = (p - a) . u,   r = (p - a) . n                       local_coordinates
    0 <= s <= L                                              travel of the carriage's centre

The carriage keeps the heading theta_c (by default the axis direction), so its pose at s is
(p(s, 0), theta_c).

:class:`RailController` is the robot's software for the carriage motor. The wanted motion is
a body twist in R (as :class:`navstack.tracking.PoseTracker` produces it) or an axis speed;
a twist is projected on the axis::

    u^R = R(-theta_c) u,   v_want = (v_x, v_y) . u^R

and its lateral part ((v_x, v_y) . n^R) and its yaw rate are dropped: the carriage can neither
leave its rail nor turn (the command reports what was dropped). Then, each control cycle of
dt, with the carriage at s (its encoder) and the last command v_prev::

    v_1 = clip(v_want, -v_max, v_max)                        speed limit
    v_2 = clip(v_1, v_prev - a dt, v_prev + a dt)            acceleration limit
    d_+ = L - c - s,   d_- = s - c                           room to the stops before the ends
    v_stop(d) = a dt (sqrt(1/4 + 2 d / (a dt^2)) - 1/2)      for d > 0, else 0
    v = clip(v_2, -v_stop(d_-), v_stop(d_+))                 brake before each end

v_stop inverts D(v) = v^2 / (2 a) + v dt / 2 = d (the braking distance v^2 / 2a of the
continuous law, plus the half cycle that a held command adds). Since D(v) - v dt =
D(v - a dt), commands held for dt and lowered by a dt each cycle stay on v_stop down to the
stop: braking never needs more than a, and a last command below a dt passes the stop by at
most a dt^2 / 8 (6 um at 0.5 m/s^2 and 100 Hz). The end caps come after the acceleration
limit: a carriage too fast for the room left (after a reset, say) brakes harder than a
rather than run into the end. c (``end_clearance_m``) leaves room for the motor's lag and
the encoder's noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, Twist2D, rotate_xy, wrap_scalar


@dataclass(frozen=True)
class RailAxis:
    """A straight rail in W from ``start_w`` to ``end_w`` (m); the carriage's centre travels
    s in [0, length_m] at the fixed heading ``heading_rad`` (W; None: along the axis)."""

    start_w: tuple[float, float]
    end_w: tuple[float, float]
    heading_rad: float | None = None
    name: str = "rail"

    def __post_init__(self) -> None:
        for key in ("start_w", "end_w"):
            point = getattr(self, key)
            if len(point) != 2 or not all(math.isfinite(v) for v in point):
                raise ConfigError(f"rail '{self.name}': {key}: expected a finite point (x, y) "
                                  f"in m, got {point!r}")
            object.__setattr__(self, key, (float(point[0]), float(point[1])))
        if not self.length_m > 0.0:
            raise ConfigError(f"rail '{self.name}': expected end_w != start_w (a rail of "
                              f"length > 0), got both {self.start_w}")
        if self.heading_rad is not None and not math.isfinite(self.heading_rad):
            raise ConfigError(f"rail '{self.name}': heading_rad: expected a finite angle in "
                              f"rad or none, got {self.heading_rad!r}")

    @property
    def length_m(self) -> float:
        return math.hypot(self.end_w[0] - self.start_w[0], self.end_w[1] - self.start_w[1])

    @cached_property
    def direction_w(self) -> tuple[float, float]:
        """u: unit vector from start to end, in W."""
        length = self.length_m
        return ((self.end_w[0] - self.start_w[0]) / length,
                (self.end_w[1] - self.start_w[1]) / length)

    @property
    def normal_w(self) -> tuple[float, float]:
        """n: unit vector to the left of the axis, in W (r > 0 on this side)."""
        ux, uy = self.direction_w
        return -uy, ux

    @property
    def axis_heading_rad(self) -> float:
        """Heading of u in W."""
        ux, uy = self.direction_w
        return math.atan2(uy, ux)

    @property
    def carriage_heading_rad(self) -> float:
        """theta_c: the carriage's fixed heading in W, wrapped to (-pi, pi]."""
        heading = self.axis_heading_rad if self.heading_rad is None else self.heading_rad
        return wrap_scalar(heading)

    @cached_property
    def direction_r(self) -> tuple[float, float]:
        """u^R: the axis direction in the carriage's frame R."""
        return rotate_xy(*self.direction_w, -self.carriage_heading_rad)

    def position_w(self, s_m: float, r_m: float = 0.0) -> FloatArray:
        """p(s, r) in W, shape (2,)."""
        (ax, ay), (ux, uy) = self.start_w, self.direction_w
        return np.array([ax + s_m * ux - r_m * uy, ay + s_m * uy + r_m * ux])

    def local_coordinates(self, point_w: ArrayLike) -> tuple[float, float]:
        """(s, r) in m of a point in W; of points (..., 2), a pair of arrays (...)."""
        (ax, ay), (ux, uy) = self.start_w, self.direction_w
        point = np.asarray(point_w, dtype=float)
        if point.shape == (2,):
            dx, dy = float(point[0]) - ax, float(point[1]) - ay
            return dx * ux + dy * uy, dy * ux - dx * uy
        dx, dy = point[..., 0] - ax, point[..., 1] - ay
        return dx * ux + dy * uy, dy * ux - dx * uy

    def contains_point(self, point_w: ArrayLike, tolerance_m: float) -> bool:
        """Whether a point in W lies on the axis: |r| <= tol and -tol <= s <= L + tol."""
        s, r = self.local_coordinates(point_w)
        return bool(abs(r) <= tolerance_m and -tolerance_m <= s <= self.length_m + tolerance_m)

    def clamp(self, s_m: float) -> float:
        """s clipped to the travel [0, L]."""
        return min(max(float(s_m), 0.0), self.length_m)

    def pose_w(self, s_m: float) -> Pose2D:
        """The carriage's pose in W at s: on the axis, at its fixed heading."""
        (ax, ay), (ux, uy) = self.start_w, self.direction_w
        return Pose2D(ax + s_m * ux, ay + s_m * uy, self.carriage_heading_rad)

    def twist_w(self, speed_m_s: float) -> Twist2D:
        """The carriage's twist in W moving at ``speed_m_s`` along u."""
        ux, uy = self.direction_w
        return Twist2D(speed_m_s * ux, speed_m_s * uy, 0.0)


@dataclass(frozen=True)
class AxisEncoderReading:
    """What the carriage's axis encoder reports: position s along the rail (m) and speed
    along u (m/s)."""

    s_m: float
    speed_m_s: float


@dataclass(frozen=True)
class RailControllerConfig(StrictConfig):
    max_speed_m_s: float = param(1.2, gt=0.0, le=3.0, unit="m/s",  # beyond AMR speeds near people
                                 doc="v_max, as Rob@Work 3's")
    # the free robot's motion is bounded by its planner's braking profile (ElasticBandConfig
    # .max_accel_m_s2) and by the references it tracks (StraightLine.accel_m_s2): both 0.5
    max_accel_m_s2: float = param(0.5, gt=0.0, le=10.0, unit="m/s^2",  # ~1 g
                                  doc="a: acceleration and braking limit, as the free robot's")
    end_clearance_m: float = param(0.005, ge=0.0, le=1.0, unit="m",  # 1 m: a base's length
                                   doc="c: stop this far before each end of the rail")


@dataclass(frozen=True)
class RailCommand:
    """One cycle's command to the carriage motor, and what went into it."""

    speed_m_s: float               # the motor's speed command along u
    wanted_m_s: float              # the wanted axis speed, before the limits
    dropped_lateral_m_s: float     # the wanted speed across the axis (to n^R): dropped
    dropped_yaw_rate_rad_s: float  # the wanted yaw rate: dropped


def stopping_speed(distance_m: float, accel_m_s2: float, dt_s: float) -> float:
    """v_stop(d) of the module's equations: the largest command held for dt that braking at
    ``accel_m_s2``, a dt less each cycle, brings to 0 within ``distance_m`` (0 if d <= 0)."""
    if distance_m <= 0.0:
        return 0.0
    step = accel_m_s2 * dt_s
    return step * (math.sqrt(0.25 + 2.0 * distance_m / (step * dt_s)) - 0.5)


class RailController:
    """The carriage motor's speed command for a wanted twist or axis speed, within the speed
    and acceleration limits and braking before each end of the rail."""

    def __init__(self, axis: RailAxis, config: RailControllerConfig) -> None:
        if 2.0 * config.end_clearance_m >= axis.length_m:
            raise ConfigError(f"end_clearance_m: expected less than half the rail "
                              f"'{axis.name}' ({axis.length_m:g} m), got "
                              f"{config.end_clearance_m:g} m")
        self.axis = axis
        self.config = config
        self._last_m_s = 0.0

    def reset(self, speed_m_s: float = 0.0) -> None:
        """Start from this speed command (the carriage's measured speed)."""
        self._last_m_s = float(speed_m_s)

    def projected(self, twist_r: Twist2D) -> tuple[float, float]:
        """(along, across): the twist's linear part in R on u^R and on n^R, in m/s."""
        ux, uy = self.axis.direction_r
        return twist_r.vx * ux + twist_r.vy * uy, twist_r.vy * ux - twist_r.vx * uy

    def command(self, s_m: float, twist_r: Twist2D, dt_s: float) -> RailCommand:
        """The command for a wanted body twist in R, the carriage at s (its encoder)."""
        along, across = self.projected(twist_r)
        return RailCommand(self._limited(s_m, along, dt_s), along, across, twist_r.omega)

    def command_speed(self, s_m: float, speed_m_s: float, dt_s: float) -> RailCommand:
        """The command for a wanted speed along u, the carriage at s (its encoder)."""
        return RailCommand(self._limited(s_m, speed_m_s, dt_s), speed_m_s, 0.0, 0.0)

    def _limited(self, s_m: float, wanted_m_s: float, dt_s: float) -> float:
        """v of the module's equations; remembered as the next cycle's v_prev."""
        c, length = self.config, self.axis.length_m
        if not (dt_s > 0.0 and math.isfinite(dt_s)):
            raise ValueError(f"dt_s: expected a control period > 0 in s, got {dt_s!r}")
        if not (math.isfinite(s_m) and math.isfinite(wanted_m_s)):
            raise ValueError(f"rail command: expected a finite position and wanted speed, got "
                             f"s = {s_m!r} m, {wanted_m_s!r} m/s")
        speed = min(max(wanted_m_s, -c.max_speed_m_s), c.max_speed_m_s)
        step = c.max_accel_m_s2 * dt_s
        speed = min(max(speed, self._last_m_s - step), self._last_m_s + step)
        forward = stopping_speed(length - c.end_clearance_m - s_m, c.max_accel_m_s2, dt_s)
        backward = stopping_speed(s_m - c.end_clearance_m, c.max_accel_m_s2, dt_s)
        speed = min(max(speed, -backward), forward)
        self._last_m_s = speed
        return speed
