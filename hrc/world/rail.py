"""The physics world of the rail-bound robot: a carriage on a linear axis, in pymunk.

The carriage is one rigid body, with the mass and footprint of Rob@Work 3, held on its rail
(:class:`navstack.rail.RailAxis`) by two pymunk constraints to the space's static body:

* a ``GrooveJoint`` whose groove is the axis from ``start_w`` to ``end_w`` and whose pivot is
  the carriage's centre: the centre stays on the line (r = 0), and the groove's ends are the
  rail's end stops (there the joint holds the pivot like a pin, and lets go inwards only).
  The joint sees an end at the start of a substep, so a carriage hitting it passes by up to
  one substep's travel (v h: 1.2 mm at 1.2 m/s) and is pushed back (~10 % per 1/60 s,
  pymunk's default error bias);
* a ``GearJoint`` of ratio 1 and phase theta_c: it keeps ``theta - theta_static = theta_c``
  (two-sided, with error correction). A ``RotaryLimitJoint`` with min = max = theta_c would
  not do: it pushes only against the side it is past, and drops its impulse whenever the
  angle is exactly at the limit, so a steady torque turns the carriage by a little each time.

The pivot is the centre of gravity, so the groove never turns the carriage and the two
joints never fight; pymunk solves each exactly. The rail takes every lateral force and torque.

The carriage motor drives it along u through the centre. Its velocity loop is the wheel
drives' law (:mod:`hrc.world.actuators`): a first-order lag of tau with an acceleration limit
a, applied to the carriage's own speed v along u (a rigid transmission: the motor turns as
the carriage moves) at every substep of h::

    g = 1 - exp(-h / tau),   F_u = m clip((u_cmd - v) g / h, -a, a)

pymunk's integrator (``v += F / m h``) then gives exactly ``v <- v + clip((u_cmd - v) g,
+-a h)``. The force limit is m a; against an axial push F_d the loop is a damper of m g / h
(~ m / tau: 6000 N/(m/s) for 120 kg and 20 ms; the free robot's four tyres give 4 C =
10000 N/(m/s)), so a steady push makes the carriage creep at F_d h / (m g).

The floor under a rail carriage does not move it: it rides on its rail, not on tyres, so the
world has no surface and a belt under the rail has no effect. The axis encoder reports::

    z_s = q rint((s + sigma_s n_1) / q),   z_v = v + sigma_v n_2,   n_i ~ N(0, 1)

(q = 0: not quantised), s and v of the true centre; its noise comes from the generator passed
in, the world's only randomness. The world steps at a fixed dt in substeps, reading the body
and setting its load through the chipmunk C functions :mod:`hrc.world.physics` relies on.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pymunk

from hrc.world.actuators import ActuatorConfig, first_order_gain
from hrc.world.belt_encoder import quantise
from hrc.world.physics import (
    _GET_POSITION,
    _GET_VELOCITY,
    _SET_FORCE,
    _SET_TORQUE,
    _SPACE_STEP,
    ChipmunkRobotBody,
    WorldConfig,
    box_inertia_kg_m2,
)
from navstack.config import StrictConfig, param
from navstack.rail import AxisEncoderReading, RailAxis, RailCommand, RailControllerConfig
from navstack.robot import ROB_AT_WORK_3, SwerveGeometry

_FREE_WORLD = WorldConfig()          # the free robot's world: the rail's defaults follow it
_WHEEL_DRIVES = ActuatorConfig()


@dataclass(frozen=True)
class CarriageMotorConfig(StrictConfig):
    time_constant_s: float = param(_WHEEL_DRIVES.drive_time_constant_s, gt=0.0, le=1.0,
                                   unit="s", doc="tau of the velocity loop, as the wheel drives'")
    # Rob@Work 3's wheel drives: 40 rad/s^2 x 0.08 m; 80 m/s^2 = 8 g, as theirs at most
    max_accel_m_s2: float = param(_WHEEL_DRIVES.max_drive_accel_rad_s2
                                  * ROB_AT_WORK_3.wheel_radius_m, gt=0.0, le=80.0,
                                  unit="m/s^2", doc="a: the drive's acceleration limit")


@dataclass(frozen=True)
class AxisEncoderConfig(StrictConfig):
    """Defaults: a motor encoder like Rob@Work 3's steering encoders (16384 counts per turn,
    0.0005 rad) on a pinion of the wheels' radius, 0.08 m."""

    quantum_m: float = param(2.0 * math.pi * ROB_AT_WORK_3.wheel_radius_m / 16384, ge=0.0,
                             le=0.01, unit="m",  # 1 cm: too coarse to stop at a station
                             doc="q: position resolution (0: not quantised)")
    position_noise_m: float = param(0.0005 * ROB_AT_WORK_3.wheel_radius_m, ge=0.0, le=0.01,
                                    unit="m", doc="sigma_s: 1-sigma position noise")  # 1 cm
    speed_noise_m_s: float = param(0.005 * ROB_AT_WORK_3.wheel_radius_m, ge=0.0, le=0.08,
                                   unit="m/s",  # the belt's speed
                                   doc="sigma_v: 1-sigma speed noise, as the drive encoders'")


