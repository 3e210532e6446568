"""Trajectory tracking with pose feedback for a holonomic base.

A reference gives the desired pose p_d(t) and velocity v_d(t) in W. The command is the
feed-forward velocity plus a proportional correction of the pose error, expressed in R::

    v^W     = v_d + k_p (p_d - p),         omega = omega_d + k_theta wrap(theta_d - theta)
    v^R     = R(theta)^T v^W

saturated at the robot's speed limits. The pose p comes from whatever localizes the robot:
ground truth, wheel odometry (which cannot see the belt) or, later, the EKF.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

import numpy as np

from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import Pose2D, Twist2D, norm_xy, wrap_angle


class Reference(Protocol):
    """Desired pose and velocity (both in W) over time."""

    @property
    def duration_s(self) -> float: ...

    def sample(self, t_s: float) -> tuple[Pose2D, Twist2D]: ...


@dataclass(frozen=True)
class HoldPose:
    """Stand still at ``pose_w``."""

    pose_w: Pose2D
    duration_s: float = math.inf

    def sample(self, t_s: float) -> tuple[Pose2D, Twist2D]:
        return self.pose_w, Twist2D()


@dataclass(frozen=True)
class StraightLine:
    """Drive from ``start_w`` to ``goal_xy_m`` at a fixed heading, trapezoidal speed profile.

    The motion starts at ``t_start_s``; before it and after arrival the reference holds
    (a line of zero length holds the start).
    """

    start_w: Pose2D
    goal_xy_m: tuple[float, float]
    speed_m_s: float
    accel_m_s2: float = 0.5
    t_start_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("speed_m_s", "accel_m_s2"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0.0):
                raise ConfigError(f"straight line: {name}: expected a number > 0, got {value!r}")

    @property
    def length_m(self) -> float:
        return math.hypot(self.goal_xy_m[0] - self.start_w.x, self.goal_xy_m[1] - self.start_w.y)

    @property
    def direction_w(self) -> np.ndarray:
        d = np.array(self.goal_xy_m) - self.start_w.position
        return d / self.length_m if self.length_m > 0.0 else np.zeros(2)

    @property
    def _ramp(self) -> tuple[float, float]:
        """(peak speed m/s, ramp time s), a triangle when the line is too short to cruise."""
        peak = min(self.speed_m_s, math.sqrt(self.accel_m_s2 * self.length_m))
        return peak, peak / self.accel_m_s2

    @property
    def duration_s(self) -> float:
        peak, t_ramp = self._ramp
        if peak == 0.0:
            return self.t_start_s
        return self.t_start_s + 2 * t_ramp + (self.length_m - peak * t_ramp) / peak

    def _progress(self, tau: float) -> tuple[float, float]:
        """Distance (m) and speed (m/s) along the line, tau s after the start."""
        peak, t_ramp = self._ramp
        t_total = self.duration_s - self.t_start_s
        if tau <= 0.0:
            return 0.0, 0.0
        if tau >= t_total:
            return self.length_m, 0.0
        if tau < t_ramp:
            return 0.5 * self.accel_m_s2 * tau**2, self.accel_m_s2 * tau
        if tau > t_total - t_ramp:
            left = t_total - tau
            return self.length_m - 0.5 * self.accel_m_s2 * left**2, self.accel_m_s2 * left
        return 0.5 * peak * t_ramp + peak * (tau - t_ramp), peak

    def sample(self, t_s: float) -> tuple[Pose2D, Twist2D]:
        s, v = self._progress(t_s - self.t_start_s)
        x, y = self.start_w.position + s * self.direction_w
        vx, vy = v * self.direction_w
        return Pose2D(float(x), float(y), self.start_w.theta), Twist2D(float(vx), float(vy), 0.0)


@dataclass(frozen=True)
class TrackerConfig(StrictConfig):
    position_gain_1_s: float = param(2.0, gt=0.0, le=50.0, unit="1/s")
    heading_gain_1_s: float = param(2.0, gt=0.0, le=50.0, unit="1/s")
    max_speed_m_s: float = param(1.2, gt=0.0, le=3.0, unit="m/s")  # beyond AMR speeds near people
    max_yaw_rate_rad_s: float = param(1.0, gt=0.0, le=10.0, unit="rad/s")  # ~1.6 turns/s


class PoseTracker:
    """Follows a :class:`Reference` with pose feedback; returns the body twist in R."""

    def __init__(self, reference: Reference, config: TrackerConfig) -> None:
        self.reference = reference
        self.config = config

    def twist_command(self, t_s: float, pose_w: Pose2D) -> Twist2D:
        desired, feedforward_w = self.reference.sample(t_s)
        return track(desired, feedforward_w, pose_w, self.config)


def track(desired_w: Pose2D, feedforward_w: Twist2D, pose_w: Pose2D,
          config: TrackerConfig) -> Twist2D:
    """The tracking law above: body twist in R that takes ``pose_w`` to ``desired_w``.

    In floats (numpy's elementwise operations round alike), the speed by :func:`norm_xy`."""
    c = config
    vx = feedforward_w.vx + c.position_gain_1_s * (desired_w.x - pose_w.x)
    vy = feedforward_w.vy + c.position_gain_1_s * (desired_w.y - pose_w.y)
    speed = norm_xy(vx, vy)
    if speed > c.max_speed_m_s:
        scale = c.max_speed_m_s / speed
        vx, vy = vx * scale, vy * scale
    omega = feedforward_w.omega + c.heading_gain_1_s * wrap_angle(desired_w.theta - pose_w.theta)
    omega = float(min(max(omega, -c.max_yaw_rate_rad_s), c.max_yaw_rate_rad_s))   # np.clip
    return Twist2D(float(vx), float(vy), omega).rotated(-pose_w.theta)


@dataclass(frozen=True)
class WaypointPath:
    """Straight lines through waypoints at a fixed heading, stopping ``dwell_s`` at each one."""

    start_w: Pose2D
    waypoints_m: tuple[tuple[float, float], ...]
    speed_m_s: float
    accel_m_s2: float = 0.5
    dwell_s: float = 0.0
    t_start_s: float = 0.0

    @cached_property
    def legs(self) -> tuple[StraightLine, ...]:
        legs: list[StraightLine] = []
        start, t = self.start_w, self.t_start_s
        for goal in self.waypoints_m:
            leg = StraightLine(start, goal, self.speed_m_s, self.accel_m_s2, t)
            legs.append(leg)
            start, t = Pose2D(goal[0], goal[1], self.start_w.theta), leg.duration_s + self.dwell_s
        return tuple(legs)

    @property
    def duration_s(self) -> float:
        legs = self.legs
        return legs[-1].duration_s if legs else self.t_start_s

    def sample(self, t_s: float) -> tuple[Pose2D, Twist2D]:
        legs = self.legs
        if not legs:
            return self.start_w, Twist2D()
        active = legs[0]
        for leg in legs:
            if leg.t_start_s <= t_s:
                active = leg
        return active.sample(t_s)
