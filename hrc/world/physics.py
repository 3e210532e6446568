"""The physics world: a swerve robot on a floor with conveyor belts, in pymunk.

The robot is one rigid body (mass m, inertia of a uniform box over its footprint) moved only
by its four tyre forces (:mod:`hrc.world.tyres`), computed at every substep from the slip at
each contact patch and applied at the wheel's steering axis; pymunk integrates the body and
will handle collisions with cars, people and walls. The world steps at a fixed dt (at most
5 ms) split into substeps, and is deterministic: its only randomness is the encoder noise,
drawn from the generator it is given.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from hrc.world.actuators import ActuatorConfig, WheelActuators
from hrc.world.tyres import TyreConfig, tyre_forces
from navstack.config import StrictConfig, param
from navstack.geometry import FloatArray, Pose2D, Twist2D, rotation
from navstack.kinematics import WheelStates
from navstack.robot import SwerveGeometry
from navstack.surface import Surface


@dataclass(frozen=True)
class WorldConfig(StrictConfig):
    dt_s: float = param(0.005, gt=0.0, le=0.005, unit="s", doc="fixed world step")
    substeps: int = param(5, ge=1, le=100, doc="tyre-force and pymunk substeps per step")
    robot_mass_kg: float = param(120.0, gt=0.0, unit="kg")
    gravity_m_s2: float = param(9.81, gt=0.0, unit="m/s^2")
    tyres: TyreConfig = TyreConfig()
    actuators: ActuatorConfig = ActuatorConfig()


_PERP = np.array([[0.0, 1.0], [-1.0, 0.0]])  # row vector r -> (-r_y, r_x): omega x r / omega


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
        self._normal_load_n = np.full(wheels, config.robot_mass_kg * config.gravity_m_s2 / wheels)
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

    @property
    def pose_w(self) -> Pose2D:
        x, y = self.body.position
        return Pose2D(float(x), float(y), math.remainder(self.body.angle, 2 * math.pi))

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

    def _slip_w(self, t_s: float) -> tuple[FloatArray, FloatArray]:
        """(contact points, slip velocity) of each wheel in W."""
        body = self.body
        theta = body.angle
        arms_w = self._wheel_xy @ rotation(theta).T
        points = arms_w + body.position
        v_body = np.asarray(body.velocity) + body.angular_velocity * (arms_w @ _PERP)
        heading_w = self.actuators.steer_rad + theta
        roll_dir = np.empty_like(arms_w)
        roll_dir[:, 0], roll_dir[:, 1] = np.cos(heading_w), np.sin(heading_w)
        roll_speed = self.actuators.drive_rate_rad_s * self.geometry.wheel_radius_m
        v_roll = roll_dir * roll_speed[:, None]
        tyre = self.config.tyres
        v_floor = self.surface.mean_velocity_along(points, roll_dir, tyre.contact_patch_length_m,
                                                   t_s)
        return points, v_body - v_floor - v_roll

    def step(self, steer_rate_cmd_rad_s: FloatArray, drive_rate_cmd_rad_s: FloatArray) -> None:
        """Advance by dt with the motor commands held; update the mean wheel forces."""
        c = self.config
        sub_dt = c.dt_s / c.substeps
        force_sum = np.zeros_like(self.wheel_forces_w)
        for k in range(c.substeps):
            self.actuators.step(steer_rate_cmd_rad_s, drive_rate_cmd_rad_s, sub_dt)
            points, slip = self._slip_w(self.t_s + k * sub_dt)
            forces = tyre_forces(slip, self._normal_load_n, c.tyres)
            for point, force in zip(points, forces, strict=True):
                self.body.apply_force_at_world_point(tuple(force), tuple(point))
            self.space.step(sub_dt)
            force_sum += forces
        self.wheel_forces_w = force_sum / c.substeps
        self.t_s += c.dt_s