@dataclass(frozen=True)
class RailRobotConfig(StrictConfig):
    """What the linear-axis robot has instead of wheels (a SimulationConfig section); its
    world steps, mass and footprint are the free robot's."""

    motor: CarriageMotorConfig = CarriageMotorConfig()
    encoder: AxisEncoderConfig = AxisEncoderConfig()
    controller: RailControllerConfig = RailControllerConfig()


@dataclass(frozen=True)
class RailWorldConfig(StrictConfig):
    dt_s: float = param(_FREE_WORLD.dt_s, gt=0.0, le=0.02, unit="s",
                        doc="fixed world step, as the free robot's")
    substeps: int = param(_FREE_WORLD.substeps, ge=1, le=100, doc="motor and pymunk substeps")
    # Rob@Work 3 on its carriage: 120 kg; the drive model is not made for > 500 kg
    carriage_mass_kg: float = param(_FREE_WORLD.robot_mass_kg, gt=0.0, le=500.0, unit="kg")
    motor: CarriageMotorConfig = CarriageMotorConfig()
    encoder: AxisEncoderConfig = AxisEncoderConfig()


class RailCarriageWorld(ChipmunkRobotBody):
    """Ground truth of one carriage on its rail, driven by its motor's speed command."""

    def __init__(self, config: RailWorldConfig, geometry: SwerveGeometry, axis: RailAxis,
                 initial_s_m: float, rng: np.random.Generator,
                 initial_speed_m_s: float = 0.0) -> None:
        if not 0.0 <= initial_s_m <= axis.length_m:
            raise ValueError(f"initial_s_m: expected a position on the rail '{axis.name}' in "
                             f"[0, {axis.length_m:g}] m, got {initial_s_m!r}")
        self.config = config
        self.geometry = geometry
        self.axis = axis
        self.rng = rng
        self.t_s = 0.0
        self.motor_force_n = 0.0            # mean F_u over the last step's substeps
        mass = config.carriage_mass_kg
        self.space = pymunk.Space()
        self.body = pymunk.Body(mass, box_inertia_kg_m2(mass, geometry.footprint_length_m,
                                                        geometry.footprint_width_m))
        start = axis.pose_w(initial_s_m)
        self.body.position = (start.x, start.y)
        self.body.angle = start.theta
        velocity = axis.twist_w(initial_speed_m_s)
        self.body.velocity = (velocity.vx, velocity.vy)
        static = self.space.static_body       # at the origin, angle 0: its frame is W
        groove = pymunk.GrooveJoint(static, self.body, axis.start_w, axis.end_w, (0.0, 0.0))
        heading = pymunk.GearJoint(static, self.body, start.theta, 1.0)
        self.space.add(self.body, pymunk.Poly(self.body, geometry.footprint_r.tolist()),
                       groove, heading)
        self._attach_handles()

    @property
    def s_m(self) -> float:
        """True position of the carriage's centre along the rail."""
        position = _GET_POSITION(self._c_body)
        return self.axis.local_coordinates((position.x, position.y))[0]

    @property
    def speed_m_s(self) -> float:
        """True speed of the carriage along u."""
        velocity, (ux, uy) = _GET_VELOCITY(self._c_body), self.axis.direction_w
        return velocity.x * ux + velocity.y * uy

    def measure_axis(self) -> AxisEncoderReading:
        """The axis encoder's reading: noisy, the position quantised."""
        c = self.config.encoder
        noise = self.rng.standard_normal(2)
        s = quantise(self.s_m + c.position_noise_m * float(noise[0]), c.quantum_m)
        return AxisEncoderReading(s, self.speed_m_s + c.speed_noise_m_s * float(noise[1]))

    def measure(self) -> AxisEncoderReading:
        """The robot-body seam of :mod:`hrc.experiments.robots`: the axis encoder."""
        return self.measure_axis()

    def actuate(self, command: RailCommand) -> None:
        """Advance by dt with the controller's speed command held."""
        self.step(command.speed_m_s)

    def step(self, speed_cmd_m_s: float, disturbance_force_w: tuple[float, float] = (0.0, 0.0),
             disturbance_torque_n_m: float = 0.0) -> None:
        """Advance by dt with the motor's speed command held; a disturbance (a push, in W and
        about the centre) acts over the whole step too."""
        c = self.config
        sub_dt = c.dt_s / c.substeps
        mass, accel = c.carriage_mass_kg, c.motor.max_accel_m_s2
        gain_per_s = first_order_gain(c.motor.time_constant_s, sub_dt) / sub_dt
        ux, uy = self.axis.direction_w
        push_x, push_y = float(disturbance_force_w[0]), float(disturbance_force_w[1])
        torque = float(disturbance_torque_n_m)
        body, space, command = self._c_body, self._c_space, float(speed_cmd_m_s)
        force_sum = 0.0
        for _ in range(c.substeps):
            velocity = _GET_VELOCITY(body)
            wanted = (command - (velocity.x * ux + velocity.y * uy)) * gain_per_s
            force = mass * (accel if wanted > accel else -accel if wanted < -accel else wanted)
            _SET_FORCE(body, (force * ux + push_x, force * uy + push_y))
            _SET_TORQUE(body, torque)
            _SPACE_STEP(space, sub_dt)
            force_sum += force
        self.motor_force_n = force_sum / c.substeps
        self.t_s += c.dt_s
