"""Wheel odometry: integrate the body twist measured by the wheel encoders.

The twist comes from the least-squares inverse of Eq. 1 (:mod:`navstack.kinematics`), and is
integrated with the mid-point heading::

    theta_mid = theta + omega dt / 2,   p += R(theta_mid) (v_x, v_y) dt,   theta += omega dt

Wheels measure how they roll relative to the floor under them, so on a belt odometry misses
the belt's motion: this is the nominal architecture's blind spot. Eq. 4 of the paper adds the
surface velocity back, v_r = v_odom + v_surf; for a swerve base straddling an edge we add it
per wheel, at each contact point, before the least-squares inverse of Eq. 1::

    v_i = r_w theta_dot_i (cos psi_i, sin psi_i) + R(theta)^T v_surf^W(p_i)

Eq. 4 and the inverse run as one compiled kernel (:func:`rectified_twist`) on the surface's
belts as arrays (``Surface.belt_arrays``), with the surface laws of :mod:`navstack.surface`.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from navstack.geometry import FloatArray, Pose2D, Twist2D, rotate, wrap_angle
from navstack.kinematics import TwistFromWheels, WheelStates, per_wheel
from navstack.robot import SwerveGeometry
from navstack.surface import Surface, belt_velocities, segment_velocity


class RectifiedOdometry:
    """Eq. 4: the body twist from the wheels plus the surface velocity under each of them."""

    def __init__(self, geometry: SwerveGeometry) -> None:
        self.geometry = geometry
        self._pinv = TwistFromWheels(geometry).pseudo_inverse
        self._wheel_xy_m = np.ascontiguousarray(geometry.wheel_xy_m, dtype=float)

    def twist_r(self, wheels: WheelStates, surface: Surface, pose_w: Pose2D,
                t_s: float) -> Twist2D:
        wheel_count = len(self._wheel_xy_m)
        strips, knots = surface.belt_arrays
        return Twist2D(*rectified_twist(
            pose_w.x, pose_w.y, pose_w.theta, self._wheel_xy_m,
            per_wheel(wheels.steer_rad, wheel_count), per_wheel(wheels.drive_rate_rad_s,
                                                                wheel_count),
            self.geometry.wheel_radius_m, self._pinv, t_s, strips, knots))


@njit(cache=True)
def rectified_twist(x_w: float, y_w: float, theta: float, wheel_xy_m: FloatArray,
                    steer_rad: FloatArray, drive_rate_rad_s: FloatArray, wheel_radius_m: float,
                    pseudo_inverse: FloatArray, t_s: float, strips: FloatArray,
                    knots: FloatArray) -> tuple[float, float, float]:
    """Eq. 4 per wheel, then the least-squares inverse of Eq. 1: (v_x, v_y, omega) in R.

    Wheel i's contact point is at ``p + R(theta) r_i`` in W; the floor velocity there (the
    first belt holding it: :func:`navstack.surface.segment_velocity` of a zero-length segment)
    is rotated into R and added to the rolling velocity ``r_w theta_dot_i (cos psi_i,
    sin psi_i)``; the stacked velocities are multiplied by ``pseudo_inverse``.
    """
    floor_w = belt_velocities(strips, knots, t_s)
    c, s = math.cos(theta), math.sin(theta)
    twist = np.zeros(3)
    for i in range(wheel_xy_m.shape[0]):
        x, y = wheel_xy_m[i, 0], wheel_xy_m[i, 1]
        surf_x, surf_y = segment_velocity(strips, floor_w, x_w + c * x - s * y,
                                          y_w + s * x + c * y, 1.0, 0.0, 0.0)
        speed = drive_rate_rad_s[i] * wheel_radius_m
        v_x = speed * math.cos(steer_rad[i]) + c * surf_x + s * surf_y      # Eq. 4, in R
        v_y = speed * math.sin(steer_rad[i]) + c * surf_y - s * surf_x
        for row in range(3):
            twist[row] += pseudo_inverse[row, 2 * i] * v_x + pseudo_inverse[row, 2 * i + 1] * v_y
    return twist[0], twist[1], twist[2]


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
