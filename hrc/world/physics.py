"""The physics world: a swerve robot on a floor with conveyor belts, in pymunk.

The robot is one rigid body (mass m, inertia of a uniform box over its footprint) moved only
by its four tyre forces (:mod:`hrc.world.tyres`), computed at every substep from the slip at
each contact patch and applied at the wheel's steering axis; pymunk integrates the body and
will handle collisions with cars, people and walls. The world steps at a fixed dt (at most
5 ms) split into substeps, and is deterministic: its only randomness is the encoder noise,
drawn from the generator it is given. The actuators (:mod:`hrc.world.actuators`) do not feel
the tyre loads, so a step advances them over all its substeps first.

At each substep, with the body at position c, angle theta, velocity v and angular velocity
omega (read from pymunk), a compiled kernel (:func:`tyre_wrench`) takes each wheel i with
steering angle psi_i and drive rate theta_dot_i through::

    arm_i = R(theta) r_i                              (r_i: steering axis in R)
    p_i = c + arm_i,  u_i = (cos(theta + psi_i), sin(theta + psi_i))   (rolling direction)
    v_floor,i = mean surface velocity over the patch of length L at p_i along u_i
    s_i = v + omega (-arm_i,y, arm_i,x) - v_floor,i - r_w theta_dot_i u_i
    F_i = saturated tyre force of s_i;   F = sum F_i,  tau = sum arm_i x F_i

(the floor velocity is ``Surface.mean_velocities_along``, from the surface's belts as arrays);
F and tau, about the body's centre (its centre of gravity), are what pymunk's
``apply_force_at_world_point`` would accumulate at the p_i; the world sets them as the body's
force and torque, and pymunk steps (it clears both after every step, and nothing else pushes
the body). ``wheel_forces_w`` is the mean F_i over the last step's substeps. The surface is
read once, at construction.

numba's disk cache of :func:`tyre_wrench` is keyed on this file only: after editing the kernels
it calls (:mod:`navstack.surface`, :mod:`hrc.world.tyres`), delete the cache (``*.nbi``,
``*.nbc`` under ``hrc/world/__pycache__``) or it keeps running their old code.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk
from numba import njit

from hrc.world.actuators import ActuatorConfig, WheelActuators
from hrc.world.tyres import TyreConfig, saturated_force
from navstack.config import StrictConfig, param
from navstack.errors import ConfigError
from navstack.geometry import FloatArray, Pose2D, Twist2D
from navstack.kinematics import WheelStates
from navstack.robot import SwerveGeometry
from navstack.surface import Surface, belt_velocities, segment_velocity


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


# The properties' own accessors, and Space.step: through an instance, ``body.force = ...`` and
# ``body.position`` would first go through pymunk's typing shim (a Python-level
# ``__setattr__``, and a ``__getattr__`` that slows every lookup), at every substep.
_POSITION = pymunk.Body.position.fget
_ANGLE = pymunk.Body.angle.fget
_VELOCITY = pymunk.Body.velocity.fget
_ANGULAR_VELOCITY = pymunk.Body.angular_velocity.fget
_SET_FORCE = pymunk.Body.force.fset
_SET_TORQUE = pymunk.Body.torque.fset
_SPACE_STEP = pymunk.Space.step


def box_inertia_kg_m2(mass_kg: float, length_m: float, width_m: float) -> float:
    return mass_kg * (length_m**2 + width_m**2) / 12.0


@njit(cache=True)
def tyre_wrench(wheel_xy: FloatArray, wheel_radius_m: float, stiffness_n_s_m: float,
                limit_n: float, patch_length_m: float, strips: FloatArray, knots: FloatArray,
                t_s: float, x: float, y: float, theta: float, vx: float, vy: float,
                omega: float, wheel_states: FloatArray, k: int, weight: float,
                mean_forces_w: FloatArray) -> tuple[tuple[float, float], float]:
    """The tyres' force (F_x, F_y) in W and torque about the body's centre at t_s (the
    module's equations), with the body at (x, y, theta) moving at (vx, vy, omega) and the
    wheels at ``wheel_states[k]`` (2, wheels): steering angles, drive rates; adds each F_i
    times ``weight`` (1 / substeps: the step's mean) to row i of ``mean_forces_w``. The belts
    are the surface's ``BeltArrays``; the friction limit is ``limit_n`` = mu N per wheel."""
    floor_velocities = belt_velocities(strips, knots, t_s)
    c, s = math.cos(theta), math.sin(theta)
    fx = fy = torque = 0.0
    for i in range(wheel_xy.shape[0]):
        arm_x = c * wheel_xy[i, 0] - s * wheel_xy[i, 1]
        arm_y = s * wheel_xy[i, 0] + c * wheel_xy[i, 1]
        heading = theta + wheel_states[k, 0, i]
        roll_x, roll_y = math.cos(heading), math.sin(heading)
        floor_x, floor_y = segment_velocity(strips, floor_velocities, x + arm_x, y + arm_y,
                                            roll_x, roll_y, patch_length_m)
        speed = wheel_states[k, 1, i] * wheel_radius_m
        force_x, force_y = saturated_force(vx - omega * arm_y - floor_x - roll_x * speed,
                                           vy + omega * arm_x - floor_y - roll_y * speed,
                                           stiffness_n_s_m, limit_n)
        mean_forces_w[i, 0] += force_x * weight
        mean_forces_w[i, 1] += force_y * weight
        fx += force_x
        fy += force_y
        torque += arm_x * force_y - arm_y * force_x
    return (fx, fy), torque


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
        self._wheel_states = np.empty((config.substeps, 2, wheels))  # per substep, each step
        tyres = config.tyres
        self._tyre_model = (np.array(geometry.wheel_xy_m, dtype=float),
                            float(geometry.wheel_radius_m), float(tyres.slip_stiffness_n_s_m),
                            float(tyres.friction_coefficient * self._normal_load_n),
                            float(tyres.contact_patch_length_m), *surface.belt_arrays)

    @property
    def pose_w(self) -> Pose2D:
        x, y = _POSITION(self.body)
        return Pose2D(x, y, math.remainder(_ANGLE(self.body), 2 * math.pi))

    @property
    def twist_w(self) -> Twist2D:
        vx, vy = _VELOCITY(self.body)
        return Twist2D(float(vx), float(vy), float(_ANGULAR_VELOCITY(self.body)))

    def wheel_positions_w(self) -> FloatArray:
        """Contact points (steering axes) in W, shape (4, 2)."""
        return self.pose_w.transform(self.geometry.wheel_xy_m)

    def footprint_w(self) -> FloatArray:
        return self.pose_w.transform(self.geometry.footprint_r)

    def measure_wheels(self) -> WheelStates:
        return self.actuators.measure(self.rng)

    def step(self, steer_rate_cmd_rad_s: FloatArray, drive_rate_cmd_rad_s: FloatArray) -> None:
        """Advance by dt with the motor commands held; update the mean wheel forces."""
        c = self.config
        sub_dt, weight = c.dt_s / c.substeps, 1.0 / c.substeps
        wheel_states = self._wheel_states
        self.actuators.advance(steer_rate_cmd_rad_s, drive_rate_cmd_rad_s, sub_dt, wheel_states)
        mean_forces = np.zeros(self.wheel_forces_w.shape)
        body, space, tyre_model = self.body, self.space, self._tyre_model
        for k in range(c.substeps):
            x, y = _POSITION(body)
            vx, vy = _VELOCITY(body)
            force, torque = tyre_wrench(*tyre_model, self.t_s + k * sub_dt, x, y, _ANGLE(body),
                                        vx, vy, _ANGULAR_VELOCITY(body), wheel_states, k,
                                        weight, mean_forces)
            _SET_FORCE(body, force)
            _SET_TORQUE(body, torque)
            _SPACE_STEP(space, sub_dt)
        self.wheel_forces_w = mean_forces
        self.t_s += c.dt_s
