"""Swerve-drive kinematics: body twist <-> four steered and driven wheels.

Eq. 1 of Unhelkar et al. (IEEE RAM 2018): the velocity of wheel i, at r_i = (x_i, y_i) in R,
for a body twist (v_x, v_y, omega) in R is::

    v_i = (v_x - omega * y_i,  v_y + omega * x_i)

A wheel velocity becomes a steering angle psi_i = atan2(v_iy, v_ix) and a drive rate
theta_dot_i = |v_i| / r_wheel. Each velocity has two set-points, (phi, +v) and (phi + pi, -v);
the vendor's flip rule picks the one minimising 0.6 |dpsi to the current angle| +
0.4 |dpsi to the last target|. We keep that rule but only among set-points within 90 deg of the
current angle, so a wheel is never asked to turn further than a quarter turn (the vendor rule
alone asks for up to 150 deg: it keeps the far set-point while
1.2 dpsi_current + 0.8 dpsi_last < pi).

The inverse, for odometry, is the least-squares solution of Eq. 1 stacked for all wheels:
A (v_x, v_y, omega)^T = [v_1x, v_1y, ..., v_4x, v_4y]^T with rows (1, 0, -y_i), (0, 1, x_i).

Eq. 1, the speed limit and the flip rule are compiled kernels on (N, 2) / (N,) float arrays,
which the controller's cycle kernel calls; the numpy functions here wrap them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit
from numpy.typing import ArrayLike

from navstack.geometry import FloatArray, Twist2D, wrap_scalar_compiled
from navstack.robot import SwerveGeometry

FLIP_WEIGHT_CURRENT = 0.6
FLIP_WEIGHT_LAST_TARGET = 0.4


@dataclass(frozen=True)
class WheelSetpoints:
    """Per-wheel targets: steering angle psi (rad, in R) and drive rate theta_dot (rad/s)."""

    steer_rad: FloatArray
    drive_rate_rad_s: FloatArray


@dataclass(frozen=True)
class WheelStates:
    """Measured wheel states: steering angles psi (rad, in R) and drive rates (rad/s)."""

    steer_rad: FloatArray
    drive_rate_rad_s: FloatArray


def wheel_velocities(twist_r: Twist2D, wheel_xy_m: ArrayLike) -> FloatArray:
    """Eq. 1: velocity (m/s, in R) of each wheel's steering axis, shape (N, 2)."""
    xy = np.asarray(wheel_xy_m, dtype=float).reshape(-1, 2)
    return eq1_wheel_velocities(twist_r.vx, twist_r.vy, twist_r.omega, xy)


@njit(cache=True)
def eq1_wheel_velocities(vx: float, vy: float, omega: float, wheel_xy_m: FloatArray
                         ) -> FloatArray:
    """:func:`wheel_velocities` of the twist (vx, vy, omega), wheel positions (N, 2)."""
    velocities = np.empty((wheel_xy_m.shape[0], 2))
    for i in range(wheel_xy_m.shape[0]):
        velocities[i, 0] = vx - omega * wheel_xy_m[i, 1]
        velocities[i, 1] = vy + omega * wheel_xy_m[i, 0]
    return velocities


def limit_wheel_speeds(wheel_velocities_r: ArrayLike, max_speed_m_s: float) -> FloatArray:
    """Scale all wheel velocities by one factor so none exceeds the drive-rate limit.

    One common factor keeps the direction of the body motion: slower, not a different path.
    """
    v = np.asarray(wheel_velocities_r, dtype=float)
    return limited_wheel_speeds(v.reshape(-1, 2), max_speed_m_s).reshape(v.shape)


@njit(cache=True)
def limited_wheel_speeds(wheel_velocities_r: FloatArray, max_speed_m_s: float) -> FloatArray:
    """:func:`limit_wheel_speeds` of (N, 2) velocities: a new array, scaled by the factor that
    brings the fastest wheel to the limit if one is over it."""
    fastest = 0.0
    for i in range(wheel_velocities_r.shape[0]):
        x, y = wheel_velocities_r[i, 0], wheel_velocities_r[i, 1]
        fastest = max(fastest, math.sqrt(x * x + y * y))
    if fastest <= max_speed_m_s:
        return wheel_velocities_r.copy()
    return wheel_velocities_r * (max_speed_m_s / fastest)


