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

from navstack.compensation import CompensationConfig, compensate, surface_velocity_at_wheels_r
from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D, Twist2D
from navstack.kinematics import (
    WheelStates,
    limit_wheel_speeds,
    select_setpoints,
    wheel_velocities,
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
    min_wheel_speed_m_s: float = param(0.01, gt=0.0, unit="m/s",
                                       doc="below this a wheel keeps its angle and drives the "
                                           "part of its velocity along it")


class SwerveController:
    """Wheel commands for a body twist, compensated for the surface under each wheel."""

    def __init__(self, geometry: SwerveGeometry, config: ControllerConfig,
                 surface: Surface | None = None) -> None:
        self.geometry = geometry
        self.config = config
        self.surface = surface if surface is not None else Surface()
        self._steering = make_steering_loop(config.steering)
        self._last_target = np.zeros(len(geometry.wheel_positions_m))
        self._wheel_xy_m = geometry.wheel_xy_m          # a new array per call of the property

    def reset(self, wheels: WheelStates) -> None:
        self._steering.reset(wheels.steer_rad)
        self._last_target = np.array(wheels.steer_rad, dtype=float)

    def wheel_velocity_targets(self, t_s: float, pose_w: Pose2D, twist_r: Twist2D,
                               steer_rad: FloatArray) -> tuple[FloatArray, FloatArray]:
        """(wheel velocities to roll at, surface velocity under the wheels), both in R."""
        g = self.geometry
        nominal = wheel_velocities(twist_r, self._wheel_xy_m)
        comp = self.config.compensation
        if comp.enabled:
            v_surf = surface_velocity_at_wheels_r(self.surface, pose_w, self._wheel_xy_m,
                                                  nominal, steer_rad, t_s, comp)
        else:
            v_surf = np.zeros_like(nominal)
        return limit_wheel_speeds(compensate(nominal, v_surf), g.max_wheel_speed_m_s), v_surf

    def command(self, t_s: float, pose_w: Pose2D, twist_r: Twist2D, wheels: WheelStates,
                dt_s: float) -> WheelCommands:
        g = self.geometry
        targets, v_surf = self.wheel_velocity_targets(t_s, pose_w, twist_r, wheels.steer_rad)
        setpoints = select_setpoints(targets, wheels.steer_rad, self._last_target,
                                     g.wheel_radius_m, self.config.min_wheel_speed_m_s)
        self._last_target = setpoints.steer_rad
        steer_rate = self._steering.rate_command(setpoints.steer_rad, wheels.steer_rad, dt_s)
        steer_rate = np.minimum(np.maximum(steer_rate, -g.max_steer_rate_rad_s),   # np.clip
                                g.max_steer_rate_rad_s)
        return WheelCommands(steer_rate, setpoints.drive_rate_rad_s, setpoints.steer_rad, v_surf)
