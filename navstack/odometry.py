"""Wheel odometry: integrate the body twist measured by the wheel encoders.

The twist comes from the least-squares inverse of Eq. 1 (:mod:`navstack.kinematics`), and is
integrated with the mid-point heading::

    theta_mid = theta + omega dt / 2,   p += R(theta_mid) (v_x, v_y) dt,   theta += omega dt

Wheels measure how they roll relative to the floor under them, so on a belt odometry misses
the belt's motion: this is the nominal architecture's blind spot. Eq. 4 of the paper adds the
surface velocity back, v_r = v_odom + v_surf; for a swerve base straddling an edge we add it
per wheel, at each contact point, before the least-squares inverse of Eq. 1::

    v_i = r_w theta_dot_i (cos psi_i, sin psi_i) + R(theta)^T v_surf^W(p_i)
"""

from __future__ import annotations

import math

import numpy as np

from navstack.geometry import Pose2D, Twist2D, rotate, wrap_angle
from navstack.kinematics import TwistFromWheels, WheelStates
from navstack.robot import SwerveGeometry
from navstack.surface import Surface


class RectifiedOdometry:
    """Eq. 4: the body twist from the wheels plus the surface velocity under each of them."""

    def __init__(self, geometry: SwerveGeometry) -> None:
        self.geometry = geometry
        self._twist_from_wheels = TwistFromWheels(geometry)
        self._wheel_xy_list = geometry.wheel_xy_m.tolist()

    def twist_r(self, wheels: WheelStates, surface: Surface, pose_w: Pose2D,
                t_s: float) -> Twist2D:
        c, s = math.cos(pose_w.theta), math.sin(pose_w.theta)
        points_w = [(pose_w.x + c * x - s * y, pose_w.y + s * x + c * y)
                    for x, y in self._wheel_xy_list]
        radius = self.geometry.wheel_radius_m
        stacked = []        # Eq. 4 per wheel in floats: v_i = rolling + surface (in R), x and y
        for psi, rate, (surf_x, surf_y) in zip(np.asarray(wheels.steer_rad, float).tolist(),
                                               np.asarray(wheels.drive_rate_rad_s,
                                                          float).tolist(),
                                               surface.velocities_at(points_w, t_s),
                                               strict=True):
            speed = rate * radius
            stacked += (speed * math.cos(psi) + c * surf_x + s * surf_y,
                        speed * math.sin(psi) + c * surf_y - s * surf_x)
        return self._twist_from_wheels.from_stacked(stacked)


def integrate_twist(pose_w: Pose2D, twist_r: Twist2D, dt_s: float) -> Pose2D:
    """Advance a pose by a body twist held for dt_s (mid-point heading)."""
    theta_mid = pose_w.theta + 0.5 * twist_r.omega * dt_s
    dx, dy = rotate(twist_r.linear, theta_mid) * dt_s
    return Pose2D(pose_w.x + float(dx), pose_w.y + float(dy),
                  wrap_angle(pose_w.theta + twist_r.omega * dt_s))


class WheelOdometry:
    """Dead reckoning from measured wheel states."""

    def __init__(self, geometry: SwerveGeometry, initial_pose_w: Pose2D) -> None:
        self._twist_from_wheels = TwistFromWheels(geometry)
        self.pose_w = initial_pose_w
        self._last_t_s: float | None = None

    def update(self, t_s: float, wheels: WheelStates) -> Pose2D:
        twist_r = self._twist_from_wheels(wheels.steer_rad, wheels.drive_rate_rad_s)
        if self._last_t_s is not None:
            self.pose_w = integrate_twist(self.pose_w, twist_r, t_s - self._last_t_s)
        self._last_t_s = t_s
        return self.pose_w
