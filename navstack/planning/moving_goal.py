"""Goals that move with a car: where to aim so the robot arrives when the goal does.

Goal-A and Goal-B are poses in the car's frame I; the car rides the belt, so in W a goal moves
with the belt velocity u (m/s) from its position g_0 now. A robot at p that can travel at speed
v meets it after the smallest T >= 0 with::

    |g_0 + u T - p| = v T
    <=>  (u.u - v^2) T^2 + 2 (u.d) T + d.d = 0,      d = g_0 - p

which has a non-negative root whenever v > |u| (the robot is faster than the belt). The
planners aim at the interception point g_0 + u T; at the goal the robot then keeps station
relative to the car.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike

from navstack.errors import PlanningError
from navstack.geometry import Pose2D


class GoalUnreachable(PlanningError):
    """The goal moves away at least as fast as the robot can follow."""


def interception_time_s(robot_m: ArrayLike, goal_m: ArrayLike, goal_velocity_m_s: ArrayLike,
                        robot_speed_m_s: float) -> float:
    """The earliest T (s) at which a robot at ``robot_m`` moving at ``robot_speed_m_s`` can be
    where the goal (now at ``goal_m``, moving at ``goal_velocity_m_s``) is then."""
    d = np.asarray(goal_m, float) - np.asarray(robot_m, float)
    u = np.asarray(goal_velocity_m_s, float)
    a = float(u @ u) - robot_speed_m_s**2
    b = 2.0 * float(u @ d)
    c = float(d @ d)
    if c == 0.0:
        return 0.0
    if abs(a) < 1e-12:
        if b >= 0.0:
            raise GoalUnreachable("the goal moves away as fast as the robot can go")
        return -c / b
    discriminant = b * b - 4.0 * a * c
    if discriminant < 0.0:
        raise GoalUnreachable("the goal moves away faster than the robot can go")
    roots = sorted(((-b - math.sqrt(discriminant)) / (2 * a),
                    (-b + math.sqrt(discriminant)) / (2 * a)))
    times = [t for t in roots if t >= 0.0]
    if not times:
        raise GoalUnreachable("the goal moves away faster than the robot can go")
    return times[0]


def interception_pose_w(robot_m: ArrayLike, goal_w: Pose2D, goal_velocity_m_s: ArrayLike,
                        robot_speed_m_s: float) -> tuple[Pose2D, float]:
    """(where to aim in W, when the robot gets there in s)."""
    t = interception_time_s(robot_m, goal_w.position, goal_velocity_m_s, robot_speed_m_s)
    x, y = goal_w.position + np.asarray(goal_velocity_m_s, float) * t
    return Pose2D(float(x), float(y), goal_w.theta), t
