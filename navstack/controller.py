"""The wheel-level controller: body twist -> Algorithm 1 -> flip rule -> steering loops.

Per control cycle::

    v_i      = Eq. 1 (twist_r, r_i)                      nominal wheel velocities in R
    v_i     -= v_surf^R(p_i)          (Algorithm 1)      if compensation is enabled
    v_i      = common scaling to the drive-rate limit
    psi_i, theta_dot_i = flip rule (v_i, psi_i measured, psi_i last target)
    psi_dot_i = steering loop (psi_i target, psi_i measured), clipped to the steering-rate limit

The drive-rate set-points go to the motor drives, which close their own velocity loops.
The surface model is the robot's *estimate* of the floor; it can be replaced as sensing updates it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from navstack.compensation import CompensationConfig, compensate, wheel_surface_velocities_r
from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D, Twist2D
from navstack.kinematics import (
    WheelStates,
    eq1_wheel_velocities,
    flip_rule,
    limited_wheel_speeds,
    per_wheel,
)
from navstack.robot import SwerveGeometry
from navstack.steering import SteeringConfig, make_steering_loop
from navstack.surface import Surface


@dataclass(frozen=True)
class WheelCommands:
    """Commands to the motors, and the targets and surface velocity behind them."""

    steer_rate_rad_s: FloatArray
    drive_rate_rad_s: FloatArray
    steer_target_rad: FloatArray
    surface_velocity_r: FloatArray


@dataclass(frozen=True)
class ControllerConfig(StrictConfig):
    compensation: CompensationConfig = CompensationConfig()
    steering: SteeringConfig = SteeringConfig()
    min_wheel_speed_m_s: float = param(0.01, gt=0.0, le=0.05, unit="m/s",  # < the 0.08 m/s belt
                                       doc="below this a wheel keeps its angle and drives the "
                                           "part of its velocity along it")


class SwerveController:
    """Wheel commands for a body twist, compensated for the surface under each wheel.

    Eq. 1, Algorithm 1, the speed limit and the flip rule run as one compiled kernel
    (:func:`wheel_setpoints`), the steering loop as another."""

    def __init__(self, geometry: SwerveGeometry, config: ControllerConfig,
                 surface: Surface | None = None) -> None:
        self.geometry = geometry
        self.config = config
        self.surface = surface if surface is not None else Surface()
        self._steering = make_steering_loop(config.steering)
        self._wheel_xy_m = np.ascontiguousarray(geometry.wheel_xy_m, dtype=float)
        self._last_target = np.zeros(len(self._wheel_xy_m))

    def reset(self, wheels: WheelStates) -> None:
        self._steering.reset(wheels.steer_rad)
        self._last_target = per_wheel(wheels.steer_rad, len(self._wheel_xy_m)).copy()

    def _cycle_inputs(self, t_s: float, pose_w: Pose2D, twist_r: Twist2D,
                      steer: FloatArray) -> tuple:
        """The arguments of :func:`wheel_targets` for this cycle."""
        comp = self.config.compensation
        strips, knots = self.surface.belt_arrays if comp.enabled else _NO_BELTS
        return (pose_w.x, pose_w.y, pose_w.theta, twist_r.vx, twist_r.vy, twist_r.omega,
                self._wheel_xy_m, steer, t_s, comp.lookahead_s, comp.contact_patch_length_m,
                strips, knots, self.geometry.max_wheel_speed_m_s)

    def command(self, t_s: float, pose_w: Pose2D, twist_r: Twist2D, wheels: WheelStates,
                dt_s: float) -> WheelCommands:
        g = self.geometry
        steer = per_wheel(wheels.steer_rad, len(self._wheel_xy_m))
        steer_target, drive_rate, v_surf = wheel_setpoints(
            *self._cycle_inputs(t_s, pose_w, twist_r, steer), self._last_target,
            g.wheel_radius_m, self.config.min_wheel_speed_m_s)
        self._last_target = steer_target
        steer_rate = clipped(self._steering.rate_command(steer_target, steer, dt_s),
                             g.max_steer_rate_rad_s)
        return WheelCommands(steer_rate, drive_rate, steer_target.copy(), v_surf)


_NO_BELTS = Surface().belt_arrays       # compensation off: no surface velocity under any wheel


@njit(cache=True)
def wheel_targets(x_w: float, y_w: float, theta: float, vx: float, vy: float, omega: float,
                  wheel_xy_m: FloatArray, steer_rad: FloatArray, t_s: float, lookahead_s: float,
                  patch_length_m: float, strips: FloatArray, knots: FloatArray,
                  max_wheel_speed_m_s: float) -> tuple[FloatArray, FloatArray]:
    """(wheel velocities to roll at, surface velocity under the wheels) in R, (N, 2) each:
    Eq. 1, Algorithm 1 (``v_i - v_surf^R(p_i)``), the common scaling to the limit."""
    nominal = eq1_wheel_velocities(vx, vy, omega, wheel_xy_m)
    v_surf = wheel_surface_velocities_r(x_w, y_w, theta, wheel_xy_m, nominal, steer_rad, t_s,
                                        lookahead_s, patch_length_m, strips, knots)
    return limited_wheel_speeds(compensate(nominal, v_surf), max_wheel_speed_m_s), v_surf


@njit(cache=True)
def wheel_setpoints(x_w: float, y_w: float, theta: float, vx: float, vy: float, omega: float,
                    wheel_xy_m: FloatArray, steer_rad: FloatArray, t_s: float,
                    lookahead_s: float, patch_length_m: float, strips: FloatArray,
                    knots: FloatArray, max_wheel_speed_m_s: float, last_target_rad: FloatArray,
                    wheel_radius_m: float, min_wheel_speed_m_s: float
                    ) -> tuple[FloatArray, FloatArray, FloatArray]:
    """:func:`wheel_targets`, then the flip rule: (steering targets, drive rates, surface
    velocity in R)."""
    targets, v_surf = wheel_targets(x_w, y_w, theta, vx, vy, omega, wheel_xy_m, steer_rad, t_s,
                                    lookahead_s, patch_length_m, strips, knots,
                                    max_wheel_speed_m_s)
    steer_target, drive_rate = flip_rule(targets, steer_rad, last_target_rad, wheel_radius_m,
                                         min_wheel_speed_m_s)
    return steer_target, drive_rate, v_surf


@njit(cache=True)
def clipped(values: FloatArray, limit: float) -> FloatArray:
    """The values clipped to [-limit, limit] (np.clip's floats)."""
    out = np.empty(values.shape[0])
    for i in range(values.shape[0]):
        out[i] = min(max(values[i], -limit), limit)
    return out