def select_setpoints(wheel_velocities_r: ArrayLike, current_steer_rad: ArrayLike,
                     last_target_rad: ArrayLike, wheel_radius_m: float,
                     min_speed_m_s: float = 1e-4) -> WheelSetpoints:
    """Steering angles and drive rates for wheel velocities, with the flip rule.

    A wheel asked for less than ``min_speed_m_s`` keeps its last target angle and drives the
    component of its velocity along it (zero for zero): tiny corrections, such as pose-estimate
    noise at standstill, must not make the wheels steer to and fro.
    """
    v = np.asarray(wheel_velocities_r, dtype=float).reshape(-1, 2)
    wheels = len(v)
    steer, rate = flip_rule(v, per_wheel(current_steer_rad, wheels),
                            per_wheel(last_target_rad, wheels), wheel_radius_m, min_speed_m_s)
    return WheelSetpoints(steer, rate)


@njit(cache=True)
def flip_rule(wheel_velocities_r: FloatArray, current_rad: FloatArray, last_rad: FloatArray,
              wheel_radius_m: float, min_speed_m_s: float) -> tuple[FloatArray, FloatArray]:
    """:func:`select_setpoints` on velocities (N, 2) and angles (N,) as float arrays:
    (steering angles, drive rates), for the controller's cycle."""
    wheels = wheel_velocities_r.shape[0]
    steer, rate = np.empty(wheels), np.empty(wheels)
    for i in range(wheels):
        vx, vy = wheel_velocities_r[i, 0], wheel_velocities_r[i, 1]
        current, last = current_rad[i], last_rad[i]
        phi_i = math.atan2(vy, vx)
        speed = math.sqrt(vx * vx + vy * vy)
        if speed < min_speed_m_s:
            steer[i] = last
            rate[i] = (vx * math.cos(last) + vy * math.sin(last)) / wheel_radius_m
            continue
        best_cost, angle, sign = math.inf, phi_i, 1.0     # the first one on ties
        for candidate, candidate_sign in ((phi_i, 1.0), (wrap_scalar_compiled(phi_i + math.pi),
                                                         -1.0)):
            turn = abs(wrap_scalar_compiled(candidate - current))
            if turn <= 0.5 * math.pi + 1e-9:
                cost = (FLIP_WEIGHT_CURRENT * turn
                        + FLIP_WEIGHT_LAST_TARGET * abs(wrap_scalar_compiled(candidate - last)))
                if cost < best_cost:
                    best_cost, angle, sign = cost, candidate, candidate_sign
        steer[i] = angle
        rate[i] = sign * speed / wheel_radius_m
    return steer, rate


def per_wheel(values: ArrayLike, wheels: int) -> FloatArray:
    """Values given per wheel (or one for all) as a float array, one per wheel."""
    array = np.asarray(values, dtype=float)
    if array.shape == (wheels,) and array.flags.c_contiguous:
        return array
    return np.ascontiguousarray(np.broadcast_to(array, (wheels,)))


def wheel_velocities_from_states(steer_rad: ArrayLike, drive_rate_rad_s: ArrayLike,
                                 wheel_radius_m: float) -> FloatArray:
    """Rolling velocity (m/s, in R) of each wheel from its steering angle and drive rate."""
    steers = np.asarray(steer_rad, dtype=float).tolist()
    speeds = (np.asarray(drive_rate_rad_s, dtype=float) * wheel_radius_m).tolist()
    return np.array([(speed * math.cos(psi), speed * math.sin(psi))
                     for psi, speed in zip(steers, speeds, strict=True)]).reshape(-1, 2)


def _eq1_matrix(wheel_xy_m: FloatArray) -> FloatArray:
    rows = []
    for x, y in wheel_xy_m:
        rows += [[1.0, 0.0, -y], [0.0, 1.0, x]]
    return np.array(rows)


class TwistFromWheels:
    """Least-squares inverse of Eq. 1: four wheel states -> body twist in R."""

    def __init__(self, geometry: SwerveGeometry) -> None:
        self._pinv = np.linalg.pinv(_eq1_matrix(geometry.wheel_xy_m))
        self._radius = geometry.wheel_radius_m

    def __call__(self, steer_rad: ArrayLike, drive_rate_rad_s: ArrayLike) -> Twist2D:
        return self.from_velocities(
            wheel_velocities_from_states(steer_rad, drive_rate_rad_s, self._radius))

    def from_velocities(self, wheel_velocities_r: ArrayLike) -> Twist2D:
        """Body twist in R from the four wheels' contact-point velocities (m/s, in R)."""
        vx, vy, omega = self._pinv @ np.asarray(wheel_velocities_r, dtype=float).reshape(-1)
        return Twist2D(float(vx), float(vy), float(omega))

    @property
    def pseudo_inverse(self) -> FloatArray:
        """The (3, 2N) least-squares inverse of Eq. 1 stacked (for compiled kernels)."""
        return self._pinv
