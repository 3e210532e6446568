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
from hrc.world.tyres import TyreConfig, tyre_force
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

    def _slip_w(self, t_s: float) -> tuple[list[tuple[float, float]], list[tuple[float, float]]]:
        """(contact points, slip velocity) of each wheel in W, as (x, y) floats.

        Four wheels: plain floats, numpy only for the rotation of the arms (so it rounds as
        ``rotate`` does); omega x r = omega (-r_y, r_x).
        """
        body = self.body
        theta = body.angle
        x, y = body.position
        vx, vy = body.velocity
        omega = body.angular_velocity
        arms_w = (self._wheel_xy @ rotation(theta).T).tolist()
        radius = self.geometry.wheel_radius_m
        points, roll_dirs, roll_speeds = [], [], []
        for (ax, ay), steer, rate in zip(arms_w, self.actuators.steer_rad.tolist(),
                                         self.actuators.drive_rate_rad_s.tolist(), strict=True):
            points.append((ax + x, ay + y))
            heading_w = steer + theta
            roll_dirs.append((math.cos(heading_w), math.sin(heading_w)))
            roll_speeds.append(rate * radius)
        v_floor = self.surface.mean_velocities_along(
            points, roll_dirs, self.config.tyres.contact_patch_length_m, t_s)
        slip = [(vx + omega * -ay - fx - ux * roll, vy + omega * ax - fy - uy * roll)
                for (ax, ay), (fx, fy), (ux, uy), roll
                in zip(arms_w, v_floor, roll_dirs, roll_speeds, strict=True)]
        return points, slip

    def step(self, steer_rate_cmd_rad_s: FloatArray, drive_rate_cmd_rad_s: FloatArray) -> None:
        """Advance by dt with the motor commands held; update the mean wheel forces."""
        c = self.config
        sub_dt = c.dt_s / c.substeps
        force_sum = [[0.0, 0.0] for _ in self._wheel_xy]
        for k in range(c.substeps):
            self.actuators.step(steer_rate_cmd_rad_s, drive_rate_cmd_rad_s, sub_dt)
            points, slip = self._slip_w(self.t_s + k * sub_dt)
            for point, (sx, sy), total in zip(points, slip, force_sum, strict=True):
                force = tyre_force(sx, sy, self._normal_load_n, c.tyres)
                self.body.apply_force_at_world_point(force, point)
                total[0] += force[0]
                total[1] += force[1]
            self.space.step(sub_dt)
        self.wheel_forces_w = np.array(force_sum).reshape(-1, 2) / c.substeps
        self.t_s += c.dt_s
