"""The physics world: a swerve robot on a floor with conveyor belts, in pymunk.

The robot is one rigid body (mass m, inertia of a uniform box over its footprint) moved only
by its four tyre forces (:mod:`hrc.world.tyres`), computed at every substep from the slip at
each contact patch and applied at the wheel's steering axis; pymunk integrates the body and
will handle collisions with cars, people and walls. The world steps at a fixed dt (at most
5 ms) split into substeps, and is deterministic: its only randomness is the encoder noise,
drawn from the generator it is given. The actuators (:mod:`hrc.world.actuators`) do not feel
the tyre loads, so a step advances them over all its substeps first.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from hrc.world.actuators import ActuatorConfig, WheelActuators
from hrc.world.tyres import TyreConfig, saturated_force
from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, Twist2D
from navstack.kinematics import WheelStates
from navstack.robot import SwerveGeometry
from navstack.surface import Surface


@dataclass(frozen=True)
class WorldConfig(StrictConfig):
    dt_s: float = param(0.005, gt=0.0, le=0.02, unit="s", doc="fixed world step")
    substeps: int = param(5, ge=1, le=100, doc="tyre-force and pymunk substeps per step")
    robot_mass_kg: float = param(120.0, gt=0.0, unit="kg")
    gravity_m_s2: float = param(9.81, gt=0.0, unit="m/s^2")
    tyres: TyreConfig = TyreConfig()
    actuators: ActuatorConfig = ActuatorConfig()

    MAX_SUBSTEP_S = 0.005     # the stiff tyre law (slip damping 4 C / m ~ 83 1/s) needs this

    def validate(self) -> None:
        if self.dt_s / self.substeps > self.MAX_SUBSTEP_S * (1.0 + 1e-9):
            raise ConfigError(f"substeps: expected dt_s / substeps <= {self.MAX_SUBSTEP_S} s "
                              f"(the tyre law is stiff), got {self.dt_s / self.substeps:g} s")


# The properties' own setters: ``body.force = ...`` would first go through pymunk's
# Python-level ``__setattr__`` (a typing shim), at every substep.
_SET_FORCE = pymunk.Body.force.fset
_SET_TORQUE = pymunk.Body.torque.fset


def box_inertia_kg_m2(mass_kg: float, length_m: float, width_m: float) -> float:
    return mass_kg * (length_m**2 + width_m**2) / 12.0


class MovingFloorWorld:
    """Ground truth of one robot on a moving floor."""

    def __init__(self, config: WorldConfig, geometry: SwerveGeometry, surface: Surface,
                 initial_pose_w: Pose2D, rng: np.random.Generator,
                 initial_steer_rad: FloatArray | None = None,
                 initial_twist_w: Twist2D = Twist2D()) -> None:
        self.config = config
        self.geometry = geometry
        self.surface = surface
        self.rng = rng
        self.t_s = 0.0
        wheels = len(geometry.wheel_positions_m)
        steer = np.zeros(wheels) if initial_steer_rad is None else initial_steer_rad
        self.actuators = WheelActuators(config.actuators, geometry.max_steer_rate_rad_s,
                                        steer, np.zeros(wheels))
        self._normal_load_n = config.robot_mass_kg * config.gravity_m_s2 / wheels  # each wheel
        self.space = pymunk.Space()
        inertia = box_inertia_kg_m2(config.robot_mass_kg, geometry.footprint_length_m,
                                    geometry.footprint_width_m)
        self.body = pymunk.Body(config.robot_mass_kg, inertia)
        self.body.position = (initial_pose_w.x, initial_pose_w.y)
        self.body.angle = initial_pose_w.theta
        self.body.velocity = (initial_twist_w.vx, initial_twist_w.vy)
        self.body.angular_velocity = initial_twist_w.omega
        self.space.add(self.body, pymunk.Poly(self.body, geometry.footprint_r.tolist()))
        self.wheel_forces_w = np.zeros((wheels, 2))
        self._wheel_xy = geometry.wheel_xy_m
        self._rotation_t = np.empty((2, 2))          # R(theta)^T, refilled every substep
        self._patch_length_m = config.tyres.contact_patch_length_m
        self._tyre_constants = (geometry.wheel_radius_m, config.tyres.slip_stiffness_n_s_m,
                                config.tyres.friction_coefficient * self._normal_load_n)
        self._wheel_reach_m = max(math.hypot(x, y) for x, y in self._wheel_xy.tolist())

    @property
    def pose_w(self) -> Pose2D:
        body = self.body
        position = body.position
        return Pose2D(position.x, position.y, math.remainder(body.angle, 2 * math.pi))

    @property
    def twist_w(self) -> Twist2D:
        vx, vy = self.body.velocity
        return Twist2D(float(vx), float(vy), float(self.body.angular_velocity))

    def wheel_positions_w(self) -> FloatArray:
        """Contact points (steering axes) in W, shape (4, 2)."""
        return self.pose_w.transform(self.geometry.wheel_xy_m)

    def footprint_w(self) -> FloatArray:
        return self.pose_w.transform(self.geometry.footprint_r)

    def measure_wheels(self) -> WheelStates:
        return self.actuators.measure(self.rng)

    def _push_body(self, t_s: float, steer_rad: list[float], drive_rate_rad_s: list[float],
                   force_sum: list[tuple[float, float]]) -> list[tuple[float, float]]:
        """Set the body's force and torque (about its centre) to those of the tyres at t_s,
        with the wheels at these angles and rates; return ``force_sum`` plus the tyre forces,
        (F_x, F_y) in W per wheel (the step's running sum).

        Plain floats (four wheels, every substep), numpy only for the rotation of the arms
        (see :meth:`_arms_w`): the slip at each contact point p = c + arm, omega x arm =
        omega (-arm_y, arm_x); the torque is summed as pymunk's ``apply_force_at_world_point``
        sums it, with p - c as (arm + c) - c (pymunk clears force and torque after every
        step, and nothing else pushes the body).
        """
        body = self.body
        theta = body.angle
        (x, y), (vx, vy) = body.position, body.velocity
        omega = body.angular_velocity
        arms_w = self._arms_w(theta)
        radius, stiffness, limit = self._tyre_constants
        fx = fy = torque = 0.0
        new_sum = []
        for (ax, ay), (floor_x, floor_y), steer, rate, (sum_x, sum_y) in zip(
                arms_w, self._floor_velocities(t_s, theta, x, y, arms_w, steer_rad),
                steer_rad, drive_rate_rad_s, force_sum, strict=True):
            speed = rate * radius
            force_x, force_y = saturated_force(
                vx + omega * -ay - floor_x - math.cos(steer + theta) * speed,
                vy + omega * ax - floor_y - math.sin(steer + theta) * speed, stiffness, limit)
            fx += force_x
            fy += force_y
            torque += (ax + x - x) * force_y - (ay + y - y) * force_x
            new_sum.append((sum_x + force_x, sum_y + force_y))
        _SET_FORCE(body, (fx, fy))
        _SET_TORQUE(body, torque)
        return new_sum

    def _floor_velocities(self, t_s: float, theta: float, x: float, y: float,
                          arms_w: list[list[float]], steer_rad: list[float]
                          ) -> list[tuple[float, float]]:
        """The mean floor velocity over each contact patch (``Surface.mean_velocities_along``
        at the contact points, along the rolling directions); when no belt edge comes near
        the wheels, the one velocity of the belt (or floor) under the whole robot, without a
        test per wheel."""
        surface, length_m = self.surface, self._patch_length_m
        under = surface.belt_under_segments(x, y, self._wheel_reach_m, length_m)
        if under is not None:
            return [surface.velocity_wholly_on(under, t_s)] * len(arms_w)
        points = [(ax + x, ay + y) for ax, ay in arms_w]
        roll_dirs = [(math.cos(steer + theta), math.sin(steer + theta)) for steer in steer_rad]
        return surface.mean_velocities_along(points, roll_dirs, length_m, t_s)

    def _arms_w(self, theta: float) -> list[list[float]]:
        """The steering axes relative to the body's centre, in W: ``rotate(wheel_xy, theta)``,
        the same matrix product (so it rounds as ``rotate`` does) into a reused R(theta)^T."""
        rotation_t, c, s = self._rotation_t, math.cos(theta), math.sin(theta)
        rotation_t[0, 0], rotation_t[0, 1], rotation_t[1, 0], rotation_t[1, 1] = c, s, -s, c
        return self._wheel_xy.dot(rotation_t).tolist()

    def step(self, steer_rate_cmd_rad_s: FloatArray, drive_rate_cmd_rad_s: FloatArray) -> None:
        """Advance by dt with the motor commands held; update the mean wheel forces."""
        c = self.config
        sub_dt = c.dt_s / c.substeps
        wheel_states = self.actuators.step(steer_rate_cmd_rad_s, drive_rate_cmd_rad_s, sub_dt,
                                           c.substeps)
        force_sum = [(0.0, 0.0)] * len(self._wheel_xy)
        for k, (steer, drive_rate) in enumerate(wheel_states):
            force_sum = self._push_body(self.t_s + k * sub_dt, steer, drive_rate, force_sum)
            self.space.step(sub_dt)
        self.wheel_forces_w = np.array([total / c.substeps for wheel in force_sum
                                        for total in wheel]).reshape(-1, 2)
        self.t_s += c.dt_s
